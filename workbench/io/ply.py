"""PLY point clouds with per-point fields, written and read with numpy (binary little endian).

Open3D reads x/y/z (and colours, normals) of these files; the extra per-point properties
(time, range, beam, scan, label, keep, class) are read by trimesh, CloudCompare, PDAL and by
`read_ply` here. Written by hand because Open3D drops custom fields.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from workbench.atomic import atomic_path
from workbench.io.errors import FormatError

__all__ = ["PlyError", "PlyUnsupported", "read_ply", "write_ply"]

_PLY_TYPES = {
    "f4": "float",
    "f8": "double",
    "i1": "char",
    "u1": "uchar",
    "i2": "short",
    "u2": "ushort",
    "i4": "int",
    "u4": "uint",
}
_NP_TYPES = {
    "float": "f4",
    "float32": "f4",
    "double": "f8",
    "float64": "f8",
    "char": "i1",
    "int8": "i1",
    "uchar": "u1",
    "uint8": "u1",
    "short": "i2",
    "int16": "i2",
    "ushort": "u2",
    "uint16": "u2",
    "int": "i4",
    "int32": "i4",
    "uint": "u4",
    "uint32": "u4",
}


class PlyError(FormatError):
    """A PLY file is malformed or lacks a field; the message names the file."""


class PlyUnsupported(PlyError):
    """A well-formed PLY that `read_ply` does not read (big endian, list properties in the
    vertex element): `read_cloud` hands it to Open3D."""


def write_ply(
    path: str | Path, fields: dict[str, np.ndarray], *, comments: tuple[str, ...] = ()
) -> Path:
    """Write a vertex-only PLY. `fields` maps property names to (n_points,) arrays; it must hold
    `x`, `y`, `z`. Atomic: a temporary file renamed into place."""
    path = Path(path)
    for axis in ("x", "y", "z"):
        if axis not in fields:
            msg = f"{path}: write_ply needs field {axis!r}"
            raise PlyError(msg, path=path)
    n = len(fields["x"])
    cols = []
    for name, values in fields.items():
        arr = np.asarray(values)
        if arr.dtype == np.bool_:
            arr = arr.astype(np.uint8)
        code = arr.dtype.str.lstrip("<>|=")
        if code not in _PLY_TYPES:
            msg = f"{path}: field {name!r} has dtype {arr.dtype}, which PLY cannot store"
            raise PlyError(msg, path=path)
        if arr.shape != (n,):
            msg = f"{path}: field {name!r} has shape {arr.shape}, expected ({n},)"
            raise PlyError(msg, path=path)
        cols.append((name, "<" + code, arr))
    dtype = np.dtype([(name, code) for name, code, _ in cols])
    table = np.empty(n, dtype=dtype)
    for name, _, arr in cols:
        table[name] = arr
    header = ["ply", "format binary_little_endian 1.0"]
    header += [f"comment {c}" for c in comments]
    header.append(f"element vertex {n}")
    header += [f"property {_PLY_TYPES[code[1:]]} {name}" for name, code, _ in cols]
    header.append("end_header")
    with atomic_path(path) as tmp, tmp.open("wb") as fh:
        fh.write(("\n".join(header) + "\n").encode("ascii"))
        fh.write(table.tobytes())
    return path


def read_ply(path: str | Path) -> dict[str, np.ndarray]:
    """Read the vertex element of a binary little-endian or ASCII PLY into {name: array}."""
    path = Path(path)
    data = path.read_bytes()
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        msg = f"{path}: not a PLY file (no 'ply' magic or no end_header)"
        raise PlyError(msg, path=path)
    newline = data.find(b"\n", end)
    body_start = len(data) if newline < 0 else newline + 1
    lines = data[:end].decode("ascii", errors="replace").splitlines()
    fmt, elements, current = None, [], None
    offset = 0
    for lineno, line in enumerate(lines, start=1):
        at, offset = offset, offset + len(line.encode("ascii", errors="replace")) + 1
        parts = line.split()
        if not parts or parts[0] in ("ply", "comment", "obj_info"):
            continue
        where = f"{path}: header line {lineno} (byte offset {at})"
        if parts[0] == "format":
            if len(parts) != 3:
                msg = f"{where}: expected 'format TYPE VERSION', got {line.strip()!r}"
                raise PlyError(msg, path=path, field="format", offset=at)
            fmt = parts[1]
        elif parts[0] == "element":
            count = parts[2] if len(parts) == 3 else ""
            if not count.isdigit():  # no sign, no exponent, no inf: a count of vertices
                msg = (
                    f"{where}: expected 'element NAME COUNT' with COUNT >= 0, got {line.strip()!r}"
                )
                raise PlyError(msg, path=path, field="element", offset=at)
            current = [parts[1], int(count), []]
            elements.append(current)
        elif parts[0] == "property":
            if current is None:
                msg = f"{path}: header line {lineno}: property before any element"
                raise PlyError(msg, path=path)
            if len(parts) < 3 or (parts[1] == "list" and len(parts) != 5):
                msg = f"{where}: expected 'property TYPE NAME', got {line.strip()!r}"
                raise PlyError(msg, path=path, field="property", offset=at)
            if parts[1] == "list":
                current[2].append((parts[-1], None))
            else:
                if parts[1] not in _NP_TYPES:
                    msg = f"{path}: header line {lineno}: unknown property type {parts[1]!r}"
                    raise PlyError(msg, path=path)
                current[2].append((parts[2], _NP_TYPES[parts[1]]))
    if not elements or elements[0][0] != "vertex":
        msg = f"{path}: the first element must be 'vertex'"
        raise PlyError(msg, path=path)
    _, n, props = elements[0]
    unsupported = fmt not in ("binary_little_endian", "ascii")  # Open3D's: checked here first
    if unsupported and n * max(len(props), 1) > len(data) - body_start:  # >= 1 byte a value
        msg = (
            f"{path}: truncated: element vertex {n} with {len(props)} properties cannot fit in the "
            f"{len(data) - body_start} bytes after the header"
        )
        raise PlyError(msg, path=path, field="vertex", offset=body_start)
    if any(code is None for _, code in props):
        msg = f"{path}: list properties in the vertex element are not supported"
        raise PlyUnsupported(msg, path=path)
    if fmt == "binary_little_endian":
        dtype = np.dtype([(name, "<" + code) for name, code in props])
        need = n * dtype.itemsize
        if len(data) - body_start < need:
            msg = f"{path}: truncated: {n} vertices need {need} bytes, file has {len(data) - body_start}"
            raise PlyError(msg, path=path, field="vertex", offset=body_start)
        table = np.frombuffer(data, dtype=dtype, count=n, offset=body_start)
        return {name: table[name].copy() for name, _ in props}
    if fmt == "ascii":
        try:
            text = data[body_start:].decode("ascii").split()
        except UnicodeDecodeError as err:
            msg = f"{path}: byte offset {body_start + err.start}: not ASCII in an ASCII PLY body"
            raise PlyError(msg, path=path, field="vertex", offset=body_start + err.start) from err
        need = n * len(props)
        if len(text) < need:
            msg = (
                f"{path}: truncated: {n} vertices x {len(props)} properties need {need} values, "
                f"the body has {len(text)}"
            )
            raise PlyError(msg, path=path, field="vertex", offset=body_start)
        try:
            values = np.array(text[:need], dtype=np.float64).reshape(n, len(props))
        except ValueError as err:
            msg = f"{path}: a vertex value is not a number: {err}"
            raise PlyError(msg, path=path, field="vertex", offset=body_start) from err
        return {name: values[:, k].astype(code) for k, (name, code) in enumerate(props)}
    msg = f"{path}: unsupported PLY format {fmt!r} (binary_little_endian or ascii)"
    raise (PlyUnsupported if fmt == "binary_big_endian" else PlyError)(msg, path=path)
