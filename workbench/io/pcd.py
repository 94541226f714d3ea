"""PCD v0.7 point clouds for PCL: written and read with numpy, keeping every per-point field.

The header is written here by hand because Open3D drops every field it does not know
(Open3D #6642); the files follow PCD v0.7 as PCL reads it. A cloud is a dict of per-point fields
(`workbench.io.cloud_fields`).
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np

from workbench.atomic import atomic_path
from workbench.io.cloud_fields import CloudFileError, check_cloud

__all__ = ["read_pcd", "write_pcd"]

_PCD_TYPE = {  # numpy dtype char code -> (PCD TYPE, SIZE)
    "f4": ("F", 4),
    "f8": ("F", 8),
    "i1": ("I", 1),
    "i2": ("I", 2),
    "i4": ("I", 4),
    "i8": ("I", 8),
    "u1": ("U", 1),
    "u2": ("U", 2),
    "u4": ("U", 4),
    "u8": ("U", 8),
}
_PCL_NAMES = {"nx": "normal_x", "ny": "normal_y", "nz": "normal_z"}
_PCL_NAMES_BACK = {v: k for k, v in _PCL_NAMES.items()}
_COLOUR = ("red", "green", "blue")


def _pcd_columns(cloud: dict[str, np.ndarray], where: str) -> list[tuple[str, np.ndarray]]:
    """Fields in the order and types PCL expects: x y z as float32 (pcl::PointXYZ* demand
    float), `label` as uint32 (pcl::PointXYZL), normals as normal_x…, colours as packed `rgb`."""
    cols: list[tuple[str, np.ndarray]] = [
        (axis, np.asarray(cloud[axis], np.float32)) for axis in ("x", "y", "z")
    ]
    if all(c in cloud for c in _COLOUR):
        rgb = (
            (np.asarray(cloud["red"], np.uint32) << 16)
            | (np.asarray(cloud["green"], np.uint32) << 8)
            | np.asarray(cloud["blue"], np.uint32)
        )
        cols.append(("rgb", rgb.view(np.float32)))
    for name, values in cloud.items():
        if name in ("x", "y", "z") or (name in _COLOUR and any(c == "rgb" for c, _ in cols)):
            continue
        arr = np.asarray(values)
        if name == "label":
            arr = arr.astype(np.uint32)
        elif arr.dtype == np.bool_:
            arr = arr.astype(np.uint8)
        if arr.dtype.str.lstrip("<>|=") not in _PCD_TYPE:
            msg = f"{where}: field {name!r} has dtype {arr.dtype}, which PCD cannot store"
            raise CloudFileError(msg)
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
            msg = f"{where}: field name {name!r} is not a valid PCD field name"
            raise CloudFileError(msg)
        cols.append((_PCL_NAMES.get(name, name), arr))
    return cols


def write_pcd(
    path: str | Path,
    cloud: dict[str, np.ndarray],
    *,
    data: str = "binary",
    organized: bool = False,
    viewpoint: tuple[float, ...] = (0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0),
) -> Path:
    """Write a PCD v0.7 file that PCL, Open3D and pypcd read, keeping every per-point field.

    Parameters
    ----------
    path : output `.pcd`.
    cloud : dict of (n_points,) arrays with x y z (metres); every other field is written too
        (time F8, range F4, beam/scan I4, label U4, keep/class U1, normals as normal_x/y/z).
    data : {'binary', 'binary_compressed', 'ascii'} — PCD DATA section encoding
        (binary_compressed: LZF, PCL's default for large clouds).
    organized : write the range image's layout: HEIGHT = scans, WIDTH = beams, a NaN point
        where a reading has no point (needs the `scan` and `beam` fields).
    viewpoint : (7,) — PCD VIEWPOINT tx ty tz qw qx qy qz (sensor pose for the whole cloud).
    """
    path = Path(path)
    n = check_cloud(cloud, str(path))
    if data not in ("binary", "ascii", "binary_compressed"):
        msg = f"{path}: PCD data must be 'binary', 'binary_compressed' or 'ascii', got {data!r}"
        raise CloudFileError(msg, path=path)
    if len(viewpoint) != 7:
        msg = f"{path}: viewpoint needs 7 numbers (tx ty tz qw qx qy qz), got {len(viewpoint)}"
        raise CloudFileError(msg, path=path)
    cols = _pcd_columns(cloud, str(path))
    width, height = n, 1
    if organized:
        for need in ("scan", "beam"):
            if need not in cloud:
                msg = f"{path}: an organized PCD needs field {need!r} (the range-image index)"
                raise CloudFileError(msg, path=path)
        scan = np.asarray(cloud["scan"], np.int64)
        beam = np.asarray(cloud["beam"], np.int64)
        height = int(scan.max()) + 1 if n else 0
        width = int(beam.max()) + 1 if n else 0
        flat = scan * width + beam
        if np.unique(flat).size != n:
            msg = f"{path}: two points share one (scan, beam): the cloud is not a range image"
            raise CloudFileError(msg, path=path)
        grid_cols = []
        for name, arr in cols:
            fill = np.nan if arr.dtype.kind == "f" else 0
            full = np.full(width * height, fill, dtype=arr.dtype)
            full[flat] = arr
            grid_cols.append((name, full))
        cols = grid_cols
    n_out = width * height
    dtype = np.dtype([(name, "<" + arr.dtype.str.lstrip("<>|=")) for name, arr in cols])
    table = np.empty(n_out, dtype=dtype)
    for name, arr in cols:
        table[name] = arr
    types = [_PCD_TYPE[arr.dtype.str.lstrip("<>|=")] for _, arr in cols]
    header = [
        "# .PCD v0.7 - Point Cloud Data file format",
        "VERSION 0.7",
        "FIELDS " + " ".join(name for name, _ in cols),
        "SIZE " + " ".join(str(size) for _, size in types),
        "TYPE " + " ".join(t for t, _ in types),
        "COUNT " + " ".join("1" for _ in cols),
        f"WIDTH {width}",
        f"HEIGHT {height}",
        "VIEWPOINT " + " ".join(f"{v:.9g}" for v in viewpoint),
        f"POINTS {n_out}",
        f"DATA {data}",
    ]
    head = ("\n".join(header) + "\n").encode("ascii")
    with atomic_path(path) as tmp, tmp.open("wb") as fh:
        fh.write(head)
        if data == "binary":
            fh.write(table.tobytes())
        elif data == "binary_compressed":
            from workbench.io.pcd_compressed import encode_binary_compressed

            fh.write(encode_binary_compressed(table))
        else:
            formats = ["%.9g" if arr.dtype.kind == "f" else "%d" for _, arr in cols]
            np.savetxt(fh, table, fmt=formats, delimiter=" ")
    return path


_PCD_NP = {("F", 4): "f4", ("F", 8): "f8"} | {
    (k, s): f"{k.lower()}{s}" for k in ("I", "U") for s in (1, 2, 4, 8)
}


def _pcd_codes(path: Path, names: list[str], types: list[str], sizes: list[str]) -> list[str]:
    """numpy codes of the PCD fields; an unknown TYPE/SIZE names the file and the field."""
    if not (len(names) == len(types) == len(sizes)):
        msg = f"{path}: PCD header has {len(names)} FIELDS, {len(types)} TYPE, {len(sizes)} SIZE"
        raise CloudFileError(msg, path=path)
    codes = []
    for name, t, s in zip(names, types, sizes, strict=True):
        code = _PCD_NP.get((t.upper(), int(s) if s.isdigit() else -1))
        if code is None:
            msg = f"{path}: PCD field {name!r} has TYPE {t} SIZE {s}, not a PCD type (F 4/8, I/U 1/2/4/8)"
            raise CloudFileError(msg, path=path, field=name)
        codes.append(code)
    return codes


def _header_int(path: Path, key: str, word: str, *, low: int = 0) -> int:
    """A count of the PCD header (POINTS, WIDTH, HEIGHT, COUNT): digits only, >= `low`."""
    if not word.isdigit() or int(word) < low:
        msg = f"{path}: PCD header {key} must be a whole number >= {low}, got {word!r}"
        raise CloudFileError(msg, path=path, field=key)
    return int(word)


def read_pcd(path: str | Path) -> dict[str, np.ndarray]:
    """Read a PCD v0.5–0.7 file (DATA ascii, binary or binary_compressed) into {field: array}.

    PCL names map back to the workbench's (normal_x → nx …); a packed `rgb` or `rgba` becomes
    red/green/blue uint8. ascii values may be separated by commas as well as white space. Fields with COUNT > 1 become (n_points, count) arrays.
    """
    path = Path(path)
    raw = path.read_bytes()
    header: dict[str, list[str]] = {}
    pos = 0
    while True:
        end = raw.find(b"\n", pos)
        if end < 0:
            msg = f"{path}: PCD header ends before its DATA line"
            raise CloudFileError(msg, path=path)
        line = raw[pos:end].decode("ascii", errors="replace").strip()
        pos = end + 1
        if not line or line.startswith("#"):
            continue
        key, *values = line.split()
        header[key.upper()] = values
        if len(header) > 64:
            msg = f"{path}: byte offset {pos}: no DATA line within the first 64 header keys"
            raise CloudFileError(msg, path=path, field="DATA", offset=pos)
        if key.upper() == "DATA":
            break
    for key in ("FIELDS", "SIZE", "TYPE", "POINTS", "DATA"):
        if key not in header or not header[key]:
            msg = f"{path}: PCD header lacks {key}"
            raise CloudFileError(msg, path=path, field=key)
    names = header["FIELDS"]
    counts = [_header_int(path, "COUNT", c, low=1) for c in header.get("COUNT", ["1"] * len(names))]
    if len(counts) != len(names):
        msg = f"{path}: PCD header has {len(names)} FIELDS and {len(counts)} COUNT"
        raise CloudFileError(msg, path=path, field="COUNT")
    codes = _pcd_codes(path, names, header["TYPE"], header["SIZE"])
    n = _header_int(path, "POINTS", header["POINTS"][0])
    if "WIDTH" in header and "HEIGHT" in header:
        width = _header_int(path, "WIDTH", (header["WIDTH"] or [""])[0])
        height = _header_int(path, "HEIGHT", (header["HEIGHT"] or [""])[0])
        if width * height != n:
            msg = f"{path}: PCD header: WIDTH {width} x HEIGHT {height} = {width * height}, POINTS {n}"
            raise CloudFileError(msg, path=path, field="POINTS")
    encoding = header["DATA"][0].lower()
    try:
        dtype = np.dtype(
            [
                (name, "<" + code) if count == 1 else (name, "<" + code, (count,))
                for name, code, count in zip(names, codes, counts, strict=True)
            ]
        )
    except (ValueError, TypeError) as err:  # a field named twice, a COUNT beyond numpy's limits
        msg = f"{path}: PCD header FIELDS/COUNT do not make a record: {err}"
        raise CloudFileError(msg, path=path, field="FIELDS") from err
    body = len(raw) - pos
    # the fewest bytes POINTS points can take (ascii: one character a value; LZF inflates at
    # most ~100 times): a count the file cannot hold is refused before anything is allocated
    least = {"binary": 0, "ascii": n * sum(counts)}.get(  # binary: "truncated" below
        encoding, n * dtype.itemsize // 100
    )
    if least > body:
        msg = (
            f"{path}: PCD header says POINTS {n} ({dtype.itemsize} bytes each), "
            f"the {encoding} DATA section has {body} bytes"
        )
        raise CloudFileError(msg, path=path, field="POINTS", offset=pos)
    if encoding == "binary":
        if body < n * dtype.itemsize:
            msg = f"{path}: truncated: {n} points need {n * dtype.itemsize} bytes, have {body}"
            raise CloudFileError(msg, path=path, field="DATA", offset=pos)
        table = np.frombuffer(raw, dtype=dtype, count=n, offset=pos)
    elif encoding == "ascii":
        try:
            # values are separated by white space; some writers (PDAL's tests) use commas
            rows = raw[pos:].decode("ascii").replace(",", " ").split()
        except UnicodeDecodeError as err:
            msg = f"{path}: byte offset {pos + err.start}: not ASCII in an ascii PCD DATA section"
            raise CloudFileError(msg, path=path, field="DATA", offset=pos + err.start) from err
        width = sum(counts)
        if len(rows) < n * width:
            msg = f"{path}: truncated: {n} points need {n * width} values, have {len(rows)}"
            raise CloudFileError(msg, path=path, field="DATA", offset=pos)
        try:
            values = np.array(rows[: n * width], dtype=np.float64).reshape(n, width)
        except ValueError as err:
            msg = f"{path}: a value of the ascii DATA section is not a number: {err}"
            raise CloudFileError(msg, path=path, field="DATA", offset=pos) from err
        table = np.empty(n, dtype=dtype)
        col = 0
        for name, count in zip(names, counts, strict=True):
            with np.errstate(invalid="ignore", over="ignore"):
                table[name] = values[:, col] if count == 1 else values[:, col : col + count]
            col += count
    elif encoding == "binary_compressed":
        from workbench.io.pcd_compressed import PCDCompressionError, decode_binary_compressed

        try:
            table = decode_binary_compressed(raw, pos, dtype, n, path)
        except PCDCompressionError as err:
            raise CloudFileError(str(err), path=path, field="DATA", offset=pos) from err
    else:
        msg = f"{path}: PCD DATA {encoding!r} is not supported (ascii, binary or binary_compressed)"
        raise CloudFileError(msg, path=path)
    out: dict[str, np.ndarray] = {}
    for name in names:
        if name == "_":  # PCL padding
            continue
        column = np.array(table[name])
        if name in ("rgb", "rgba") and column.dtype.itemsize == 4:  # packed 0xAARRGGBB
            packed = column.view(np.uint32)
            out["red"] = ((packed >> 16) & 0xFF).astype(np.uint8)
            out["green"] = ((packed >> 8) & 0xFF).astype(np.uint8)
            out["blue"] = (packed & 0xFF).astype(np.uint8)
            continue
        out[_PCL_NAMES_BACK.get(name, name)] = column
    return out
