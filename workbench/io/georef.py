"""Where the map frame lies on the Earth: one georeference for every GIS export.

The map frame (x, y metres, z up; `MapLayers.origin` is in it) is placed in a projected CRS by
an origin (E, N) and a heading: a map point (x, y) lands at

    E' = E + x·cos(h) − y·sin(h),   N' = N + x·sin(h) + y·cos(h)

with h the angle of the map's +x axis counter-clockwise from grid east (radians inside;
``--origin E,N,heading_deg`` on the command line). Without a CRS every export uses the same
local engineering frame (`LOCAL_CRS_WKT`, the map metres unchanged), so GDAL reads the GeoTIFF,
ASCII grid, LAS, GeoJSON and GeoPackage at the same coordinates. GeoJSON is RFC 7946: WGS 84
longitude/latitude (via pyproj) when there is a CRS.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np

from workbench.errors import WorkbenchError

__all__ = [
    "LOCAL_CRS_WKT",
    "Georef",
    "GeorefError",
    "georef_of",
    "georeference",
    "gps_time",
    "parse_origin",
]

#: a local metric frame (x east, y north, metres) for maps that are not georeferenced
LOCAL_CRS_WKT = (
    'LOCAL_CS["workbench map frame",UNIT["metre",1],AXIS["Easting",EAST],AXIS["Northing",NORTH]]'
)


class GeorefError(WorkbenchError, ValueError):
    """A CRS or origin that cannot be used; the message says what was received."""


@dataclass(frozen=True)
class Georef:
    """The map frame in a CRS (see the module docstring).

    crs : str or None — anything pyproj accepts ("EPSG:32633", WKT); None: the local frame.
    easting, northing : float — metres in `crs` of the map frame's (0, 0).
    heading : float — radians, the map's +x axis counter-clockwise from grid east.
    """

    crs: str | None = None
    easting: float = 0.0
    northing: float = 0.0
    heading: float = 0.0

    def __post_init__(self) -> None:
        if self.crs is not None:
            try:
                from pyproj import CRS

                crs = CRS.from_user_input(self.crs)
            except Exception as err:  # pyproj's CRSError and friends
                msg = f"--crs {self.crs!r}: not a coordinate reference system pyproj knows ({err})"
                raise GeorefError(msg) from err
            if crs.is_geographic:
                msg = f"--crs {self.crs!r}: a geographic CRS (degrees); the map needs a projected one in metres, e.g. a UTM zone EPSG:326xx"
                raise GeorefError(msg)
        for name in ("easting", "northing", "heading"):
            if not math.isfinite(getattr(self, name)):
                msg = f"georeference {name} must be finite, got {getattr(self, name)!r}"
                raise GeorefError(msg)

    @property
    def is_local(self) -> bool:
        return self.crs is None

    @property
    def rotated(self) -> bool:
        return abs(math.remainder(self.heading, 2 * math.pi)) > 1e-12

    def affine(self) -> Any:
        """The `affine.Affine` from map (x, y) to CRS (E, N)."""
        from affine import Affine

        c, s = math.cos(self.heading), math.sin(self.heading)
        return Affine(c, -s, self.easting, s, c, self.northing)

    def to_crs(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Map metres → CRS coordinates (E, N)."""
        x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
        c, s = math.cos(self.heading), math.sin(self.heading)
        return self.easting + c * x - s * y, self.northing + s * x + c * y

    def to_lonlat(self, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Map metres → WGS 84 (longitude, latitude) in degrees; needs a CRS."""
        if self.crs is None:
            msg = "to_lonlat: the map is not georeferenced (no CRS)"
            raise GeorefError(msg)
        from pyproj import Transformer

        e, n = self.to_crs(x, y)
        to_wgs84 = Transformer.from_crs(self.crs, "EPSG:4326", always_xy=True)
        lon, lat = to_wgs84.transform(e, n)
        return np.asarray(lon), np.asarray(lat)

    def wkt(self) -> str:
        """The CRS as WKT (OGC WKT 1 for GDAL's .prj and LAS), or the local frame."""
        if self.crs is None:
            return LOCAL_CRS_WKT
        from pyproj import CRS

        return CRS.from_user_input(self.crs).to_wkt("WKT1_GDAL")

    def to_meta(self) -> dict[str, Any]:
        return {
            "crs": self.crs,
            "easting": self.easting,
            "northing": self.northing,
            "heading": self.heading,
        }


def parse_origin(text: str) -> tuple[float, float, float]:
    """``E,N[,heading_deg]`` → (E, N, heading in radians).

    >>> parse_origin("500000,4649776.5,90")
    (500000.0, 4649776.5, 1.5707963267948966)
    """
    parts = [p.strip() for p in str(text).split(",")]
    try:
        values = [float(p) for p in parts]
    except ValueError:
        values = []
    if len(values) not in (2, 3) or not all(math.isfinite(v) for v in values):
        msg = f"--origin {text!r}: expected E,N or E,N,heading_deg in metres of the CRS (e.g. 500000,4649776,30)"
        raise GeorefError(msg)
    heading = math.radians(values[2]) if len(values) == 3 else 0.0
    return values[0], values[1], heading


def georef_of(layers: Any) -> Georef:
    """The georeference a map carries (`meta["georef"]`, or an older `meta["crs"]` alone)."""
    meta = getattr(layers, "meta", {}) or {}
    g = meta.get("georef")
    if isinstance(g, dict):
        return Georef(
            crs=g.get("crs"),
            easting=float(g.get("easting", 0.0)),
            northing=float(g.get("northing", 0.0)),
            heading=float(g.get("heading", 0.0)),
        )
    return Georef(crs=meta.get("crs") or None)


def georeference(layers: Any, georef: Georef) -> Any:
    """A shallow copy of `layers` that carries `georef` (the arrays are shared)."""
    from workbench.maps.layers import MapLayers

    meta = {**layers.meta, "georef": georef.to_meta()}
    meta.pop("crs", None)
    if georef.crs is not None:
        meta["crs"] = georef.crs
    return MapLayers(
        origin=layers.origin,
        cell=layers.cell,
        quantum=layers.quantum,
        layers=dict(layers.layers),
        obstacles=layers.obstacles,
        meta=meta,
    )


#: UTC dates (Unix seconds) from which TAI − UTC grew by one more second after GPS's epoch
_LEAP_SECONDS_SINCE_1980 = (
    362793600, 394329600, 425865600, 489024000, 567993600, 631152000, 662688000, 709948800,
    741484800, 773020800, 820454400, 867715200, 915148800, 1136073600, 1230768000, 1341100800,
    1435708800, 1483228800,
)  # fmt: skip
_GPS_EPOCH_UNIX = 315964800  # 1980-01-06T00:00:00Z


def gps_time(unix: np.ndarray, *, adjusted: bool = True) -> np.ndarray:
    """Unix time (UTC seconds) → GPS time (seconds since 1980-01-06, no leap seconds); with
    `adjusted`, minus 1e9 (LAS 'adjusted standard GPS time', global encoding bit 0)."""
    unix = np.asarray(unix, np.float64)
    leaps = np.searchsorted(np.asarray(_LEAP_SECONDS_SINCE_1980, np.float64), unix, side="right")
    gps = unix - _GPS_EPOCH_UNIX + leaps
    return gps - 1e9 if adjusted else gps
