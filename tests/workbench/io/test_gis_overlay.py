"""GIS exports land where the GeoTIFF lands: read back by GDAL (rasterio, pyogrio) and laspy, the
obstacle polygons (GeoPackage, GeoJSON) and the cloud (LAS) overlay the GeoTIFF cell for cell —
in the local engineering frame, and georeferenced with --crs/--origin (with a heading too)."""

from __future__ import annotations

import json
import math
import struct
from pathlib import Path

import laspy as laspy
import numpy as np
import pyogrio as pyogrio
import pyproj as pyproj
import pytest
import rasterio as rasterio

from tests.workbench.conftest import synthetic_map
from workbench.app.cli import main
from workbench.io.georef import gps_time, parse_origin
from workbench.io.manifest import Manifest
from workbench.io.mapfile import save_map
from workbench.io.ply import write_ply

STARTED = 1_700_000_000.0  # 2023-11-14T22:13:20Z: GPS − UTC = 18 s


def _apply(affine: object, x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    a, b, c, d, e, f = tuple(affine)[:6]
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    return a * x + b * y + c, d * x + e * y + f


def _polygons(wkb: bytes) -> list[list[np.ndarray]]:
    """The rings of a little-endian WKB (Multi)Polygon."""
    pos = 0

    def take(fmt: str) -> tuple:
        nonlocal pos
        out = struct.unpack_from(fmt, wkb, pos)
        pos += struct.calcsize(fmt)
        return out

    def polygon() -> list[np.ndarray]:
        (n_rings,) = take("<I")
        rings = []
        for _ in range(n_rings):
            (n,) = take("<I")
            rings.append(np.array(take(f"<{2 * n}d")).reshape(n, 2))
        return rings

    _, kind = take("<BI")
    if kind == 3:
        return [polygon()]
    (count,) = take("<I")
    out = []
    for _ in range(count):
        take("<BI")
        out.append(polygon())
    return out


@pytest.fixture
def run_dir(tmp_path: Path) -> tuple[Path, np.ndarray]:
    """A map with obstacles and a cloud with one point at the centre of every known cell
    (z = the cell's height); returns the run and each point's memory (eq. 13)."""
    layers = synthetic_map()
    run = tmp_path / "run"
    save_map(run / "map.npz", layers)
    m, n = np.nonzero(~layers.layers["unknown"])
    x = layers.origin[0] + (m + 0.5) * layers.cell
    y = layers.origin[1] + (n + 0.5) * layers.cell
    cloud = {
        "x": x,
        "y": y,
        "z": layers.layers["height"][m, n],
        "time": np.linspace(0.0, 2.0, m.size),
    }
    write_ply(run / "cloud.ply", cloud)
    manifest = Manifest(run, "drive", started=STARTED)
    manifest.add_output(run / "map.npz", "map")
    manifest.write()
    return run, layers.layers["memory"][m, n]


CASES = {
    "local": [],
    "utm": ["--crs", "EPSG:32633", "--origin", "500123.4,4649776.2"],
    "utm-heading": ["--crs", "EPSG:32633", "--origin", "500123.4,4649776.2,30"],
}


@pytest.mark.parametrize("case", list(CASES))
def test_every_geo_export_overlays_the_geotiff(
    run_dir: tuple[Path, np.ndarray], tmp_path: Path, case: str
) -> None:
    run, memory = run_dir
    out = tmp_path / "gis"
    args = CASES[case]
    assert main(["export", str(run), "--format", "all", "--out", str(out), *args]) == 0
    crs = args[1] if args else None

    with rasterio.open(out / "height.tif") as tif:
        transform = tif.transform
        to_pixel = ~transform
        band = {d: k for k, d in enumerate(tif.descriptions, start=1)}
        grid = tif.read(band["memory"])
        if crs:
            assert tif.crs.to_epsg() == 32633
        else:
            assert "workbench map frame" in tif.crs.to_wkt()
    e0, n0, heading = parse_origin(args[3]) if args else (0.0, 0.0, 0.0)
    layers = synthetic_map()
    x_min, _, _, y_max = layers.extent()
    corner = (transform.c, transform.f)  # the upper-left corner: the map's (x_min, y_max), placed
    c, s = math.cos(heading), math.sin(heading)
    want = (e0 + c * x_min - s * y_max, n0 + s * x_min + c * y_max)
    np.testing.assert_allclose(corner, want, atol=1e-6)

    # GeoPackage (GDAL): every obstacle outline runs along pixel edges and covers its cells
    info = pyogrio.read_info(out / "obstacles.gpkg")
    assert info["geometry_type"] == "MultiPolygon"
    if crs:
        assert pyproj.CRS.from_user_input(info["crs"]).to_epsg() == 32633
    meta, _, geometry, fields = pyogrio.raw.read(out / "obstacles.gpkg")
    attrs = dict(zip(meta["fields"], fields, strict=True))
    assert len(geometry) == len(attrs["id"]) >= 3
    gpkg_rings = {}
    for ob_id, cells, wkb in zip(attrs["id"], attrs["cells"], geometry, strict=True):
        polygons = _polygons(bytes(wkb))
        gpkg_rings[int(ob_id)] = polygons
        vertices = np.vstack([r for p in polygons for r in p])
        pixels = np.column_stack(_apply(to_pixel, vertices[:, 0], vertices[:, 1]))
        np.testing.assert_allclose(pixels, np.round(pixels), atol=1e-6)  # on cell edges
        (c0, r0), (c1, r1) = np.round(pixels.min(axis=0)), np.round(pixels.max(axis=0))
        inside = grid[int(r0) : int(r1), int(c0) : int(c1)]
        assert int((inside >= 1).sum()) == int(cells)  # exactly the obstacle's cells

    # GeoJSON (RFC 7946): WGS 84 lon/lat with a CRS, none without; no crs member
    if not crs:  # local metres would be read as degrees: the bundle writes none
        assert not (out / "obstacles.geojson").exists()
    else:
        doc = json.loads((out / "obstacles.geojson").read_text())
        assert "crs" not in doc
        to_crs = pyproj.Transformer.from_crs("EPSG:4326", crs, always_xy=True)
        for feature in doc["features"]:
            coords = feature["geometry"]["coordinates"]
            if feature["geometry"]["type"] == "Polygon":
                coords = [coords]
            for polygon, want_polygon in zip(coords, gpkg_rings[feature["id"]], strict=True):
                for ring, want_ring in zip(polygon, want_polygon, strict=True):
                    ring = np.asarray(ring, np.float64)
                    assert -180 <= ring[:, 0].min() and ring[:, 1].max() <= 90
                    ring = np.column_stack(to_crs.transform(ring[:, 0], ring[:, 1]))
                    np.testing.assert_allclose(
                        ring, want_ring, atol=1e-3
                    )  # a mm: far within a cell
        read = pyogrio.read_info(out / "obstacles.geojson")  # GDAL reads it as WGS 84
        assert pyproj.CRS.from_user_input(read["crs"]).to_epsg() == 4326

    # LAS 1.4: the WKT bit and VLR, adjusted standard GPS time, and every point in its own cell
    las = laspy.read(out / "cloud.las")
    assert las.header.version.minor == 4 and las.header.point_format.id == 6
    assert las.header.global_encoding.wkt
    las_crs = las.header.parse_crs()
    if crs:
        assert las_crs.to_epsg() == 32633
    else:
        assert "workbench map frame" in las.header.vlrs[0].string
    assert las.header.global_encoding.gps_time_type == laspy.header.GpsTimeType.STANDARD
    gps = np.asarray(las.gps_time)
    assert gps[0] == pytest.approx(STARTED - 315964800 + 18 - 1e9, abs=1e-6)
    assert gps_time(np.array([STARTED]))[0] == pytest.approx(gps[0], abs=1e-6)
    cols, rows = _apply(to_pixel, las.x, las.y)
    cell_memory = grid[np.floor(rows).astype(int), np.floor(cols).astype(int)]
    np.testing.assert_array_equal(cell_memory, np.where(memory < 0, -9999, memory))

    # the ASCII grid: the same transform and CRS as the GeoTIFF, unless it would be rotated
    if heading:
        assert not (out / "height.asc").exists()
    else:
        with rasterio.open(out / "height.asc") as asc:
            np.testing.assert_allclose(tuple(asc.transform)[:6], tuple(transform)[:6], atol=1e-6)
            if crs:
                assert asc.crs.to_epsg() == 32633
            else:
                assert "workbench map frame" in asc.crs.to_wkt()


def test_crs_and_origin_errors(run_dir: tuple[Path, np.ndarray], tmp_path: Path, capsys) -> None:
    run, _ = run_dir
    out = str(tmp_path / "x")
    assert main(["export", str(run), "--format", "all", "--out", out, "--origin", "1,2"]) == 2
    assert "--origin 1,2 needs --crs" in capsys.readouterr().err
    assert main(["export", str(run), "--format", "all", "--out", out, "--crs", "EPSG:4326"]) == 2
    assert "a geographic CRS (degrees)" in capsys.readouterr().err
    bad = ["--crs", "EPSG:32633", "--origin", "1,x"]
    assert main(["export", str(run), "--format", "all", "--out", out, *bad]) == 2
    assert "--origin '1,x': expected E,N or E,N,heading_deg" in capsys.readouterr().err
