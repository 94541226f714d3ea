"""Multi-station surveys: the simulator's stations registered back to their true poses
(≤ 2 cm / 0.2°), with and without an initial guess; the 3DTK scans from their .pose guesses."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from workbench.app.cli import main
from workbench.geometry import pose_matrix
from workbench.io.mapfile import load_map
from workbench.io.ply import read_ply
from workbench.resources import CONFIG_DIR
from workbench.survey.registration import pose_from_matrix, register_clouds, transform_points

from ..conftest import SHARED_DATA

UOS_DIR = SHARED_DATA / "real" / "3dtk-nodding-sick"
STATIONS = ["0,0,0", "0.8,0.4,20", "-0.7,-0.5,-30"]


def test_pose_from_matrix_inverts_pose_matrix(rng) -> None:
    for _ in range(50):
        pose = np.concatenate(
            [rng.uniform(-5, 5, 3), rng.uniform(-math.pi, math.pi, 1), rng.uniform(-0.5, 0.5, 2)]
        )
        np.testing.assert_allclose(pose_from_matrix(pose_matrix(pose)), pose, atol=1e-12)


@pytest.mark.parametrize("method", ["point-to-plane", "generalized"])
def test_register_clouds_recovers_a_known_motion(rng, method) -> None:
    """Three orthogonal walls and a floor; the second copy moved by a known rigid motion."""
    g = np.arange(0, 3, 0.02)
    a, b = (v.ravel() for v in np.meshgrid(g, g))
    floor = np.column_stack([a, b, np.zeros_like(a)])
    wall_x = np.column_stack([np.zeros_like(a), a, b])
    wall_y = np.column_stack([a, np.zeros_like(a), b])
    box = np.column_stack([a[:200] * 0.1 + 1.0, b[:200] * 0.1 + 1.0, np.full(200, 0.3)])
    scene = np.concatenate([floor, wall_x, wall_y, box])
    truth = pose_matrix(np.array([0.05, -0.04, 0.01, math.radians(1.5), 0.0, 0.0]))
    moved = transform_points(scene, np.linalg.inv(truth)) + rng.normal(0, 0.002, scene.shape)
    fits = register_clouds([scene, moved], voxel=0.03, method=method)
    err = np.linalg.inv(truth) @ fits[1].correction
    assert np.linalg.norm(err[:3, 3]) < 0.005
    assert math.degrees(math.acos(min(1.0, (np.trace(err[:3, :3]) - 1) / 2))) < 0.05
    assert fits[1].plane_rmse_after < fits[1].plane_rmse_before


@pytest.fixture(scope="module")
def survey(tmp_path_factory):
    out = tmp_path_factory.mktemp("stations")
    args = ["survey", "--scene", str(CONFIG_DIR / "scenes" / "room.toml")]
    args += ["--plan", str(CONFIG_DIR / "plans" / "quick.toml"), "--via", "inprocess"]
    args += [f"--station={s}" for s in STATIONS]
    assert main([*args, "--out", str(out)]) == 0
    return out


@pytest.mark.slow
def test_survey_writes_one_run_per_station_with_the_planned_pose(survey) -> None:
    from workbench.rangelog import load_range_log

    info = json.loads((survey / "stations.json").read_text())["stations"]
    assert [s["run"] for s in info] == ["station-01", "station-02", "station-03"]
    assert info[0]["true"] == info[0]["planned"]  # the datum is exact
    assert info[1]["true"] != info[1]["planned"]
    for s, text in zip(info, STATIONS, strict=True):
        block = load_range_log(survey / s["run"] / "scans.npz")
        x, y, h = (float(v) for v in text.split(","))
        np.testing.assert_allclose(
            block.pose[:, [0, 1]], np.broadcast_to([x, y], (block.n_scans, 2))
        )
        np.testing.assert_allclose(block.pose[:, 3], math.radians(h))
        assert block.meta["mount"] == {"d0": 0.8, "d1": 0.025, "d2": 0.075}
        with np.load(survey / s["run"] / "ground_truth.npz") as gt:
            true = gt["true_pose"][0]
        np.testing.assert_allclose(true[[0, 1]], [s["true"]["x"], s["true"]["y"]])


@pytest.mark.slow
@pytest.mark.parametrize("extra", [[], ["--no-guess"]])
def test_register_recovers_the_true_station_poses(tmp_path, survey, extra) -> None:
    runs = [str(survey / f"station-{k:02d}") for k in (1, 2, 3)]
    out = tmp_path / "reg"
    assert main(["register", *runs, "--out", str(out), *extra]) == 0
    result = json.loads((out / "stations.json").read_text())["stations"]
    for rec in result[1:]:
        t = rec["truth"]
        assert t["error_m"] <= 0.02, rec["name"]
        assert t["error_deg"] <= 0.2, rec["name"]
        assert 0 < rec["fitness"] <= 1
        assert rec["plane_rmse_after_m"] < rec["plane_rmse_before_m"]
    if not extra:  # the guesses were off by more than the tolerance
        assert max(r["truth"]["guess_error_m"] for r in result) > 0.02
    cloud = read_ply(out / "cloud.ply")
    assert set(np.unique(cloud["station"])) == {1, 2, 3}
    layers = load_map(out / "map.npz")
    assert (~layers.layers["unknown"]).sum() > 0
    assert main(["export", str(out), "--out", str(out / "dem.tif")]) == 0


@pytest.mark.realdata
@pytest.mark.slow
@pytest.mark.skipif(not UOS_DIR.is_dir(), reason="shared 3DTK data absent")
def test_3dtk_scans_register_from_their_pose_files(tmp_path) -> None:
    logs = []
    for k in range(3):
        log = tmp_path / f"scan{k:03d}.npz"
        assert main(["import", "-f", "3dtk", str(UOS_DIR / f"scan{k:03d}.3d"), "-o", str(log)]) == 0
        logs.append(str(log))
    out = tmp_path / "reg"
    args = ["register", *logs, "--out", str(out), "--voxel", "0.05", "--min-range", "0.3"]
    assert main(args) == 0
    result = json.loads((out / "stations.json").read_text())["stations"]
    # the .pose guesses put scan001 about 1.57 m, scan002 3.39 m ahead; ICP corrects a few cm
    assert result[1]["pose"]["x"] == pytest.approx(1.56, abs=0.05)
    assert result[2]["pose"]["x"] == pytest.approx(3.39, abs=0.05)
    for rec in result[1:]:
        assert rec["correction"]["translation_m"] < 0.10
        assert rec["fitness"] > 0.3
        assert math.isfinite(rec["plane_rmse_before_m"]) and math.isfinite(
            rec["plane_rmse_after_m"]
        )
