"""Clouds as input: every format `workbench map --input CLOUD` reads gives the map that
`map_from_cloud` gives on the same points; PCD binary_compressed both ways (pypcd4 and Open3D
as the independent readers and writer); errors name the file and the field."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from workbench.app.cli import main
from workbench.app.cloudmap import map_config_with, map_point_cloud
from workbench.io.cloud_readers import CloudReadError, read_cloud, read_text_cloud, write_e57
from workbench.io.clouds import CloudFileError, read_pcd, write_las, write_pcd
from workbench.io.mapfile import load_map
from workbench.io.ply import write_ply
from workbench.maps import MapConfig, map_from_cloud

from ..conftest import SHARED_DATA

ISPRS = SHARED_DATA / "real" / "isprs-terrain"


@pytest.fixture(scope="module")
def scene() -> dict[str, np.ndarray]:
    """Flat ground 1.5 m × 1.5 m (1 cm grid, z = 0) with a 0.3 m × 0.3 m box 0.2 m high at
    (0.75, 0.75); intensity and a time field (ground before the box)."""
    g = np.arange(0.0, 1.5, 0.01) + 0.005
    x, y = (a.ravel() for a in np.meshgrid(g, g, indexing="ij"))
    box = (np.abs(x - 0.75) < 0.15) & (np.abs(y - 0.75) < 0.15)
    z = np.where(box, 0.2, 0.0)
    return {
        "x": x,
        "y": y,
        "z": z,
        "intensity": (np.arange(x.size) % 200).astype(np.float32),
        "box": box.astype(np.uint8),
    }


def _map_direct(cloud: dict[str, np.ndarray], cfg: MapConfig | None = None):
    xyz = np.column_stack([cloud[a] for a in "xyz"]).astype(np.float64)
    return map_from_cloud(xyz, 0.0, cfg or MapConfig())


def _assert_same_map(run_dir: Path, want) -> None:
    got = load_map(run_dir / "map.npz")
    np.testing.assert_allclose(got.origin, want.origin)
    for name in ("height", "memory", "gradient"):
        np.testing.assert_allclose(got.layers[name], want.layers[name], atol=1e-6, equal_nan=True)
    assert len(got.obstacles) == len(want.obstacles) >= 1


def _writers(tmp_path: Path, cloud: dict[str, np.ndarray]) -> dict[str, Path]:
    import laspy

    out = {}
    for data in ("ascii", "binary", "binary_compressed"):
        out[f"pcd-{data}"] = write_pcd(tmp_path / f"c-{data}.pcd", cloud, data=data)
    out["ply"] = write_ply(tmp_path / "c.ply", cloud)
    out["las"] = write_las(tmp_path / "c.las", cloud)
    las = laspy.read(str(out["las"]))
    las.write(str(tmp_path / "c.laz"))  # LAZ through laspy's lazrs backend
    out["laz"] = tmp_path / "c.laz"
    out["e57"] = write_e57(tmp_path / "c.e57", cloud)
    xyz = np.column_stack([cloud["x"], cloud["y"], cloud["z"], cloud["intensity"]])
    np.savetxt(tmp_path / "c.xyz", xyz, fmt="%.6f")
    out["xyz"] = tmp_path / "c.xyz"
    (tmp_path / "c.txt").write_text(
        "X[mm],Y[mm],Z[mm]\n"
        + "\n".join(f"{a * 1000:.3f},{b * 1000:.3f},{c * 1000:.3f}" for a, b, c in xyz[:, :3])
    )
    out["txt"] = tmp_path / "c.txt"
    return out


FORMATS = [
    "pcd-ascii",
    "pcd-binary",
    "pcd-binary_compressed",
    "ply",
    "las",
    "laz",
    "e57",
    "xyz",
    "txt",
]


@pytest.fixture(scope="module")
def files(tmp_path_factory, scene) -> dict[str, Path]:
    return _writers(tmp_path_factory.mktemp("clouds"), scene)


@pytest.mark.parametrize("fmt", FORMATS)
def test_read_cloud_gives_the_points_and_fields(files, scene, fmt) -> None:
    got = read_cloud(files[fmt])
    tol = {"las": 1e-4, "laz": 1e-4, "txt": 1e-6, "xyz": 1e-6}.get(fmt, 1e-6)
    for a in "xyz":
        np.testing.assert_allclose(got[a], scene[a], atol=tol)
    if fmt not in ("txt",):
        np.testing.assert_allclose(got["intensity"], scene["intensity"], atol=1e-3)


@pytest.mark.parametrize("fmt", FORMATS)
def test_map_input_cloud_equals_map_from_cloud(tmp_path, files, scene, fmt) -> None:
    run = tmp_path / "run"
    assert main(["map", "--input", str(files[fmt]), "--out", str(run)]) == 0
    points = {a: read_cloud(files[fmt])[a] for a in "xyz"}  # each format's own rounding
    _assert_same_map(run, _map_direct(points))
    manifest = json.loads((run / "manifest.json").read_text())
    assert manifest["results"]["map"]["points"] == scene["x"].size
    assert (run / "cloud.ply").exists()


def test_map_cloud_cell_and_threshold(tmp_path, files, scene) -> None:
    run = tmp_path / "run"
    args = ["map", "--input", str(files["pcd-binary"]), "--out", str(run)]
    assert main([*args, "--cell", "0.05", "--threshold", "0.25"]) == 0
    got = load_map(run / "map.npz")
    assert got.cell == pytest.approx(0.05)
    # a 0.2 m box under a 0.25 m threshold is no obstacle
    assert (got.layers["memory"] >= 1).sum() == 0
    want = _map_direct(scene, map_config_with(MapConfig(), cell=0.05, threshold=0.25))
    np.testing.assert_allclose(got.layers["height"], want.layers["height"], equal_nan=True)


def test_cloud_run_goes_through_export_render_report(tmp_path, files) -> None:
    run = tmp_path / "run"
    assert main(["map", "--input", str(files["pcd-binary_compressed"]), "--out", str(run)]) == 0
    assert main(["export", str(run), "--format", "all", "--out", str(run / "exports")]) == 0
    for name in ("height.tif", "nav2/obstacles.yaml", "cloud.las", "obstacles.gpkg"):
        assert (run / "exports" / name).stat().st_size > 0
    assert main(["render", str(run), "--out", str(run / "r.png"), "--color", "class"]) == 0
    assert (run / "r.png").stat().st_size > 0
    assert main(["report", str(run)]) == 0
    assert (run / "report.html").stat().st_size > 0


# -- PCD binary_compressed against independent implementations -----------------------------------
def test_pcd_binary_compressed_written_by_pypcd4_is_read(tmp_path, scene) -> None:
    from pypcd4 import Encoding, PointCloud

    arr = np.column_stack([scene["x"], scene["y"], scene["z"], scene["intensity"]]).astype(
        np.float32
    )
    pc = PointCloud.from_points(arr, ("x", "y", "z", "intensity"), (np.float32,) * 4)
    pc.save(tmp_path / "p.pcd", encoding=Encoding.BINARY_COMPRESSED)
    assert b"DATA binary_compressed" in (tmp_path / "p.pcd").read_bytes()[:400]
    got = read_pcd(tmp_path / "p.pcd")
    for k, name in enumerate(("x", "y", "z", "intensity")):
        np.testing.assert_array_equal(got[name], arr[:, k])


def test_pcd_binary_compressed_we_write_pypcd4_and_open3d_read(tmp_path, scene) -> None:
    import open3d as o3d
    from pypcd4 import PointCloud

    cloud = dict(
        scene,
        time=np.linspace(0, 3, scene["x"].size),
        beam=np.arange(scene["x"].size, dtype=np.int32),
    )
    path = write_pcd(tmp_path / "c.pcd", cloud, data="binary_compressed")
    assert path.stat().st_size < write_pcd(tmp_path / "b.pcd", cloud).stat().st_size
    pc = PointCloud.from_path(path)
    np.testing.assert_array_equal(pc.numpy(("time",))[:, 0], cloud["time"])
    np.testing.assert_array_equal(pc.numpy(("beam",))[:, 0], cloud["beam"])
    np.testing.assert_allclose(pc.numpy(("x",))[:, 0], scene["x"].astype(np.float32))
    o3 = np.asarray(o3d.io.read_point_cloud(str(path)).points)
    np.testing.assert_allclose(o3[:, 2], scene["z"], atol=1e-6)
    back = read_pcd(path)
    np.testing.assert_array_equal(back["beam"], cloud["beam"])


def test_organised_pcd_with_nan_points_and_count_fields(tmp_path) -> None:
    """HEIGHT > 1 with NaN holes (PCL's organised clouds): the holes are skipped by the map."""
    n_rows, n_cols = 40, 50
    r, c = np.meshgrid(np.arange(n_rows), np.arange(n_cols), indexing="ij")
    cloud = {
        "x": (c * 0.01).ravel().astype(float),
        "y": (r * 0.01).ravel().astype(float),
        "z": np.zeros(r.size),
        "scan": r.ravel().astype(np.int32),
        "beam": c.ravel().astype(np.int32),
    }
    hole = (r.ravel() % 7) == 3
    cloud = {k: v[~hole] for k, v in cloud.items()}
    for data in ("binary", "binary_compressed", "ascii"):
        path = write_pcd(tmp_path / f"o-{data}.pcd", cloud, data=data, organized=True)
        head = path.read_bytes()[:400].decode("ascii", "replace")
        assert f"WIDTH {n_cols}" in head and f"HEIGHT {n_rows}" in head
        got = read_cloud(path)
        assert got["x"].size == n_rows * n_cols and np.isnan(got["x"]).sum() == hole.sum()
        layers = map_point_cloud(got, MapConfig(), source=path)
        assert layers.meta["points_not_finite"] == hole.sum()


# -- times, errors --------------------------------------------------------------------------------
def test_memory_forgets_only_when_points_have_times(scene) -> None:
    """Box points at t = 0, ground at t = 25 s, forget period 10 s: the box's observations are
    25 s old at the end, 2 forgetting steps, memory 2 → 0; without times nothing is forgotten."""
    cloud = dict(scene, time=np.where(scene["box"] == 1, 0.0, 25.0))
    plain = map_point_cloud({k: v for k, v in cloud.items() if k != "time"}, MapConfig())
    timed = map_point_cloud(cloud, MapConfig())
    last = timed.layers["last_hit"]
    was = plain.layers["memory"] >= 1
    old, fresh = was & (last == 0.0), was & (last == 25.0)
    assert old.sum() > 0 and fresh.sum() > 0  # both sides of the box's edge
    np.testing.assert_array_equal(timed.layers["memory"][old], 0)
    np.testing.assert_array_equal(timed.layers["memory"][fresh], plain.layers["memory"][fresh])
    assert timed.meta["memory"]["time_field"] == "time"
    assert "no forgetting" in plain.meta["memory"]
    assert len(timed.obstacles) >= 1


def test_no_finite_point_names_file_and_field(tmp_path) -> None:
    n = 10
    cloud = {"x": np.zeros(n), "y": np.zeros(n), "z": np.full(n, np.nan)}
    path = write_pcd(tmp_path / "dead.pcd", cloud)
    assert main(["map", "--input", str(path), "--out", str(tmp_path / "r")]) == 2
    with pytest.raises(CloudReadError, match=r"dead\.pcd: no finite point: field 'z'"):
        map_point_cloud(read_cloud(path), MapConfig(), source=path)


def test_mixed_units_name_file_and_field(tmp_path) -> None:
    p = tmp_path / "mixed.txt"
    p.write_text("x[m] y[m] z[mm]\n1 2 3000\n")
    with pytest.raises(
        CloudReadError, match=r"mixed\.txt: mixed units: field 'z' is in mm, field 'x' in m"
    ):
        read_text_cloud(p)
    p.write_text("x_cm y_cm z\n1 2 3\n")
    with pytest.raises(CloudReadError, match=r"mixed units: field 'z' is in no stated unit"):
        read_text_cloud(p)
    p.write_text("x[cm] y[cm] z[cm]\n100 200 300\n")
    got = read_text_cloud(p)
    assert (got["x"][0], got["y"][0], got["z"][0]) == (1.0, 2.0, 3.0)


def test_unknown_pcd_field_type_names_file_and_field(tmp_path) -> None:
    bad = tmp_path / "odd.pcd"
    bad.write_bytes(
        b"VERSION 0.7\nFIELDS x y z curvature\nSIZE 4 4 4 2\nTYPE F F F F\nCOUNT 1 1 1 1\n"
        b"WIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n0 0 0 0\n"
    )
    with pytest.raises(CloudFileError, match=r"odd\.pcd: PCD field 'curvature' has TYPE F SIZE 2"):
        read_pcd(bad)


def test_map_cloud_refuses_filters_and_robot(tmp_path, files) -> None:
    args = ["map", "--input", str(files["ply"]), "--out", str(tmp_path / "r")]
    assert main([*args, "-f", "daf"]) == 2
    assert main([*args, "--robot", "configs/robot/morcs1.toml"]) == 2


# -- the shared airborne samples -----------------------------------------------------------------
@pytest.mark.realdata
@pytest.mark.skipif(not ISPRS.is_dir(), reason="shared ISPRS terrain data absent")
def test_isprs_sample_maps_from_the_command_line(tmp_path) -> None:
    src = ISPRS / "samp11-utm.pcd"
    assert b"DATA binary_compressed" in src.read_bytes()[:400]
    run = tmp_path / "run"
    assert (
        main(["map", "--input", str(src), "--out", str(run), "--cell", "2", "--threshold", "1"])
        == 0
    )
    got = load_map(run / "map.npz")
    pts = read_cloud(src)
    assert pts["x"].size == 38010
    # every point lies inside the map's extent
    x0, x1, y0, y1 = got.extent()
    assert x0 <= pts["x"].min() and pts["x"].max() <= x1
    assert y0 <= pts["y"].min() and pts["y"].max() <= y1
    assert np.nanmin(got.layers["height"]) >= float(pts["z"].min()) - 1e-3
    assert (got.layers["memory"] >= 1).sum() > 0


def test_score_airborne_known_answer() -> None:
    """Four cells of 1 m: two hold non-ground points; the map calls one of them and one ground
    cell an obstacle → point and cell precision/recall of 1/2."""
    from experiments.realdata_acceptance import score_airborne
    from workbench.maps import MapLayers

    x = np.array([0.5, 0.5, 1.5, 1.5, 0.5, 1.5])
    y = np.array([0.5, 0.5, 0.5, 0.5, 1.5, 1.5])
    z = np.array([1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    full = {"x": x, "y": y, "z": z}
    # ground: cell (1, 0) and cell (0, 1); non-ground: cell (0, 0) and cell (1, 1)
    g = np.array([2, 3, 4])
    ground = {"x": x[g], "y": y[g], "z": z[g]}
    memory = np.array([[2, 2], [0, 0]], np.int8)  # obstacles: cells (0, 0) and (0, 1)
    height = np.zeros((2, 2))
    layers = MapLayers(
        origin=(0.0, 0.0), cell=1.0, quantum=0.02, layers={"height": height, "memory": memory}
    )
    got = score_airborne(full, ground, layers)
    # points: non-ground {0, 1, 5}; predicted {0, 1, 4} → tp 2, fp 1, fn 1
    assert got["point_scores"]["tp"] == 2 and got["point_scores"]["fp"] == 1
    assert got["point_scores"]["precision"] == pytest.approx(2 / 3)
    assert got["point_scores"]["recall"] == pytest.approx(2 / 3)
    # cells: non-ground {(0,0), (1,1)}; predicted {(0,0), (0,1)} → 1/2, 1/2
    assert got["cell_scores"]["precision"] == pytest.approx(0.5)
    assert got["cell_scores"]["recall"] == pytest.approx(0.5)


@pytest.mark.realdata
@pytest.mark.slow
@pytest.mark.skipif(not (SHARED_DATA / "real").is_dir(), reason="shared data absent")
def test_realdata_acceptance_end_to_end(tmp_path) -> None:
    from experiments.realdata_acceptance import acceptance

    report = acceptance(tmp_path, data_dir=SHARED_DATA / "real")
    assert len(report["threedtk"]) == 3
    for row in report["threedtk"]:
        assert row["round_trip_max_error_m"] <= 1e-3
        assert row["mount"] == {"d0": 0.0, "d1": 0.0, "d2": 0.0}
        assert row["mount_origin"] == "recording"
    assert [r["sample"] for r in report["isprs"]] == ["samp11", "samp21", "samp41"]
    for r in report["isprs"]:
        assert 0 < r["point_scores"]["recall"] <= 1 and 0 < r["point_scores"]["precision"] <= 1
    assert "CARMEN" in (tmp_path / "acceptance.md").read_text()
