"""LAS 1.4 point clouds for survey tools (point format 6, or 7 with colours), with laspy; a
``.laz`` path is LAZ-compressed (lazrs).

Fields named after a LAS standard dimension (intensity, classification, return_number, ...) go
into it; every other per-point field is an extra-bytes dimension whose description gives its
unit (`EXTRA_DESCRIPTIONS`). Every point is a single return (return 1 of 1). Points with a
non-finite x, y or z are dropped before laspy sees them (they would make the offset NaN and every
point unreadable); the count is returned by `write_las` and logged.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from workbench.atomic import atomic_path
from workbench.io.cloud_fields import CloudFileError, check_cloud, finite_cloud

__all__ = [
    "EXTRA_DESCRIPTIONS",
    "LAS_CLASSIFICATION",
    "LAS_REMOVED",
    "las_fields",
    "read_las",
    "write_las",
]

#: ASPRS LAS classification codes used for the `class` field (64 = first user-definable code)
LAS_CLASSIFICATION = {0: 1, 1: 2, 2: 64}
#: LAS classification of a reading the filter removed (ASPRS 7, "low point (noise)")
LAS_REMOVED = 7
_COLOUR = ("red", "green", "blue")

#: the standard dimensions of point formats 6/7 a cloud field of the same name is written to
_LAS_STANDARD = frozenset(
    {
        "intensity",
        "return_number",
        "number_of_returns",
        "synthetic",
        "key_point",
        "withheld",
        "overlap",
        "scanner_channel",
        "scan_direction_flag",
        "edge_of_flight_line",
        "classification",
        "user_data",
        "scan_angle",
        "point_source_id",
    }
)
#: the extra-bytes descriptions (LAS: at most 32 characters) of the workbench's cloud fields,
#: with their units; tilt keeps the workbench's sign, the opposite of REP 103's pitch
EXTRA_DESCRIPTIONS = {
    "range": "range (m)",
    "angle": "beam angle in scan plane (rad)",
    "pan": "turret pan, REP 103 yaw (rad)",
    "tilt": "tilt (rad) <0 down, = -REP103",
    "beam": "beam index in the scan",
    "scan": "scan index in the run",
    "label": "ground-truth label code",
    "keep": "filter: 1 kept, 0 removed",
    "class": "map class 0 unk 1 ground 2 obst",
    "obstacle": "obstacle id (0 none)",
}


def write_las(
    path: str | Path,
    cloud: dict[str, np.ndarray],
    *,
    scale: float = 1e-4,
    georef: Any = None,
    time_origin: float | None = None,
) -> Path:
    """Write LAS 1.4 (point format 6, or 7 with colours) with laspy; LAZ (lazrs) when `path`
    ends in ``.laz``.

    Points with a NaN or inf coordinate are dropped first (logged). Coordinates are stored as
    integers of `scale` metres (0.1 mm) from an offset at the finite points' floor metre, placed
    by `georef` (`workbench.io.georef.Georef`: x, y → E, N of its CRS); the CRS (or the local
    engineering frame) is an OGC WKT VLR with the global-encoding WKT bit set. `time` becomes
    gps_time: with `time_origin` (Unix seconds of time 0, e.g. the run's start) adjusted standard
    GPS time (global encoding bit 0), else seconds as they are (GPS week time). Every point is
    return 1 of 1 unless the cloud has return_number / number_of_returns. A `classification`
    field (a cloud read from LAS) is written as it is and `class` as an extra dimension; else
    `class` is the ASPRS classification (unknown → 1, ground → 2, obstacle → 64); a point the
    filter removed (`keep` = 0) is classification 7 (noise) with the withheld flag; the beam
    angle is also the scan angle. Colours of 0–255 are scaled to 16 bits (× 257), 16-bit ones
    kept. Every other field is an extra-bytes dimension with its own dtype and a description
    with its unit (`EXTRA_DESCRIPTIONS`), so nothing is lost.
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
    own_class = "classification" in cloud  # the cloud's LAS classes win over the map's
    if "time" not in cloud and "gps_time" in cloud:  # a cloud from PDAL's PCD (GpsTime)
        cloud = {**cloud, "time": cloud["gps_time"]}
    # the point format's own dimensions (gps_time, X, red …) are never extra bytes too
    reserved = {"x", "y", "z", "time", *_COLOUR, *header.point_format.dimension_names}
    extra = []
    for name, values in cloud.items():
        if name in reserved or name in _LAS_STANDARD:
            continue
        if name == "class" and not own_class:
            continue
        arr = np.asarray(values)
        if arr.dtype == np.bool_:
            arr = arr.astype(np.uint8)
        extra.append((name, arr))
    header.add_extra_dims(
        [
            laspy.ExtraBytesParams(
                name=name, type=arr.dtype, description=EXTRA_DESCRIPTIONS.get(name, name)[:32]
            )
            for name, arr in extra
        ]
    )
    las = laspy.LasData(header)
    las.x, las.y, las.z = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    if "time" in cloud:
        seconds = np.asarray(cloud["time"], np.float64)
        if time_origin is not None:
            seconds = gps_time(time_origin + seconds, adjusted=True)
            las.header.global_encoding.gps_time_type = laspy.header.GpsTimeType.STANDARD
        las.gps_time = seconds
    las.return_number = np.ones(n, np.uint8)  # LAS 1.4: returns count from 1; 0 is invalid
    las.number_of_returns = np.ones(n, np.uint8)
    if "intensity" in cloud:  # a standard LAS dimension (uint16), not an extra one
        las.intensity = np.clip(np.round(np.asarray(cloud["intensity"], np.float64)), 0, 65535)
    classification = np.ones(n, np.uint8)
    if "class" in cloud and not own_class:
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
    for name in sorted(_LAS_STANDARD & set(cloud) - {"intensity"}):
        las[name] = np.asarray(cloud[name])  # the cloud's own (read from a LAS) win
    if colour:
        rgb = np.stack([np.asarray(cloud[c]) for c in _COLOUR])
        wide = rgb.dtype.itemsize > 1 and rgb.size and int(rgb.max()) > 255
        for k, c in enumerate(_COLOUR):  # LAS colours are 16-bit
            setattr(las, c, rgb[k].astype(np.uint16) * (1 if wide else 257))
    for name, arr in extra:
        las[name] = arr
    with atomic_path(path) as tmp:
        if path.suffix.lower() == ".laz":
            las.write(str(tmp), do_compress=True, laz_backend=laspy.LazBackend.Lazrs)
        else:
            las.write(str(tmp), do_compress=False)
    return path


def read_las(path: str | Path) -> dict[str, np.ndarray]:
    """Read a LAS/LAZ file into {field: array}: x y z, time (gps_time), intensity,
    classification, return_number, number_of_returns, colours and every extra dimension."""
    import laspy

    path = Path(path)
    try:
        las = laspy.read(str(path))
    except (OSError, laspy.errors.LaspyException) as err:
        msg = f"{path}: not a readable LAS file: {err}"
        raise CloudFileError(msg, path=path) from err
    return las_fields(las, ("intensity", "classification", "return_number", "number_of_returns"))


def las_fields(las: Any, standard: tuple[str, ...] = ()) -> dict[str, np.ndarray]:
    """{field: array} of a read `laspy.LasData`: x y z (scaled, float64), time (gps_time), the
    `standard` point-format dimensions present (e.g. intensity), 8-bit colours (16-bit values
    shifted down; files that store 8-bit values in the 16-bit fields, all ≤ 255, kept as they
    are) and every extra-bytes dimension (an array one, like laspy's ``Colors`` of 3 values,
    as ``Colors_0`` … ``Colors_2``)."""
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
        rgb = np.stack([np.asarray(las[c], np.uint16) for c in _COLOUR])
        shift = 8 if rgb.size and int(rgb.max()) > 255 else 0
        for k, c in enumerate(_COLOUR):
            out[c] = (rgb[k] >> shift).astype(np.uint8)
    for name in las.point_format.extra_dimension_names:
        values = np.asarray(las[name])
        if values.ndim == 2:  # an array dimension (laspy's `3f8`, undocumented bytes): per part
            for k in range(values.shape[1]):
                out[f"{name}_{k}"] = values[:, k]
        else:
            out[name] = values
    return out
