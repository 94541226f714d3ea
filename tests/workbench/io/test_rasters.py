"""Height-map rasters read back by GDAL (rasterio) and Pillow, with georeference and nodata."""

from __future__ import annotations

import warnings

import numpy as np
import pytest
import rasterio

from tests.workbench.conftest import CELL, N_X, N_Y, ORIGIN
from workbench.io import export, load
from workbench.io.rasters import (
    NODATA,
    RasterError,
    png16_scale,
    read_png16,
    write_ascii_grid,
    write_geotiff,
    write_png16,
)

#: world points inside known cells of the synthetic map (away from cell edges)
PROBES = [(3, 2), (6, 4), (39, 26), (0, 0), (25, 15), (12, 19)]


def _world(m: int, n: int) -> tuple[float, float]:
    return ORIGIN[0] + (m + 0.5) * CELL, ORIGIN[1] + (n + 0.5) * CELL


def _check_georeferenced(src, layers, band: np.ndarray) -> None:
    """The raster puts every map cell at its world position, unknown cells are nodata."""
    assert (src.width, src.height) == (N_X, N_Y)
    assert src.transform.c == pytest.approx(ORIGIN[0])
    assert src.transform.f == pytest.approx(ORIGIN[1] + N_Y * CELL)
    assert src.transform.a == pytest.approx(CELL) and src.transform.e == pytest.approx(-CELL)
    assert src.nodata == NODATA
    height = layers.layers["height"]
    for m, n in PROBES:
        row, col = src.index(*_world(m, n))
        if np.isnan(height[m, n]):
            assert band[row, col] == NODATA
        else:
            assert band[row, col] == pytest.approx(height[m, n], abs=1e-5)
    # every unknown cell and only those is nodata
    mask = src.read_masks(1) == 0
    unknown_rows = np.isnan(height).T[::-1]
    np.testing.assert_array_equal(mask, unknown_rows)


def test_geotiff_read_by_rasterio(tmp_path, layers) -> None:
    path = write_geotiff(tmp_path / "dem.tif", layers, layer_names=("height", "memory"))
    with rasterio.open(path) as src:
        assert src.count == 2 and src.dtypes == ("float32", "float32")
        assert src.descriptions == ("height", "memory")
        assert src.crs is not None and "metre" in src.crs.to_wkt()
        _check_georeferenced(src, layers, src.read(1))
        memory = src.read(2)
        row, col = src.index(*_world(5, 4))
        assert memory[row, col] == 9
        assert float(src.tags()["cell_m"]) == CELL


def test_geotiff_keeps_a_real_crs_from_the_map(tmp_path, layers) -> None:
    layers.meta["crs"] = "EPSG:32633"
    path = write_geotiff(tmp_path / "utm.tif", layers)
    with rasterio.open(path) as src:
        assert src.crs.to_epsg() == 32633
    assert load(path).meta["crs"] == "EPSG:32633"


def test_ascii_grid_read_by_gdal(tmp_path, layers) -> None:
    path = write_ascii_grid(tmp_path / "h.asc", layers)
    text = path.read_text().splitlines()
    assert text[:6] == [
        f"ncols {N_X}",
        f"nrows {N_Y}",
        f"xllcorner {ORIGIN[0]:.9f}",
        f"yllcorner {ORIGIN[1]:.9f}",
        f"cellsize {CELL:.9f}",
        "NODATA_value -9999",
    ]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", rasterio.errors.NotGeoreferencedWarning)
        with rasterio.open(path) as src:
            assert src.driver == "AAIGrid"
            _check_georeferenced(src, layers, src.read(1))


@pytest.mark.parametrize("suffix", [".tif", ".asc"])
def test_raster_loads_back_into_the_same_map(tmp_path, layers, suffix) -> None:
    out = export(layers, tmp_path / f"h{suffix}")
    back = load(out.paths[0])
    np.testing.assert_allclose(back.origin, layers.origin, atol=1e-9)
    assert back.cell == pytest.approx(CELL)
    np.testing.assert_allclose(back.layers["height"], layers.layers["height"], atol=1e-5)


def test_png16_pixels_give_metres_with_the_manifest_scale(tmp_path, layers) -> None:
    from PIL import Image

    out = export(layers, tmp_path / "h16.png", fmt="png16")
    info = out.info
    assert info["scale_m"] == 0.001 and info["nodata"] == 0
    with Image.open(out.paths[0]) as img:
        assert img.mode.startswith("I;16") and img.size == (N_X, N_Y)
        pixels = np.asarray(img).astype(np.int64)
        assert float(img.text["workbench:scale_m"]) == info["scale_m"]
    height = layers.layers["height"]
    rows = height.T[::-1]
    known = np.isfinite(rows)
    np.testing.assert_array_equal(pixels == 0, ~known)
    metres = info["offset_m"] + pixels * info["scale_m"]
    np.testing.assert_allclose(metres[known], rows[known], atol=info["scale_m"] / 2 + 1e-12)
    assert pixels[known].min() == 1
    # GDAL reads the same pixels
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", rasterio.errors.NotGeoreferencedWarning)
        with rasterio.open(out.paths[0]) as src:
            np.testing.assert_array_equal(src.read(1), pixels)
    back, back_info = read_png16(out.paths[0])
    np.testing.assert_allclose(back, height, atol=info["scale_m"] / 2 + 1e-12)
    assert back_info["offset_m"] == info["offset_m"]
    assert load(out.paths[0], fmt="png16").origin.tolist() == list(ORIGIN)


def test_png16_scale_grows_for_tall_spans_and_rejects_too_fine_a_scale(tmp_path, layers) -> None:
    tall = np.array([0.0, 100.0])
    scale, offset = png16_scale(tall)
    assert scale == 0.002 and (tall.max() - offset) / scale <= 65535
    with pytest.raises(
        RasterError, match=r"span of 100.000 m does not fit 16 bits at scale 0.001 m"
    ):
        png16_scale(tall, scale=0.001)
    with pytest.raises(RasterError, match=r"has no layer 'gradient'"):
        write_png16(tmp_path / "x.png", layers, layer="gradient")


def test_colour_pngs_are_images_of_the_map(tmp_path, layers) -> None:
    from PIL import Image

    for fmt in ("height-png", "obstacles-png"):
        path = export(layers, tmp_path / f"{fmt}.png", fmt=fmt).paths[0]
        with Image.open(path) as img:
            rgb = np.asarray(img.convert("RGB")).astype(float)
        assert rgb.shape[0] > 200 and rgb.shape[1] > 400 and rgb.std() > 20
