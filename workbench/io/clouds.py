"""Point clouds for other tools: PCD for PCL, LAS 1.4 for survey tools; down-sampling and normals.

A cloud is a dict of per-point fields `{name: (n_points,) array}` with at least `x y z` (metres,
world frame of eq. 5), as `workbench.cloud.block_to_cloud` makes it. PLY is in `workbench.io.ply`.
The PCD header is written here by hand because Open3D drops every field it does not know
(Open3D #6642); the files follow PCD v0.7 as PCL reads it.
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np

from workbench.io._atomic import atomic_path

__all__ = [
    "POINT_CLASSES",
    "CloudFileError",
    "classify_points",
    "estimate_normals",
    "read_las",
    "read_pcd",
    "voxel_downsample",
    "write_las",
    "write_pcd",
]

#: per-point `class` field: where the point fell on the obstacle map (eq. 13)
POINT_CLASSES = {0: "unknown", 1: "ground", 2: "obstacle"}
#: ASPRS LAS classification codes used for the `class` field (64 = first user-definable code)
LAS_CLASSIFICATION = {0: 1, 1: 2, 2: 64}
#: LAS classification of a reading the filter removed (ASPRS 7, "low point (noise)")
LAS_REMOVED = 7


class CloudFileError(ValueError):
    """A cloud file is malformed, or a cloud cannot be written in a format; names file and field."""


def _check_cloud(cloud: dict[str, np.ndarray], where: str) -> int:
    for axis in ("x", "y", "z"):
        if axis not in cloud:
            msg = (
                f"{where}: a cloud needs fields x, y, z; {axis!r} is missing (got {sorted(cloud)})"
            )
            raise CloudFileError(msg)
    n = np.shape(cloud["x"])[0]
    for name, values in cloud.items():
        if np.shape(values) != (n,):
            msg = f"{where}: field {name!r} has shape {np.shape(values)}, expected ({n},)"
            raise CloudFileError(msg)
    return n


# --------------------------------------------------------------------------- classification


def classify_points(cloud: dict[str, np.ndarray], layers: Any) -> tuple[np.ndarray, np.ndarray]:
    """The obstacle-map class of every point: the memory (eq. 13) of the cell it falls in.

    Parameters
    ----------
    cloud : dict of (n_points,) arrays with x, y (metres, world).
    layers : `workbench.maplayers.MapLayers` with a `memory` layer.

    Returns
    -------
    point_class : (n_points,) uint8 — 0 unknown (outside the map or unknown cell), 1 ground
        (memory 0), 2 obstacle (memory ≥ 1); see POINT_CLASSES.
    obstacle : (n_points,) int32 — id of the segmented obstacle whose cells hold the point, 0 none.
    """
    from workbench.io.obstacles import obstacle_label_grid

    if "memory" not in layers.layers:
        msg = "classify_points: the map has no 'memory' layer"
        raise CloudFileError(msg)
    memory = layers.layers["memory"]
    n_x, n_y = memory.shape
    m = np.floor((np.asarray(cloud["x"], np.float64) - layers.origin[0]) / layers.cell)
    n = np.floor((np.asarray(cloud["y"], np.float64) - layers.origin[1]) / layers.cell)
    inside = (m >= 0) & (m < n_x) & (n >= 0) & (n < n_y)
    mi, ni = m[inside].astype(np.intp), n[inside].astype(np.intp)
    cell_memory = memory[mi, ni]
    point_class = np.zeros(m.size, np.uint8)
    point_class[inside] = np.where(cell_memory < 0, 0, np.where(cell_memory == 0, 1, 2))
    obstacle = np.zeros(m.size, np.int32)
    obstacle[inside] = obstacle_label_grid(layers)[mi, ni]
    return point_class, obstacle


# --------------------------------------------------------------------------- down-sampling, normals


def voxel_downsample(
    cloud: dict[str, np.ndarray], voxel: float
) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """One point per occupied voxel of edge `voxel` metres (a grid anchored at the world origin).

    The point's x y z are the mean of the voxel's points; every other field is taken from the
    reading nearest that mean, so time, range, beam and scan still name a real reading.

    Returns the reduced cloud and `index` (n_voxels,) int64, the reading each point came from.
    """
    n = _check_cloud(cloud, "voxel_downsample")
    if not voxel > 0:
        msg = f"voxel_downsample: voxel must be > 0 m, got {voxel!r}"
        raise CloudFileError(msg)
    xyz = np.column_stack([cloud["x"], cloud["y"], cloud["z"]]).astype(np.float64)
    if n == 0:
        return {k: np.asarray(v)[:0] for k, v in cloud.items()}, np.zeros(0, np.int64)
    keys = np.floor(xyz / voxel).astype(np.int64)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.ravel()
    n_vox = counts.size
    sums = np.zeros((n_vox, 3))
    np.add.at(sums, inverse, xyz)
    centroid = sums / counts[:, None]
    dist = np.linalg.norm(xyz - centroid[inverse], axis=1)
    # nearest reading per voxel: sort by (voxel, distance, index) and take the first of each
    order = np.lexsort((np.arange(n), dist, inverse))
    first = np.ones(n, bool)
    first[1:] = inverse[order][1:] != inverse[order][:-1]
    index = order[first]
    index = index[np.argsort(inverse[index])]
    out = {k: np.asarray(v)[index] for k, v in cloud.items()}
    out["x"], out["y"], out["z"] = centroid[:, 0], centroid[:, 1], centroid[:, 2]
    return out, index.astype(np.int64)


def estimate_normals(
    cloud: dict[str, np.ndarray],
    *,
    radius: float = 0.1,
    max_nn: int = 30,
    viewpoint: tuple[float, float, float] | None = None,
) -> dict[str, np.ndarray]:
    """Add unit normals `nx ny nz` (float32) from Open3D's hybrid KD-tree PCA.

    Normals point towards `viewpoint` (world metres, e.g. the scanner of a survey) when given,
    else upwards (+z), so a ground cloud's normals all face the sky.
    """
    import open3d as o3d

    _check_cloud(cloud, "estimate_normals")
    pcd = o3d.geometry.PointCloud(
        o3d.utility.Vector3dVector(np.column_stack([cloud["x"], cloud["y"], cloud["z"]]))
    )
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=radius, max_nn=max_nn))
    if viewpoint is not None:
        pcd.orient_normals_towards_camera_location(np.asarray(viewpoint, np.float64))
    else:
        pcd.orient_normals_to_align_with_direction(np.array([0.0, 0.0, 1.0]))
    normals = np.asarray(pcd.normals).astype(np.float32)
    out = dict(cloud)
    out["nx"], out["ny"], out["nz"] = normals[:, 0], normals[:, 1], normals[:, 2]
    return out


# --------------------------------------------------------------------------- PCD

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
    n = _check_cloud(cloud, str(path))
    if data not in ("binary", "ascii", "binary_compressed"):
        msg = f"{path}: PCD data must be 'binary', 'binary_compressed' or 'ascii', got {data!r}"
        raise CloudFileError(msg)
    if len(viewpoint) != 7:
        msg = f"{path}: viewpoint needs 7 numbers (tx ty tz qw qx qy qz), got {len(viewpoint)}"
        raise CloudFileError(msg)
    cols = _pcd_columns(cloud, str(path))
    width, height = n, 1
    if organized:
        for need in ("scan", "beam"):
            if need not in cloud:
                msg = f"{path}: an organized PCD needs field {need!r} (the range-image index)"
                raise CloudFileError(msg)
        scan = np.asarray(cloud["scan"], np.int64)
        beam = np.asarray(cloud["beam"], np.int64)
        height = int(scan.max()) + 1 if n else 0
        width = int(beam.max()) + 1 if n else 0
        flat = scan * width + beam
        if np.unique(flat).size != n:
            msg = f"{path}: two points share one (scan, beam): the cloud is not a range image"
            raise CloudFileError(msg)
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
        raise CloudFileError(msg)
    codes = []
    for name, t, s in zip(names, types, sizes, strict=True):
        code = _PCD_NP.get((t.upper(), int(s) if s.isdigit() else -1))
        if code is None:
            msg = f"{path}: PCD field {name!r} has TYPE {t} SIZE {s}, not a PCD type (F 4/8, I/U 1/2/4/8)"
            raise CloudFileError(msg)
        codes.append(code)
    return codes


def read_pcd(path: str | Path) -> dict[str, np.ndarray]:
    """Read a PCD v0.5–0.7 file (DATA ascii, binary or binary_compressed) into {field: array}.

    PCL names map back to the workbench's (normal_x → nx …); a packed `rgb` becomes
    red/green/blue uint8. Fields with COUNT > 1 become (n_points, count) arrays.
    """
    path = Path(path)
    raw = path.read_bytes()
    header: dict[str, list[str]] = {}
    pos = 0
    while True:
        end = raw.find(b"\n", pos)
        if end < 0:
            msg = f"{path}: PCD header ends before its DATA line"
            raise CloudFileError(msg)
        line = raw[pos:end].decode("ascii", errors="replace").strip()
        pos = end + 1
        if not line or line.startswith("#"):
            continue
        key, *values = line.split()
        header[key.upper()] = values
        if key.upper() == "DATA":
            break
    for key in ("FIELDS", "SIZE", "TYPE", "POINTS", "DATA"):
        if key not in header:
            msg = f"{path}: PCD header lacks {key}"
            raise CloudFileError(msg)
    names = header["FIELDS"]
    counts = [int(c) for c in header.get("COUNT", ["1"] * len(names))]
    codes = _pcd_codes(path, names, header["TYPE"], header["SIZE"])
    n = int(header["POINTS"][0])
    encoding = header["DATA"][0].lower()
    dtype = np.dtype(
        [
            (name, "<" + code) if count == 1 else (name, "<" + code, (count,))
            for name, code, count in zip(names, codes, counts, strict=True)
        ]
    )
    if encoding == "binary":
        if len(raw) - pos < n * dtype.itemsize:
            msg = f"{path}: truncated: {n} points need {n * dtype.itemsize} bytes, have {len(raw) - pos}"
            raise CloudFileError(msg)
        table = np.frombuffer(raw, dtype=dtype, count=n, offset=pos)
    elif encoding == "ascii":
        rows = raw[pos:].decode("ascii").split()
        width = sum(counts)
        if len(rows) < n * width:
            msg = f"{path}: truncated: {n} points need {n * width} values, have {len(rows)}"
            raise CloudFileError(msg)
        values = np.array(rows[: n * width], dtype=np.float64).reshape(n, width)
        table = np.empty(n, dtype=dtype)
        col = 0
        for name, count in zip(names, counts, strict=True):
            table[name] = values[:, col] if count == 1 else values[:, col : col + count]
            col += count
    elif encoding == "binary_compressed":
        from workbench.io.pcd_compressed import PCDCompressionError, decode_binary_compressed

        try:
            table = decode_binary_compressed(raw, pos, dtype, n, path)
        except PCDCompressionError as err:
            raise CloudFileError(str(err)) from err
    else:
        msg = f"{path}: PCD DATA {encoding!r} is not supported (ascii, binary or binary_compressed)"
        raise CloudFileError(msg)
    out: dict[str, np.ndarray] = {}
    for name in names:
        if name == "_":  # PCL padding
            continue
        column = np.array(table[name])
        if name == "rgb" and column.dtype.itemsize == 4:
            packed = column.view(np.uint32)
            out["red"] = ((packed >> 16) & 0xFF).astype(np.uint8)
            out["green"] = ((packed >> 8) & 0xFF).astype(np.uint8)
            out["blue"] = (packed & 0xFF).astype(np.uint8)
            continue
        out[_PCL_NAMES_BACK.get(name, name)] = column
    return out


# --------------------------------------------------------------------------- LAS 1.4

_LAS_STANDARD = {"x", "y", "z", "time", "red", "green", "blue", "intensity"}


def write_las(path: str | Path, cloud: dict[str, np.ndarray], *, scale: float = 1e-4) -> Path:
    """Write LAS 1.4 (point format 6, or 7 with colours) with laspy.

    Coordinates are stored as integers of `scale` metres (0.1 mm) from an offset at the
    cloud's floor metre; `time` becomes gps_time (s); `class` the ASPRS classification
    (unknown → 1, ground → 2, obstacle → 64); a point the filter removed (`keep` = 0) is
    classification 7 (noise) with the withheld flag; the beam angle is also the scan angle.
    Every other field is an extra-bytes dimension with its own dtype, so nothing is lost.
    """
    import laspy

    path = Path(path)
    n = _check_cloud(cloud, str(path))
    colour = all(c in cloud for c in _COLOUR)
    header = laspy.LasHeader(point_format=7 if colour else 6, version="1.4")
    xyz = np.column_stack([cloud["x"], cloud["y"], cloud["z"]]).astype(np.float64)
    header.offsets = np.floor(xyz.min(axis=0)) if n else np.zeros(3)
    header.scales = np.full(3, scale)
    extra = []
    for name, values in cloud.items():
        if name in _LAS_STANDARD:
            continue
        arr = np.asarray(values)
        if arr.dtype == np.bool_:
            arr = arr.astype(np.uint8)
        extra.append((name, arr))
    header.add_extra_dims(
        [laspy.ExtraBytesParams(name=name, type=arr.dtype, description=name) for name, arr in extra]
    )
    las = laspy.LasData(header)
    las.x, las.y, las.z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    if "time" in cloud:
        las.gps_time = np.asarray(cloud["time"], np.float64)
    if "intensity" in cloud:  # a standard LAS dimension (uint16), not an extra one
        las.intensity = np.clip(np.round(np.asarray(cloud["intensity"], np.float64)), 0, 65535)
    classification = np.ones(n, np.uint8)
    if "class" in cloud:
        table = np.zeros(256, np.uint8)
        for ours, asprs in LAS_CLASSIFICATION.items():
            table[ours] = asprs
        classification = table[np.asarray(cloud["class"], np.uint8)]
    if "keep" in cloud:
        removed = np.asarray(cloud["keep"]) == 0
        classification = np.where(removed, LAS_REMOVED, classification).astype(np.uint8)
        las.withheld = removed.astype(np.uint8)
    las.classification = classification
    if "angle" in cloud:
        las.scan_angle = np.round(
            np.rad2deg(np.asarray(cloud["angle"], np.float64)) / 0.006
        ).astype(np.int16)
    if colour:
        for c in _COLOUR:  # LAS colours are 16-bit
            setattr(las, c, np.asarray(cloud[c], np.uint16) * 257)
    for name, arr in extra:
        las[name] = arr
    with atomic_path(path) as tmp:
        las.write(str(tmp))
    return path


def read_las(path: str | Path) -> dict[str, np.ndarray]:
    """Read a LAS/LAZ file into {field: array}: x y z, time (gps_time) and every extra dimension."""
    import laspy

    path = Path(path)
    try:
        las = laspy.read(str(path))
    except (OSError, laspy.errors.LaspyException) as err:
        msg = f"{path}: not a readable LAS file: {err}"
        raise CloudFileError(msg) from err
    out = {
        "x": np.asarray(las.x, np.float64),
        "y": np.asarray(las.y, np.float64),
        "z": np.asarray(las.z, np.float64),
    }
    dims = set(las.point_format.dimension_names)
    if "gps_time" in dims:
        out["time"] = np.asarray(las.gps_time, np.float64)
    if {"red", "green", "blue"} <= dims:
        for c in _COLOUR:
            out[c] = (np.asarray(las[c]) // 257).astype(np.uint8)
    for name in las.point_format.extra_dimension_names:
        out[name] = np.asarray(las[name])
    return out
