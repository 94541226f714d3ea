"""LAS 1.4 point clouds for survey tools (point format 6, or 7 with colours), with laspy.

Every per-point field the LAS standard has no dimension for is an extra-bytes dimension. Points
with a non-finite x, y or z are dropped before laspy sees them (they would make the offset NaN
and every point unreadable); the count is returned by `write_las` and logged.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from workbench.atomic import atomic_path
from workbench.io.cloud_fields import CloudFileError, check_cloud, finite_cloud

__all__ = ["LAS_CLASSIFICATION", "LAS_REMOVED", "las_fields", "read_las", "write_las"]

#: ASPRS LAS classification codes used for the `class` field (64 = first user-definable code)
LAS_CLASSIFICATION = {0: 1, 1: 2, 2: 64}
#: LAS classification of a reading the filter removed (ASPRS 7, "low point (noise)")
LAS_REMOVED = 7
_COLOUR = ("red", "green", "blue")

_LAS_STANDARD = {"x", "y", "z", "time", "red", "green", "blue", "intensity"}


def write_las(
    path: str | Path,
    cloud: dict[str, np.ndarray],
    *,
    scale: float = 1e-4,
    georef: Any = None,
    time_origin: float | None = None,
) -> Path:
    """Write LAS 1.4 (point format 6, or 7 with colours) with laspy.

    Points with a NaN or inf coordinate are dropped first (logged). Coordinates are stored as
    integers of `scale` metres (0.1 mm) from an offset at the finite points' floor metre, placed
    by `georef` (`workbench.io.georef.Georef`: x, y → E, N of its CRS); the CRS (or the local
    engineering frame) is an OGC WKT VLR with the global-encoding WKT bit set. `time` becomes
    gps_time: with `time_origin` (Unix seconds of time 0, e.g. the run's start) adjusted standard
    GPS time (global encoding bit 0), else seconds as they are (GPS week time); `class` the
    ASPRS classification (unknown → 1, ground → 2,
    obstacle → 64); a point the filter removed (`keep` = 0) is
    classification 7 (noise) with the withheld flag; the beam angle is also the scan angle.
    Every other field is an extra-bytes dimension with its own dtype, so nothing is lost.
    """
    import laspy

    path = Path(path)
    check_cloud(cloud, str(path))
    cloud, _ = finite_cloud(cloud, where=str(path))
    n = int(np.shape(cloud["x"])[0])
    colour = all(c in cloud for c in _COLOUR)
    from workbench.io.georef import Georef, gps_time

    georef = georef if georef is not None else Georef()
    header = laspy.LasHeader(point_format=7 if colour else 6, version="1.4")
    header.vlrs.append(laspy.vlrs.known.WktCoordinateSystemVlr(georef.wkt()))
    header.global_encoding.wkt = True
    xyz = np.column_stack([cloud["x"], cloud["y"], cloud["z"]]).astype(np.float64)
    xyz[:, 0], xyz[:, 1] = georef.to_crs(xyz[:, 0], xyz[:, 1])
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
        seconds = np.asarray(cloud["time"], np.float64)
        if time_origin is not None:
            seconds = gps_time(time_origin + seconds, adjusted=True)
            las.header.global_encoding.gps_time_type = laspy.header.GpsTimeType.STANDARD
        las.gps_time = seconds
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
        raise CloudFileError(msg, path=path) from err
    return las_fields(las)


def las_fields(las: Any, standard: tuple[str, ...] = ()) -> dict[str, np.ndarray]:
    """{field: array} of a read `laspy.LasData`: x y z (scaled, float64), time (gps_time), the
    `standard` point-format dimensions present (e.g. intensity), 8-bit colours and every
    extra-bytes dimension."""
    out = {
        "x": np.asarray(las.x, np.float64),
        "y": np.asarray(las.y, np.float64),
        "z": np.asarray(las.z, np.float64),
    }
    dims = set(las.point_format.dimension_names)
    if "gps_time" in dims:
        out["time"] = np.asarray(las.gps_time, np.float64)
    for name in standard:
        if name in dims:
            out[name] = np.asarray(las[name])
    if {"red", "green", "blue"} <= dims:
        for c in _COLOUR:
            out[c] = (np.asarray(las[c]) // 257).astype(np.uint8)
    for name in las.point_format.extra_dimension_names:
        out[name] = np.asarray(las[name])
    return out
