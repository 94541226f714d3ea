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
    "standard_fields",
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
    fields = standard_fields(fields)
    for axis in ("x", "y", "z"):
        if axis not in fields:
            msg = f"{path}: no field {axis!r} (fields: {', '.join(fields) or 'none'})"
            raise CloudReadError(msg)
        fields[axis] = np.asarray(fields[axis], dtype=np.float64).reshape(-1)
    return fields


#: field names other tools spell in their own case (PDAL's PCD and text writers: X Y Z
#: Intensity GpsTime Red Green Blue), by their lower-case form without underscores
_STANDARD_NAMES = {
    "x": "x",
    "y": "y",
    "z": "z",
    "intensity": "intensity",
    "red": "red",
    "green": "green",
    "blue": "blue",
    "classification": "classification",
    "gpstime": "gps_time",
    "returnnumber": "return_number",
    "numberofreturns": "number_of_returns",
    "scandirectionflag": "scan_direction_flag",
    "edgeofflightline": "edge_of_flight_line",
    "userdata": "user_data",
    "pointsourceid": "point_source_id",
}
_COLOUR_FIELDS = ("red", "green", "blue")


def _standard_names(fields: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The fields with the standard names of `_STANDARD_NAMES` in lower case (``X`` → ``x``,
    ``GpsTime`` → ``gps_time``), unless the file has that name already."""
    out: dict[str, np.ndarray] = {}
    for name, values in fields.items():
        key = _STANDARD_NAMES.get(name.lower().replace("_", ""))
        if key is not None and key != name and key not in fields and key not in out:
            out[key] = values
        else:
            out[name] = values
    return out


def standard_fields(fields: dict[str, np.ndarray]) -> dict[str, np.ndarray]:
    """The fields of a cloud another tool wrote, in the workbench's names and types: standard
    names in lower case (``X`` → ``x``, ``GpsTime`` → ``gps_time``) and colours as uint8
    (`read_cloud` and `export`'s loader both call it)."""
    out = _standard_names(fields)
    _colours_to_8bit(out)
    return out


def _colours_to_8bit(fields: dict[str, np.ndarray]) -> None:
    """red/green/blue as uint8 in place: colours up to 255 kept (the common 8-bit values in
    16-bit fields), wider ones (16-bit, up to 65535) by their high byte, as `las_fields` takes
    them; float colours all in 0…1 scaled by 255."""
    if not all(c in fields for c in _COLOUR_FIELDS):
        return
    cols = [np.asarray(fields[c]) for c in _COLOUR_FIELDS]
    if all(c.dtype == np.uint8 for c in cols):
        return
    with np.errstate(invalid="ignore"):
        values = np.stack([c.astype(np.float64).reshape(-1) for c in cols])
    finite = values[np.isfinite(values)]
    top = float(finite.max()) if finite.size else 0.0
    values = np.nan_to_num(values)
    if all(c.dtype.kind == "f" for c in cols) and top <= 1.0:
        values = np.round(values * 255.0)
    elif top > 255.0:
        values = np.floor(values / 256.0)  # 16-bit: the high byte, as the LAS reader takes it
    scaled = np.clip(np.round(values), 0, 255).astype(np.uint8)
    for name, col in zip(_COLOUR_FIELDS, scaled, strict=True):
        fields[name] = col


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
    and intensity, colours (red/green/blue, 0-255 from the file's colour limits: 16-bit colours
    are scaled, not refused), row/column, return and time fields when present. A libE57 error
    is one line naming the file (and the field libE57 names)."""
    import pye57

    path = Path(path)
    try:
        e57 = pye57.E57(str(path))
    except Exception as err:  # libE57 raises its own exception types
        msg = f"{path}: not a readable E57 file: {_e57_message(err)}"
        raise CloudReadError(msg) from err
    parts: list[dict[str, np.ndarray]] = []
    try:
        parts = _e57_scans(path, e57)
    except CloudReadError:
        raise
    except Exception as err:  # libE57's E57Exception, pye57's KeyError/ValueError on odd fields
        msg = f"{path}: E57 scan data cannot be read: {_e57_message(err)}"
        raise CloudReadError(msg) from err
    finally:
        e57.close()
    if not parts:
        msg = f"{path}: the E57 file has no scans"
        raise CloudReadError(msg)
    common = [k for k in parts[0] if all(k in p for p in parts)]
    return {k: np.concatenate([p[k] for p in parts]) for k in common}


def _e57_message(err: BaseException) -> str:
    """libE57's message in one line: its first line and the `context:` line (which names the
    field and value), without the C++ source locations that follow."""
    lines = [ln.strip() for ln in str(err).splitlines() if ln.strip()]
    if not lines:
        return type(err).__name__
    context = next((ln for ln in lines if ln.startswith("context:")), None)
    return f"{lines[0]} ({context})" if context else lines[0]


#: E57 point fields read (as float64; libE57 converts), each to its cloud name
_E57_READ = (
    "cartesianX",
    "cartesianY",
    "cartesianZ",
    "cartesianInvalidState",
    "sphericalRange",
    "sphericalAzimuth",
    "sphericalElevation",
    "sphericalInvalidState",
    *_E57_NAMES,
)
_E57_COLOURS = ("colorRed", "colorGreen", "colorBlue")
_E57_INTEGERS = ("row", "column", "return_index", "return_count")


def _e57_limits(header: Any, prototype: Any, name: str) -> tuple[float, float] | None:
    """(minimum, maximum) of colour field `name`: the scan's colorLimits, else the range of
    the field's node in the points' prototype."""
    from pye57 import libe57

    node = header.node
    if node.isDefined("colorLimits"):
        limits = libe57.StructureNode(node.get("colorLimits"))
        lo, hi = f"{name}Minimum", f"{name}Maximum"
        if limits.isDefined(lo) and limits.isDefined(hi):
            values = []
            for key in (lo, hi):
                child = limits.get(key)
                kind = child.type()
                if kind == libe57.NodeType.E57_FLOAT:
                    values.append(float(libe57.FloatNode(child).value()))
                elif kind == libe57.NodeType.E57_SCALED_INTEGER:
                    values.append(float(libe57.ScaledIntegerNode(child).scaledValue()))
                else:
                    values.append(float(libe57.IntegerNode(child).value()))
            if values[1] > values[0]:
                return values[0], values[1]
    child = prototype.get(name)
    kind = child.type()
    if kind == libe57.NodeType.E57_INTEGER:
        typed = libe57.IntegerNode(child)
        lo_v, hi_v = float(typed.minimum()), float(typed.maximum())
    elif kind == libe57.NodeType.E57_SCALED_INTEGER:
        typed = libe57.ScaledIntegerNode(child)
        lo_v, hi_v = float(typed.scaledMinimum()), float(typed.scaledMaximum())
    else:
        typed = libe57.FloatNode(child)
        lo_v, hi_v = float(typed.minimum()), float(typed.maximum())
    return (lo_v, hi_v) if hi_v > lo_v else None


def _e57_raw(e57: Any, header: Any) -> dict[str, np.ndarray]:
    """The scan's fields of `_E57_READ` as float64 (libE57 converts integers; pye57's own
    `read_scan_raw` reads colours into uint8 and fails on 16-bit colours), colours scaled to
    0-255 by their limits."""
    from pye57 import libe57

    n = header.point_count
    prototype = libe57.StructureNode(header.points.prototype())
    data: dict[str, np.ndarray] = {}
    buffers = libe57.VectorSourceDestBuffer()
    for name in _E57_READ:
        if prototype.isDefined(name):
            data[name] = np.empty(n, np.float64)
            buffers.append(libe57.SourceDestBuffer(e57.image_file, name, data[name], n, True, True))
    if data:
        header.points.reader(buffers).read()
    for name in _E57_COLOURS:
        if name in data:
            limits = _e57_limits(header, prototype, name)
            lo, hi = limits if limits is not None else (0.0, 255.0)
            if prototype.get(name).type() == libe57.NodeType.E57_INTEGER:
                # the top 8 bits of the range (0…65535 → the high byte, as for LAS)
                scaled = np.floor((data[name] - lo) * (256.0 / (hi - lo + 1.0)))
            else:
                scaled = np.round((data[name] - lo) * (255.0 / (hi - lo)))
            data[name] = np.clip(np.nan_to_num(scaled), 0, 255).astype(np.uint8)
    return data


def _e57_scans(path: Path, e57: Any) -> list[dict[str, np.ndarray]]:
    """Every scan of an open E57 file, each one's point count checked against the file size
    before its buffers are allocated."""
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
        raw = _e57_raw(e57, header)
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
                values = np.asarray(raw[src])[keep]
                if dst in _E57_INTEGERS:
                    values = values.astype(np.int32)
                part[dst] = values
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
    for quoted in words:
        w = quoted.strip("\"'")  # "X","Y","Z" (PDAL's text writer quotes the names)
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
    twice = next((n for k, n in enumerate(names) if n in names[:k]), None)
    if twice is not None:
        msg = f"{path}: the header names field {twice!r} twice ({' '.join(names)})"
        raise CloudReadError(msg)
    return names, units


def _text_fault(lines: list[str], start: int) -> str | None:
    """Where a text cloud's rows stop being a table: the first line (1-based, as an editor
    counts) with another number of values than the first row, or a value that is no number."""
    width = None
    first = 0
    for k in range(start, len(lines)):
        line = lines[k]
        if not line.strip() or line.lstrip().startswith("#"):
            continue
        words = re.sub(r"[,;]", " ", line).split()
        for w in words:
            try:
                float(w)
            except ValueError:
                return f"line {k + 1}: {w!r} is not a number"
        if width is None:
            width, first = len(words), k + 1
        elif len(words) != width:
            return f"line {k + 1} has {len(words)} values, line {first} has {width}"
    return None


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
        msg = f"{path}: not a text cloud of numbers: {_text_fault(lines, start) or err}"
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
