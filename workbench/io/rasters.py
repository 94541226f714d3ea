"""Height maps (eq. 7, 11) as rasters for GIS and image tools: GeoTIFF, ESRI ASCII grid, 16-bit PNG.

`MapLayers` keeps axis 0 = world x and axis 1 = world y; every raster here is north-up (row 0
is the largest y, column 0 the smallest x), so layers are transposed and flipped on the way out
and back on the way in. The raster's upper-left corner is (x_min, y_max); unknown cells are
`nodata` (−9999 by default) in GeoTIFF and ASCII grids and 0 in the 16-bit PNG.
"""

from __future__ import annotations

import math
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from workbench.atomic import atomic_path, write_text_atomic
from workbench.io.errors import FormatError
from workbench.io.georef import LOCAL_CRS_WKT, georef_of

__all__ = [
    "NODATA",
    "RasterError",
    "from_north_up",
    "north_up",
    "png16_scale",
    "read_png16",
    "read_raster",
    "write_ascii_grid",
    "write_geotiff",
    "write_png16",
]

NODATA = -9999.0


class RasterError(FormatError):
    """A layer cannot be written as a raster, or a raster file is unreadable; names the file."""


def north_up(layer: np.ndarray) -> np.ndarray:
    """(n_x, n_y) map layer → (n_y, n_x) image rows, row 0 = largest y (north)."""
    return np.ascontiguousarray(np.asarray(layer).T[::-1])


def from_north_up(image: np.ndarray) -> np.ndarray:
    """Inverse of `north_up`: (n_y, n_x) image rows → (n_x, n_y) map layer."""
    return np.ascontiguousarray(np.asarray(image)[::-1].T)


def _layer(layers: Any, name: str, where: Path) -> np.ndarray:
    if name not in layers.layers:
        msg = f"{where}: the map has no layer {name!r} (it has {', '.join(layers.layers)})"
        raise RasterError(msg)
    values = np.asarray(layers.layers[name], np.float64)
    if name == "memory":
        values = np.where(values < 0, np.nan, values)
    return values


def _crs(layers: Any) -> Any:
    from rasterio.crs import CRS

    crs = georef_of(layers).crs
    return CRS.from_user_input(crs) if crs else CRS.from_wkt(LOCAL_CRS_WKT)


def write_geotiff(
    path: str | Path,
    layers: Any,
    *,
    layer_names: tuple[str, ...] = ("height",),
    nodata: float = NODATA,
) -> Path:
    """A float32 GeoTIFF DEM, one band per layer, unknown cells = `nodata`.

    The transform puts the upper-left corner at (x_min, y_max) with square `cell` pixels, placed
    by the map's georeference (`workbench.io.georef`: origin and heading in its CRS; a rotated
    transform when the heading is not 0); without one the CRS is the local metric frame.
    Band descriptions name the layers; tags record cell, quantum and units.
    """
    import rasterio
    from affine import Affine

    path = Path(path)
    bands = [north_up(_layer(layers, name, path)) for name in layer_names]
    x_min, _, _, y_max = layers.extent()
    n_y, n_x = bands[0].shape
    profile = {
        "driver": "GTiff",
        "width": n_x,
        "height": n_y,
        "count": len(bands),
        "dtype": "float32",
        "nodata": nodata,
        "transform": georef_of(layers).affine()
        @ Affine(layers.cell, 0.0, x_min, 0.0, -layers.cell, y_max),
        "crs": _crs(layers),
        "compress": "deflate",
    }
    with atomic_path(path) as tmp:
        with rasterio.open(tmp, "w", **profile) as dst:
            for k, (name, band) in enumerate(zip(layer_names, bands, strict=True), start=1):
                dst.write(np.where(np.isfinite(band), band, nodata).astype(np.float32), k)
                dst.set_band_description(k, name)
                dst.update_tags(k, layer=name, units="count" if name == "memory" else "m")
            dst.update_tags(
                cell_m=repr(float(layers.cell)),
                quantum_m=repr(float(layers.quantum)),
                software="turret-workbench",
            )
    return path


def write_ascii_grid(
    path: str | Path, layers: Any, *, layer: str = "height", nodata: float = NODATA
) -> Path:
    """An ESRI ASCII grid (`.asc`, GDAL's AAIGrid): north-up rows, lower-left corner header, and
    the CRS in a `.prj` beside it (the local frame without one). The grid cannot be rotated: a
    georeference with a heading is an error (use the GeoTIFF)."""
    path = Path(path)
    image = north_up(_layer(layers, layer, path))
    georef = georef_of(layers)
    if georef.rotated:
        msg = f"{path}: an ESRI ASCII grid cannot be rotated (heading {math.degrees(georef.heading):g} deg); use the GeoTIFF"
        raise RasterError(msg)
    x_min, _, y_min, _ = layers.extent()
    x_min, y_min = (float(v) for v in georef.to_crs(x_min, y_min))
    write_text_atomic(path.with_suffix(".prj"), georef.wkt() + "\n")
    n_y, n_x = image.shape
    lines = [
        f"ncols {n_x}",
        f"nrows {n_y}",
        f"xllcorner {x_min:.9f}",
        f"yllcorner {y_min:.9f}",
        f"cellsize {layers.cell:.9f}",
        f"NODATA_value {nodata:g}",
    ]
    values = np.where(np.isfinite(image), image, nodata)
    body = [
        " ".join(f"{v:g}" if v == nodata else f"{v:.5f}" for v in row) for row in values.tolist()
    ]
    return write_text_atomic(path, "\n".join(lines + body) + "\n")


def read_raster(path: str | Path, *, quantum: float = 0.02) -> Any:
    """Read a GeoTIFF or ASCII grid written here (or any north-up single-cell-size raster) into
    `MapLayers`: band 1 (or the band named "height") becomes the height layer, nodata → NaN."""
    import rasterio

    from workbench.maps.layers import LAYER_DTYPES, MapLayers

    path = Path(path)
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", rasterio.errors.NotGeoreferencedWarning)
            src = rasterio.open(path)
    except rasterio.errors.RasterioIOError as err:
        msg = f"{path}: not a readable raster: {err}"
        raise RasterError(msg, path=path) from err
    with src:
        t = src.transform
        if abs(t.b) > 0 or abs(t.d) > 0 or not math.isclose(t.a, -t.e, rel_tol=1e-9):
            msg = f"{path}: the raster is rotated or its pixels are not square (transform {tuple(t)[:6]})"
            raise RasterError(msg, path=path)
        names = [d or f"band{k}" for k, d in enumerate(src.descriptions, start=1)]
        if "height" not in names:
            names[0] = "height"
        found: dict[str, np.ndarray] = {}
        for k, name in enumerate(names, start=1):
            if name not in LAYER_DTYPES:
                continue
            band = src.read(k, masked=True).astype(np.float64).filled(np.nan)
            layer = from_north_up(band)
            if name == "memory":
                layer = np.where(np.isnan(layer), -1, layer)
            found[name] = layer
        tags = src.tags()
        cell = float(t.a)
        origin = (t.c, t.f - src.height * cell)
        meta = {"source": str(path)}
        if src.crs is not None and not src.crs.to_wkt().startswith("LOCAL_CS"):
            meta["crs"] = src.crs.to_string()
    return MapLayers(
        origin=np.array(origin),
        cell=cell,
        quantum=float(tags.get("quantum_m", quantum)),
        layers=found,
        meta=meta,
    )


def png16_scale(height: np.ndarray, *, scale: float | None = None) -> tuple[float, float]:
    """(scale_m, offset_m) so that pixel = round((h − offset)/scale) fits 1 … 65535.

    The lowest known height maps to pixel 1 (0 is nodata). `scale` defaults to 1 mm, coarser
    only when the height span needs it.
    """
    known = height[np.isfinite(height)]
    if known.size == 0:
        return (scale or 0.001), 0.0
    span = float(known.max() - known.min())
    if scale is None:
        scale = 0.001
        while span / scale > 65533:
            scale *= 2
    elif span / scale > 65533:
        msg = f"a height span of {span:.3f} m does not fit 16 bits at scale {scale} m; use >= {span / 65533:.6f}"
        raise RasterError(msg)
    offset = math.floor(float(known.min()) / scale) * scale - scale
    return scale, offset


def write_png16(
    path: str | Path, layers: Any, *, layer: str = "height", scale: float | None = None
) -> tuple[Path, dict[str, Any]]:
    """A north-up 16-bit greyscale PNG: height = offset_m + pixel · scale_m, pixel 0 = unknown.

    Returns the path and {scale_m, offset_m, nodata, layer} (for the manifest); the same keys are
    in the PNG's text chunks as `workbench:scale_m` etc.
    """
    from PIL import Image
    from PIL.PngImagePlugin import PngInfo

    path = Path(path)
    image = north_up(_layer(layers, layer, path))
    scale_m, offset_m = png16_scale(image, scale=scale)
    known = np.isfinite(image)
    pixels = np.zeros(image.shape, np.uint16)
    pixels[known] = np.clip(np.rint((image[known] - offset_m) / scale_m), 1, 65535)
    info = {
        "layer": layer,
        "scale_m": scale_m,
        "offset_m": offset_m,
        "nodata": 0,
        "origin_x_m": float(layers.origin[0]),
        "origin_y_m": float(layers.origin[1]),
        "cell_m": float(layers.cell),
    }
    text = PngInfo()
    for key, value in info.items():
        text.add_text(f"workbench:{key}", repr(value) if isinstance(value, float) else str(value))
    text.add_text(
        "Description",
        f"{layer}: metres = {offset_m!r} + pixel * {scale_m!r}; pixel 0 = unknown; north up",
    )
    with atomic_path(path) as tmp:
        Image.fromarray(pixels).save(tmp, format="PNG", pnginfo=text)
    return path, info


def read_png16(path: str | Path) -> tuple[np.ndarray, dict[str, Any]]:
    """Read a PNG written by `write_png16`: the (n_x, n_y) layer in metres (NaN unknown) and its info."""
    from PIL import Image

    path = Path(path)
    with Image.open(path) as img:
        pixels = np.asarray(img).astype(np.int64)
        text = dict(getattr(img, "text", {}))
    try:
        scale_m = float(text["workbench:scale_m"])
        offset_m = float(text["workbench:offset_m"])
    except KeyError as err:
        msg = f"{path}: not a workbench 16-bit PNG (no {err.args[0]!r} text chunk)"
        raise RasterError(msg, path=path) from err
    metres = np.where(pixels == 0, np.nan, offset_m + pixels * scale_m)
    info: dict[str, Any] = {
        "layer": text.get("workbench:layer", "height"),
        "scale_m": scale_m,
        "offset_m": offset_m,
        "nodata": 0,
    }
    for key in ("origin_x_m", "origin_y_m", "cell_m"):
        if f"workbench:{key}" in text:
            info[key] = float(text[f"workbench:{key}"])
    return from_north_up(metres), info
