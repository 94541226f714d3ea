"""Point clouds in, whatever made them: PCD (ascii, binary, binary_compressed; organised or not),
PLY, LAS/LAZ (laspy with its lazrs backend), E57 (pye57: the exchange format of terrestrial
survey scanners) and text `.xyz`/`.txt`/`.csv` — one call, `read_cloud(path)`.

Every reader returns {field: (n_points,) array} with x, y, z in float64 metres and every other
field the file has (per-point time as `time` when the format has one). `check_points` rejects a
cloud with no finite point, naming the file and the field; a text cloud whose header gives the
coordinates in different units is an error naming the file and the field.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np

from workbench.errors import WorkbenchError

__all__ = [
    "CLOUD_SUFFIXES",
    "CloudReadError",
    "check_points",
    "is_cloud_path",
    "point_times",
    "read_cloud",
    "read_e57",
    "read_text_cloud",
    "write_e57",
]

#: suffixes `read_cloud` reads
CLOUD_SUFFIXES = (".pcd", ".ply", ".las", ".laz", ".e57", ".xyz", ".txt", ".csv", ".pts")
#: per-point time fields, first match wins (LAS gps_time is read as `time`)
TIME_FIELDS = ("time", "timestamp", "timeStamp", "gps_time", "t")
_UNITS = {"m": 1.0, "cm": 0.01, "mm": 0.001, "km": 1000.0, "ft": 0.3048, "in": 0.0254}


class CloudReadError(WorkbenchError, ValueError):
    """A point cloud file cannot be used: the message names the file and the field."""


def is_cloud_path(text: str | Path) -> bool:
    """True for a path (not a URL) whose suffix is a point-cloud format `read_cloud` knows."""
    s = str(text)
    return "://" not in s and Path(s).suffix.lower() in CLOUD_SUFFIXES


def read_cloud(path: str | Path) -> dict[str, np.ndarray]:
    """Read a point cloud of any supported format (by suffix) into {field: array}."""
    path = Path(path)
    if not path.is_file():
        msg = f"{path}: no such point cloud"
        raise CloudReadError(msg)
    suffix = path.suffix.lower()
    if suffix == ".pcd":
        from workbench.io.clouds import read_pcd

        fields = read_pcd(path)
    elif suffix == ".ply":
        fields = _read_ply(path)
    elif suffix in (".las", ".laz"):
        fields = _read_las(path)
    elif suffix == ".e57":
        fields = read_e57(path)
    elif suffix in (".xyz", ".txt", ".csv", ".pts"):
        fields = read_text_cloud(path)
    else:
        msg = f"{path}: unknown point cloud suffix {suffix!r} (known: {' '.join(CLOUD_SUFFIXES)})"
        raise CloudReadError(msg)
    for axis in ("x", "y", "z"):
        if axis not in fields:
            msg = f"{path}: no field {axis!r} (fields: {', '.join(fields) or 'none'})"
            raise CloudReadError(msg)
        fields[axis] = np.asarray(fields[axis], dtype=np.float64).reshape(-1)
    return fields


def check_points(fields: dict[str, np.ndarray], source: str | Path) -> np.ndarray:
    """The (n, 3) float64 points with finite x, y and z; an error naming the file and the field
    when there is none."""
    xyz = np.column_stack([np.asarray(fields[a], np.float64).reshape(-1) for a in "xyz"])
    if xyz.shape[0] == 0:
        msg = f"{source}: the cloud has no points"
        raise CloudReadError(msg)
    finite = np.isfinite(xyz)
    if not finite.all(axis=1).any():
        dead = [a for a, col in zip("xyz", finite.T, strict=True) if not col.any()]
        field = dead[0] if dead else "x/y/z"
        msg = (
            f"{source}: no finite point: field {field!r} is NaN or infinite in all "
            f"{xyz.shape[0]} points"
            if dead
            else f"{source}: no finite point: no point has finite x, y and z together"
        )
        raise CloudReadError(msg)
    return xyz


def point_times(fields: dict[str, np.ndarray]) -> tuple[str, np.ndarray] | None:
    """(field name, (n,) float64 seconds) of the cloud's per-point time, or None."""
    for name in TIME_FIELDS:
        if name in fields:
            t = np.asarray(fields[name], dtype=np.float64).reshape(-1)
            if t.size and np.isfinite(t).any() and float(np.nanmax(t) - np.nanmin(t)) > 0:
                return name, t
    return None


# -- PLY -----------------------------------------------------------------------------------------
def _read_ply(path: Path) -> dict[str, np.ndarray]:
    from workbench.io.ply import PlyUnsupported, read_ply

    try:
        return read_ply(path)
    except PlyUnsupported as unsupported:  # big-endian, list properties: Open3D reads them
        why = unsupported
    import open3d as o3d

    try:
        pcd = o3d.t.io.read_point_cloud(str(path))
    except RuntimeError as err:  # Open3D's own message is a C++ signature in colour codes
        msg = f"{path}: Open3D cannot read this PLY either ({why}): {str(err)[-200:].strip()}"
        raise CloudReadError(msg) from err
    if "positions" not in pcd.point:
        msg = f"{path}: PLY with no vertex x y z"
        raise CloudReadError(msg)
    out = {}
    pos = pcd.point["positions"].numpy().astype(np.float64)
    out["x"], out["y"], out["z"] = pos[:, 0], pos[:, 1], pos[:, 2]
    for key in pcd.point:
        if key == "positions":
            continue
        arr = pcd.point[key].numpy()
        if key == "colors" and arr.shape[1] == 3:
            scale = 255.0 if arr.dtype.kind == "f" else 1.0
            for k, c in enumerate(("red", "green", "blue")):
                out[c] = np.clip(np.round(arr[:, k] * scale), 0, 255).astype(np.uint8)
        elif key == "normals" and arr.shape[1] == 3:
            out["nx"], out["ny"], out["nz"] = arr[:, 0], arr[:, 1], arr[:, 2]
        else:
            out[key] = arr[:, 0] if arr.ndim == 2 and arr.shape[1] == 1 else arr
    return out


# -- LAS / LAZ -----------------------------------------------------------------------------------
def _read_las(path: Path) -> dict[str, np.ndarray]:
    """x y z (scaled, float64), time (gps_time), intensity, classification, returns, colours and
    every extra-bytes dimension; LAZ through laspy's lazrs backend. The header is checked
    against the file size first and a LAZ is decoded in a worker process
    (`workbench.io.lasguard`)."""
    from workbench.io.lasguard import read_las_fields

    return read_las_fields(path)


# -- E57 -----------------------------------------------------------------------------------------
_E57_NAMES = {
    "intensity": "intensity",
    "colorRed": "red",
    "colorGreen": "green",
    "colorBlue": "blue",
    "rowIndex": "row",
    "columnIndex": "column",
    "returnIndex": "return_index",
    "returnCount": "return_count",
    "timeStamp": "time",
}


def read_e57(path: str | Path) -> dict[str, np.ndarray]:
    """Every scan of an E57 file in one cloud: points in the file's common frame (each scan's
    pose applied; spherical scans converted), invalid points dropped, `station` = scan index,
    and intensity, colours (red/green/blue), row/column, return and time fields when present."""
    import pye57

    path = Path(path)
    try:
        e57 = pye57.E57(str(path))
    except Exception as err:  # libE57 raises its own exception types
        msg = f"{path}: not a readable E57 file: {err}"
        raise CloudReadError(msg) from err
    parts: list[dict[str, np.ndarray]] = []
    try:
        parts = _e57_scans(path, e57)
    except CloudReadError:
        raise
    except Exception as err:  # libE57's E57Exception, pye57's KeyError/ValueError on odd fields
        msg = f"{path}: E57 scan data cannot be read: {err}"
        raise CloudReadError(msg) from err
    finally:
        e57.close()
    if not parts:
        msg = f"{path}: the E57 file has no scans"
        raise CloudReadError(msg)
    common = [k for k in parts[0] if all(k in p for p in parts)]
    return {k: np.concatenate([p[k] for p in parts]) for k in common}


def _e57_scans(path: Path, e57: Any) -> list[dict[str, np.ndarray]]:
    """Every scan of an open E57 file, each one's point count checked against the file size
    before pye57 allocates its buffers."""
    parts: list[dict[str, np.ndarray]] = []
    size = path.stat().st_size
    for index in range(e57.scan_count):
        header = e57.get_header(index)
        if header.point_count > 8 * size:  # fewer than one bit a point
            msg = (
                f"{path}: E57 scan {index} says {header.point_count} points, "
                f"more than a {size}-byte file can hold"
            )
            raise CloudReadError(msg)
        raw = e57.read_scan_raw(index, ignore_unsupported_fields=True)
        if "cartesianX" in raw:
            xyz = np.column_stack([raw["cartesianX"], raw["cartesianY"], raw["cartesianZ"]])
            invalid = raw.get("cartesianInvalidState")
        elif "sphericalRange" in raw:
            r, az, el = (
                raw["sphericalRange"],
                raw["sphericalAzimuth"],
                raw["sphericalElevation"],
            )
            xyz = np.column_stack(
                [r * np.cos(el) * np.cos(az), r * np.cos(el) * np.sin(az), r * np.sin(el)]
            )
            invalid = raw.get("sphericalInvalidState")
        else:
            msg = f"{path}: scan {index} has neither cartesianX/Y/Z nor spherical fields"
            raise CloudReadError(msg)
        xyz = np.asarray(xyz, np.float64)
        keep = np.ones(xyz.shape[0], bool) if invalid is None else np.asarray(invalid) == 0
        if header.has_pose():
            rot = np.asarray(header.rotation_matrix, np.float64)
            xyz = xyz @ rot.T + np.asarray(header.translation, np.float64)
        part = {"x": xyz[keep, 0], "y": xyz[keep, 1], "z": xyz[keep, 2]}
        for src, dst in _E57_NAMES.items():
            if src in raw:
                part[dst] = np.asarray(raw[src])[keep]
        part["station"] = np.full(int(keep.sum()), index, np.int32)
        parts.append(part)
    return parts


def write_e57(path: str | Path, cloud: dict[str, np.ndarray], *, name: str = "workbench") -> Path:
    """One scan as E57 (cartesian x y z, intensity and colours when the cloud has them) — for
    tests and for handing a cloud to survey software."""
    import pye57

    path = Path(path)
    data = {
        "cartesianX": np.asarray(cloud["x"], np.float64),
        "cartesianY": np.asarray(cloud["y"], np.float64),
        "cartesianZ": np.asarray(cloud["z"], np.float64),
    }
    if "intensity" in cloud:
        data["intensity"] = np.asarray(cloud["intensity"], np.float64)
    if all(c in cloud for c in ("red", "green", "blue")):
        data["colorRed"] = np.asarray(cloud["red"], np.uint8)
        data["colorGreen"] = np.asarray(cloud["green"], np.uint8)
        data["colorBlue"] = np.asarray(cloud["blue"], np.uint8)
    tmp = path.with_name(f".{path.name}.tmp")
    e57 = pye57.E57(str(tmp), mode="w")
    try:
        e57.write_scan_raw(data, name=name)
    finally:
        e57.close()
    tmp.replace(path)
    return path


# -- text ----------------------------------------------------------------------------------------
_NAME_UNIT = re.compile(
    r"^\s*([A-Za-z_][A-Za-z0-9_]*?)\s*(?:[\[(]\s*([A-Za-z]+)\s*[\])]|_(m|cm|mm|km|ft|in))?\s*$"
)


def _header_names(line: str, path: Path) -> tuple[list[str], list[str | None]] | None:
    words = [w for w in re.split(r"[,;\t ]+", line.strip().lstrip("#/").strip()) if w]
    if not words:
        return None
    try:
        [float(w) for w in words]
        return None  # a data row
    except ValueError:
        pass
    names, units = [], []
    for w in words:
        m = _NAME_UNIT.match(w)
        if m is None:
            msg = f"{path}: header field {w!r} is not a name (like x, x[m] or x_mm)"
            raise CloudReadError(msg)
        names.append(m.group(1).lower() if m.group(1).lower() in ("x", "y", "z") else m.group(1))
        unit = m.group(2) or m.group(3)
        if unit is not None and unit.lower() not in _UNITS:
            msg = f"{path}: field {m.group(1)!r} has unknown unit {unit!r} (known: {', '.join(_UNITS)})"
            raise CloudReadError(msg)
        units.append(unit.lower() if unit else None)
    return names, units


def read_text_cloud(path: str | Path) -> dict[str, np.ndarray]:
    """A text cloud: one point per line, columns separated by spaces, tabs, commas or
    semicolons. Without a header the columns are x y z then (4) intensity or (6) red green blue
    or (7) intensity red green blue, else field3, field4, …; a header line names the columns
    (``x y z time``; ``X[m],Y[m],Z[m]`` or ``x_mm`` give units, converted to metres; the three
    coordinates in different units are an error naming the field). `.pts` files may start with
    the point count."""
    path = Path(path)
    try:
        text = path.read_text(errors="strict")
    except (OSError, UnicodeDecodeError) as err:
        msg = f"{path}: cannot read text cloud: {err}"
        raise CloudReadError(msg) from err
    lines = text.splitlines()
    names: list[str] | None = None
    units: list[str | None] | None = None
    start = 0
    while start < len(lines) and not lines[start].strip():
        start += 1
    if start < len(lines):
        found = _header_names(lines[start], path)
        if found is not None:
            names, units = found
            start += 1
        elif len(lines[start].split()) == 1 and path.suffix.lower() == ".pts":
            start += 1  # the point count
    body = "\n".join(ln for ln in lines[start:] if ln.strip() and not ln.lstrip().startswith("#"))
    body = re.sub(r"[,;]", " ", body)
    try:
        table = np.loadtxt(body.splitlines() or [], dtype=np.float64, ndmin=2)
    except ValueError as err:
        msg = f"{path}: not a text cloud of numbers: {err}"
        raise CloudReadError(msg) from err
    n_cols = table.shape[1] if table.size else (len(names) if names else 3)
    if names is None:
        defaults = {
            3: ["x", "y", "z"],
            4: ["x", "y", "z", "intensity"],
            6: ["x", "y", "z", "red", "green", "blue"],
            7: ["x", "y", "z", "intensity", "red", "green", "blue"],
        }
        names = defaults.get(n_cols, ["x", "y", "z"] + [f"field{k}" for k in range(3, n_cols)])
        units = [None] * len(names)
    if n_cols < 3 or len(names) != n_cols:
        msg = f"{path}: {n_cols} columns, the header names {len(names)} ({' '.join(names)})"
        raise CloudReadError(msg)
    assert units is not None
    coord_units = {a: u for a, u in zip(names, units, strict=True) if a in ("x", "y", "z")}
    given = {a: u for a, u in coord_units.items() if u is not None}
    if given and (len(set(given.values())) > 1 or len(given) < 3):
        ref = next(iter(given))
        odd = next((a for a in ("x", "y", "z") if coord_units.get(a) != given[ref]), ref)
        msg = (
            f"{path}: mixed units: field {odd!r} is in {coord_units.get(odd) or 'no stated unit'}, "
            f"field {ref!r} in {given[ref]}"
        )
        raise CloudReadError(msg)
    out: dict[str, np.ndarray] = {}
    for k, (name, unit) in enumerate(zip(names, units, strict=True)):
        col = table[:, k] if table.size else np.empty(0)
        if name in ("x", "y", "z") and unit is not None:
            col = col * _UNITS[unit]
        if name in ("red", "green", "blue"):
            col = np.clip(np.round(col), 0, 255).astype(np.uint8)
        out[name] = col
    return out
