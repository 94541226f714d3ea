"""Clouds anywhere (issue 24): UTM and 6,000 km coordinates map at any cell with the grid
anchored at the data; several files are one map; every finite point counts (times and sparse
regions); the cell fits the point spacing; units come from the LAS CRS; a map too big for memory
is refused with the cell that fits. The LAS files are written with laspy itself."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from workbench.app.cli import main
from workbench.app.cloudfiles import expand_inputs, read_clouds
from workbench.app.cloudmap import (
    MapMemoryError,
    cloud_defaults,
    grid_anchor,
    map_config_with,
    map_point_cloud,
    nice_cell,
    point_spacing,
)
from workbench.errors import InputError
from workbench.io.cloud_readers import read_cloud
from workbench.io.mapfile import load_map
from workbench.maps.config import MapConfig
from workbench.maps.memory import forget, reference_cell
from workbench.maps.pipeline import map_from_cloud

from ..conftest import SHARED_DATA

ISPRS = SHARED_DATA / "real" / "isprs-terrain"
E0, N0 = 500_000.0, 5_000_000.0


def write_las(path: Path, x, y, z, *, crs=None, gps_time=None, scale=(0.001,) * 3) -> Path:
    """A LAS/LAZ (by suffix) of points in the file's own units, with a CRS VLR if given."""
    import laspy

    header = laspy.LasHeader(point_format=1 if gps_time is not None else 0, version="1.4")
    header.offsets = [float(np.floor(np.min(x))), float(np.floor(np.min(y))), 0.0]
    header.scales = list(scale)
    if crs is not None:
        from pyproj import CRS

        header.add_crs(CRS.from_user_input(crs))
    las = laspy.LasData(header)
    las.x, las.y, las.z = x, y, z
    if gps_time is not None:
        las.gps_time = gps_time
    las.write(str(path))
    return path


def survey(n: int = 200_000, seed: int = 1, e0: float = E0, n0: float = N0):
    """Airborne-like ground over 200 m × 250 m (about 0.5 m spacing) with a 20 m × 20 m
    building 8 m high centred at (e0 + 100, n0 + 100)."""
    rng = np.random.default_rng(seed)
    x = e0 + rng.uniform(0, 200, n)
    y = n0 + rng.uniform(0, 250, n)
    building = (np.abs(x - e0 - 100) < 10) & (np.abs(y - n0 - 100) < 10)
    z = np.where(building, 8.0, 0.0) + 100.0
    return x, y, z


@pytest.fixture(scope="module")
def utm_las(tmp_path_factory) -> Path:
    x, y, z = survey()
    return write_las(tmp_path_factory.mktemp("utm") / "utm.las", x, y, z, crs="EPSG:32633")


def _big_obstacle(layers):
    obs = [ob for r in layers.all_regions() for ob in r.obstacles]
    return max(obs, key=lambda ob: ob["cells"])


# -- 1. anchored at the data ---------------------------------------------------------------------
def test_utm_las_maps_with_defaults_and_keeps_its_crs(tmp_path, utm_las, capsys) -> None:
    """The 200,000-point LAS at E 500,000 N 5,000,000 failed with the TileGrid reach error;
    now it maps, the building sits at its UTM coordinates and the GeoTIFF is in EPSG:32633."""
    run = tmp_path / "run"
    assert main(["map", "--input", str(utm_las), "--out", str(run)]) == 0
    out = capsys.readouterr().out
    assert "from the point spacing" in out
    got = load_map(run / "map.npz")
    x0, x1, y0, y1 = got.extent()
    assert x0 <= E0 + 0.01 and x1 >= E0 + 199.9 and y0 <= N0 + 0.01 and y1 >= N0 + 249.9
    ob = _big_obstacle(got)  # the building's edge: one ring of cells around it
    x_min, y_min, x_max, y_max = ob["bbox"]
    assert abs(x_min - (E0 + 90)) <= 2.5 and abs(x_max - (E0 + 110)) <= 2.5
    assert abs(y_min - (N0 + 90)) <= 2.5 and abs(y_max - (N0 + 110)) <= 2.5
    assert got.meta["georef"]["crs"] == "EPSG:32633"
    assert main(["export", str(run), "--out", str(tmp_path / "h.tif")]) == 0
    import rasterio

    with rasterio.open(tmp_path / "h.tif") as src:
        assert src.crs.to_epsg() == 32633
        left, top = src.bounds.left, src.bounds.top
    assert abs(left - x0) < 1e-6 and abs(top - y1) < 1e-6
    # the obstacles as GeoJSON (RFC 7946: WGS 84): where EPSG:32633 puts the building
    from pyproj import Transformer

    assert main(["export", str(run), "--out", str(tmp_path / "o.geojson")]) == 0
    features = json.loads((tmp_path / "o.geojson").read_text())["features"]
    lon, lat = Transformer.from_crs("EPSG:32633", "EPSG:4326", always_xy=True).transform(
        E0 + 100, N0 + 100
    )
    ring = np.array(
        max(features, key=lambda f: f["properties"]["cells"])["geometry"]["coordinates"][0]
    )
    assert abs(ring[:, 0].mean() - lon) < 2e-4 and abs(ring[:, 1].mean() - lat) < 2e-4


@pytest.mark.parametrize(("cell", "size"), [(0.03, 0.01), (0.5, 0.2)])
def test_any_offset_any_cell_equals_the_map_at_the_origin(cell, size) -> None:
    """A cloud 6,000 km from (0, 0) gives the map of the same cloud near the origin, moved: the
    same layers cell for cell. At 3 cm it is beyond the grid's ±2,013 km reach from (0, 0)."""
    x, y, z = survey(20_000, e0=0.0, n0=0.0)
    x, y = x * size, y * size  # 2 m × 2.5 m at 3 cm, 40 m × 50 m at 0.5 m
    cfg = map_config_with(MapConfig(), cell=cell, threshold=1.0)
    near = map_point_cloud({"x": x, "y": y, "z": z}, cfg)
    far_e, far_n = 6_000_000.0, -6_000_000.0  # multiples of cell × tile at both cells
    if cell == 0.03:
        with pytest.raises(InputError, match="beyond"):
            map_from_cloud(np.column_stack([x + far_e, y + far_n, z]), 0.0, cfg)  # as before
    far = map_point_cloud({"x": x + far_e, "y": y + far_n, "z": z}, cfg, source="far.las")
    assert (far.meta["grid_anchor"] != [0.0, 0.0]) == (cell == 0.03)
    np.testing.assert_allclose(far.origin - near.origin, [far_e, far_n], atol=1e-6)
    for name in ("height", "memory", "hits", "gradient"):
        np.testing.assert_array_equal(far.layers[name], near.layers[name])
    assert len(far.obstacles) == len(near.obstacles) >= 1


def test_grid_anchor_is_on_the_cell_and_tile_multiples() -> None:
    xyz = np.array([[E0 + 3.3, N0 + 7.7, 0.0], [E0 + 500.0, N0 + 900.0, 0.0]])
    anchor = grid_anchor(xyz, 0.03, 64)
    for a in anchor:
        assert a != 0.0 and abs(a / 1.92 - round(a / 1.92)) < 1e-9
    assert grid_anchor(xyz * 1e-3, 0.03, 64) == (0.0, 0.0)  # near the origin: as before
    wide = np.array([[0.0, 0.0, 0.0], [5e6, 0.0, 0.0]])
    with pytest.raises(InputError, match=r"5000\.0 km wide.*--cell"):
        grid_anchor(wide, 0.03, 64)


# -- 2. many files are one map -------------------------------------------------------------------
def test_several_inputs_directory_and_glob_are_the_map_of_the_merged_cloud(
    tmp_path, capsys
) -> None:
    x, y, z = survey(30_000, seed=3)
    tiles = tmp_path / "tiles"
    tiles.mkdir()
    parts = np.array_split(np.argsort(x), 3)  # three strips, the last one as LAZ
    paths = [
        write_las(tiles / f"t{k}.{'laz' if k == 2 else 'las'}", x[i], y[i], z[i], crs="EPSG:32633")
        for k, i in enumerate(parts)
    ]
    merged = write_las(tmp_path / "all.las", x, y, z, crs="EPSG:32633")
    runs = {
        "merged": ["--input", str(merged)],
        "repeated": [a for p in paths for a in ("--input", str(p))],
        "directory": ["--input", str(tiles)],
        "glob": ["--input", str(tiles / "t*.la?")],
    }
    maps = {}
    for name, inputs in runs.items():
        assert main(["map", *inputs, "--out", str(tmp_path / name)]) == 0, name
        maps[name] = load_map(tmp_path / name / "map.npz")
    capsys.readouterr()
    want = maps["merged"]
    for name, got in maps.items():
        np.testing.assert_array_equal(got.origin, want.origin)
        assert got.cell == want.cell
        for layer in want.layers:
            np.testing.assert_array_equal(got.layers[layer], want.layers[layer], err_msg=name)
        assert [o["cells"] for o in got.obstacles] == [o["cells"] for o in want.obstacles]
    manifest = json.loads((tmp_path / "repeated" / "manifest.json").read_text())
    assert sum(manifest["results"]["map"]["points_per_file"].values()) == x.size


def test_expand_inputs_refuses_empty_directory_and_pattern(tmp_path) -> None:
    (tmp_path / "empty").mkdir()
    with pytest.raises(InputError, match=r"empty: a directory with no point cloud"):
        expand_inputs([str(tmp_path / "empty")])
    with pytest.raises(InputError, match=r"the pattern matches no point cloud"):
        expand_inputs([str(tmp_path / "*.laz")])


def test_clouds_in_different_crs_are_refused(tmp_path) -> None:
    x, y, z = survey(1000)
    a = write_las(tmp_path / "a.las", x, y, z, crs="EPSG:32633")
    b = write_las(tmp_path / "b.las", x, y, z, crs="EPSG:32634")
    with pytest.raises(InputError, match=r"different CRS \(a\.las: EPSG:32633; b\.las: EPSG:32634"):
        read_clouds([a, b])


def test_an_option_given_twice_is_an_error_not_the_last_kept(tmp_path, capsys) -> None:
    with pytest.raises(SystemExit) as exc:
        main(
            ["map", "--input", "a.las", "--out", str(tmp_path / "a"), "--cell", "1", "--cell", "2"]
        )
    assert exc.value.code == 2
    assert "--cell: given more than once" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        main(["filter", "--input", "a.npz", "--input", "b.npz", "--out", str(tmp_path / "f")])


# -- 3. nothing lost -----------------------------------------------------------------------------
def test_timed_sparse_cloud_keeps_every_region_and_every_point() -> None:
    """Two patches 30 km apart (a sparse map: two regions) with per-point times: the forgetting
    used to rebuild the map without its regions (laspy's simple.las kept 2 of 1,065 points)."""
    rng = np.random.default_rng(5)
    n = 4000
    x = np.concatenate([rng.uniform(0, 6, n), rng.uniform(30000, 30006, n)])
    y = rng.uniform(0, 6, 2 * n)
    box = (np.abs((x % 30000) - 3) < 0.5) & (np.abs(y - 3) < 0.5)
    z = np.where(box, 0.5, 0.0)
    t = np.where(x > 1000, 100.0, 0.0) + rng.uniform(0, 1, 2 * n)
    x[::97] = np.nan  # non-finite points are counted apart
    cloud = {"x": x, "y": y, "z": z, "gps_time": t}
    got = map_point_cloud(cloud, map_config_with(MapConfig(), cell=0.25, threshold=0.1))
    finite = int(np.isfinite(x).sum())
    assert len(got.all_regions()) == 2
    assert sum(int(r.layers["hits"].sum()) for r in got.all_regions()) == finite
    assert got.meta["points"] == finite
    # the first patch's box was seen 100 s before the end: 10 forgetting steps take 2 → 0;
    # the second patch's box is fresh
    first, second = sorted(got.all_regions(), key=lambda r: r.origin[0])
    assert (first.layers["memory"] >= 1).sum() == 0
    assert (second.layers["memory"] >= 1).sum() > 0 and len(second.obstacles) >= 1
    ids = [ob["id"] for r in got.all_regions() for ob in r.obstacles]
    assert len(ids) == len(set(ids))


def test_las_with_times_every_finite_point_counts(tmp_path) -> None:
    x, y, z = survey(20_000, seed=7)
    x = np.concatenate([x, x + 5000.0])  # a second survey 5 km east: another region
    y, z = np.concatenate([y, y]), np.concatenate([z, z])
    t = np.linspace(0.0, 50.0, x.size)
    path = write_las(tmp_path / "timed.las", x, y, z, crs="EPSG:32633", gps_time=t)
    run = tmp_path / "run"
    assert main(["map", "--input", str(path), "--out", str(run)]) == 0
    got = load_map(run / "map.npz")
    assert sum(int(r.layers["hits"].sum()) for r in got.all_regions()) == x.size


def test_forget_is_the_reference_rule() -> None:
    values = np.array([-1, 0, 1, 2, 5, 9, 9], np.int8)
    steps = np.array([3, 3, 0, 1, 10, 4, 300_000_000])
    got = forget(values, steps)
    want = [
        reference_cell(["forget"] * min(int(s), 20), value=int(v))
        for v, s in zip(values, steps, strict=True)
    ]
    assert got.tolist() == want and got.dtype == np.int8


# -- 4. defaults that fit the cloud --------------------------------------------------------------
def test_default_cell_from_the_spacing_and_threshold_scaled() -> None:
    g = np.arange(0.0, 100.0, 0.5)
    x, y = (a.ravel() for a in np.meshgrid(g, g, indexing="ij"))
    xyz = np.column_stack([x, y, np.zeros_like(x)])
    assert point_spacing(xyz) == pytest.approx(0.5)
    cfg, info = cloud_defaults(xyz, MapConfig())
    # 4 points per cell: √(4π/3.67) × 0.5 m = 0.93 m → 1 m
    assert (cfg.grid.cell, info["cell_from"]) == (1.0, "spacing")
    assert cfg.terrain.threshold == pytest.approx(0.5)  # the step of a 26.6° slope
    rng = np.random.default_rng(2)  # a random cloud of 4 points per m²: 1 m cells, 4 per cell
    rand = np.column_stack(
        [rng.uniform(0, 100, 40_000), rng.uniform(0, 100, 40_000), np.zeros(40_000)]
    )
    assert cloud_defaults(rand, MapConfig())[0].grid.cell == 1.0
    fine = xyz * 0.01  # 5 mm spacing: a turret cloud keeps the config's 3 cm
    cfg, info = cloud_defaults(fine, MapConfig())
    assert cfg.grid.cell == 0.03 and cfg.terrain.threshold == 0.04
    cfg, info = cloud_defaults(xyz, MapConfig(), cell=0.25, threshold=0.1)
    assert (cfg.grid.cell, cfg.terrain.threshold) == (0.25, 0.1)
    assert (nice_cell(0.021), nice_cell(1.7), nice_cell(0.03)) == (0.025, 2.0, 0.03)
    assert nice_cell(3.1, nearest=True) == 3.0


# -- 5. units from the CRS -----------------------------------------------------------------------
def test_las_in_us_feet_is_converted_and_keeps_its_projection(tmp_path, capsys) -> None:
    from pyproj import CRS, Transformer

    x_ft, y_ft, z = survey(20_000, e0=6_000_000.0, n0=2_000_000.0)  # EPSG:2227, US ft
    path = write_las(tmp_path / "feet.las", x_ft, y_ft, z / 0.3048006096012192, crs="EPSG:2227")
    cloud = read_clouds([path])
    ft = 1200 / 3937
    np.testing.assert_allclose(cloud.fields["x"], x_ft * ft, atol=1e-3)
    np.testing.assert_allclose(cloud.fields["z"], z, atol=1e-3)
    assert "US survey foot" in cloud.notes[0]
    metric = CRS.from_user_input(cloud.crs)
    assert metric.axis_info[0].unit_name == "metre"
    to_ll = Transformer.from_crs(metric, "EPSG:4326", always_xy=True)
    ref = Transformer.from_crs("EPSG:2227", "EPSG:4326", always_xy=True)
    np.testing.assert_allclose(
        to_ll.transform(x_ft[0] * ft, y_ft[0] * ft), ref.transform(x_ft[0], y_ft[0]), atol=1e-8
    )
    run = tmp_path / "run"
    assert main(["map", "--input", str(path), "--out", str(run)]) == 0
    assert "converted to metres" in capsys.readouterr().out


def test_las_in_degrees_is_projected_to_its_utm_zone(tmp_path, capsys) -> None:
    from pyproj import Transformer

    e, n, z = survey(20_000)
    lon, lat = Transformer.from_crs("EPSG:32633", "EPSG:4326", always_xy=True).transform(e, n)
    path = write_las(tmp_path / "deg.las", lon, lat, z, crs="EPSG:4326", scale=(1e-9, 1e-9, 1e-3))
    cloud = read_clouds([path])
    assert cloud.crs == "EPSG:32633"
    np.testing.assert_allclose(cloud.fields["x"], e, atol=0.01)
    np.testing.assert_allclose(cloud.fields["y"], n, atol=0.01)
    assert main(["map", "--input", str(path), "--out", str(tmp_path / "run")]) == 0
    assert "projected to WGS 84 / UTM zone 33N (EPSG:32633)" in capsys.readouterr().out


# -- 6. memory estimate --------------------------------------------------------------------------
def test_a_map_too_big_is_refused_with_the_cell_that_fits(tmp_path, utm_las, capsys) -> None:
    fields = read_cloud(utm_las)
    cfg = map_config_with(MapConfig(), cell=0.03)
    with pytest.raises(MapMemoryError, match=r"utm\.las: the map at a cell of 0\.03 m needs") as e:
        map_point_cloud(fields, cfg, source=utm_las, max_bytes=200 << 20)
    fit = float(str(e.value).split("--cell ")[1].split()[0])
    assert fit > 0.03
    got = map_point_cloud(fields, map_config_with(cfg, cell=fit), max_bytes=200 << 20)
    assert got.meta["memory_estimate_bytes"] <= 200 << 20
    args = ["map", "--input", str(utm_las), "--out", str(tmp_path / "r"), "--cell", "0.03"]
    assert main([*args, "--max-memory", "0.2"]) == 2
    assert "more than the 0.20 GiB allowed; --cell" in capsys.readouterr().err


# -- the shared airborne samples -----------------------------------------------------------------
@pytest.mark.realdata
@pytest.mark.skipif(not ISPRS.is_dir(), reason="shared ISPRS terrain data absent")
@pytest.mark.parametrize("sample", ["samp11", "samp21", "samp41"])
def test_isprs_samples_map_with_defaults(tmp_path, sample, capsys) -> None:
    src = ISPRS / f"{sample}-utm.pcd"
    run = tmp_path / "run"
    assert main(["map", "--input", str(src), "--out", str(run)]) == 0
    assert "from the point spacing" in capsys.readouterr().out
    got = load_map(run / "map.npz")
    pts = read_cloud(src)
    x0, x1, _, _ = got.extent()
    assert x0 <= pts["x"].min() and pts["x"].max() <= x1
    assert sum(int(r.layers["hits"].sum()) for r in got.all_regions()) == pts["x"].size
    assert (got.layers["memory"] >= 1).sum() > 0
