"""The obstacles of a map as a GeoPackage (OGC GPKG, written with pyogrio/GDAL): one
MultiPolygon feature per obstacle, its cell outline, in the map's CRS (`workbench.io.georef`;
the local engineering frame without one: `georef.LOCAL_CRS_WKT`, which GDAL reads as an
engineering CRS) with the obstacle record as attributes; GeoPackage 1.3.
"""

from __future__ import annotations

import json
import struct
from pathlib import Path
from typing import Any

import numpy as np

from workbench.atomic import atomic_path
from workbench.errors import WorkbenchError

__all__ = ["GPKG_VERSION", "GeoPackageError", "multipolygon_wkb", "write_obstacles_gpkg"]

#: the GeoPackage version written (application_id GPKG, user_version 10300)
GPKG_VERSION = "1.3"
_ENDIAN = b"\x01"  # little-endian WKB
_MULTIPOLYGON, _POLYGON = 6, 3


class GeoPackageError(WorkbenchError, ValueError):
    """A GeoPackage that cannot be written; names the file."""


def multipolygon_wkb(polygons: list[list[list[tuple[float, float]]]]) -> bytes:
    """ISO WKB of a MultiPolygon: polygons of closed rings of (x, y)."""
    out = [_ENDIAN, struct.pack("<II", _MULTIPOLYGON, len(polygons))]
    for rings in polygons:
        out += [_ENDIAN, struct.pack("<II", _POLYGON, len(rings))]
        for ring in rings:
            xy = np.asarray(ring, "<f8").reshape(-1, 2)
            out += [struct.pack("<I", xy.shape[0]), xy.tobytes()]
    return b"".join(out)


def write_obstacles_gpkg(path: str | Path, layers: Any, *, layer: str = "obstacles") -> Path:
    """Write the obstacle footprints of `layers` to the GeoPackage `path` (replaced whole).

    Attributes: id, cells, area_m2, max_height (m, NULL unknown), memory, and the whole record
    as JSON in `record`. Coordinates: the map's georeference applied (E, N of its CRS).
    """
    from pyogrio.raw import write as ogr_write

    from workbench.io.georef import georef_of
    from workbench.io.obstacles import obstacle_footprints

    path = Path(path)
    georef = georef_of(layers)
    geometries, ids, cells, areas, heights, memories, records = [], [], [], [], [], [], []
    for rec, polygons in obstacle_footprints(layers):
        projected = []
        for polygon in polygons:
            rings = []
            for ring in polygon:
                xy = np.asarray(ring, np.float64).reshape(-1, 2)
                e, n = georef.to_crs(xy[:, 0], xy[:, 1])
                rings.append(list(zip(e.tolist(), n.tolist(), strict=True)))
            projected.append(rings)
        geometries.append(multipolygon_wkb(projected))
        ids.append(int(rec["id"]))
        cells.append(int(rec.get("cells") or 0))
        areas.append(float(rec.get("area_m2") or 0.0))
        height = rec.get("max_height")
        heights.append(np.nan if height is None else float(height))
        memories.append(int(rec.get("memory") or 0))
        records.append(json.dumps(rec, allow_nan=False))
    fields = ["id", "cells", "area_m2", "max_height", "memory", "record"]
    data = [
        np.asarray(ids, np.int64),
        np.asarray(cells, np.int64),
        np.asarray(areas, np.float64),
        np.asarray(heights, np.float64),
        np.asarray(memories, np.int64),
        np.asarray(records, dtype=object),
    ]
    with atomic_path(path) as tmp:
        tmp.unlink()  # GDAL creates the file itself
        try:
            ogr_write(
                str(tmp),
                np.asarray(geometries, dtype=object),
                data,
                fields,
                layer=layer,
                driver="GPKG",
                geometry_type="MultiPolygon",
                crs=georef.crs if georef.crs else georef.wkt(),
                # 1.3, not GDAL 3.12's default 1.4: GDAL 3.6 and the OGC validator of 1.3 read it
                dataset_options={"VERSION": GPKG_VERSION},
            )
        except Exception as err:  # GDAL's errors come as several pyogrio types
            msg = f"{path}: the GeoPackage cannot be written: {err}"
            raise GeoPackageError(msg) from err
    return path
