"""`workbench survey`, `workbench drive`, `workbench demo`: run directories and their files."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from workbench.app.cli import main
from workbench.io import read_ply
from workbench.rangelog import load_range_log
from workbench.scan import Label


def _small_plan(tmp_path: Path) -> Path:
    plan = tmp_path / "plan.toml"
    plan.write_text(
        "azimuth_min_deg = -30.0\nazimuth_max_deg = 30.0\ntilt_min_deg = -10.0\ntilt_max_deg = 0.0\n"
    )
    return plan


def test_survey_writes_the_run_directory(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "run"
    rc = main(
        ["survey", "--scene", "configs/scenes/room.toml", "--plan", str(_small_plan(tmp_path)),
         "--via", "inprocess", "--seed", "3", "--out", str(out)]
    )  # fmt: skip
    assert rc == 0
    text = capsys.readouterr().out
    assert "survey plan: azimuth -30.0 ... 30.0 deg" in text and "1 pan stop(s) at 0.0 deg" in text
    block = load_range_log(out / "scans.npz")
    assert block.labels is not None and block.pose is not None and block.beam_time is not None
    assert block.meta["scene"] == "room" and block.meta["via"] == "inprocess"
    cloud = read_ply(out / "cloud.ply")
    assert cloud["x"].size == int(np.isfinite(block.ranges).sum())
    assert set(np.unique(cloud["label"])) <= {Label.VALID, Label.MIXED, Label.IMPULSE}
    with np.load(out / "ground_truth.npz") as gt:
        heights, obstacle, ids = gt["heights"], gt["obstacle"], gt["object_ids"]
        assert heights.shape == obstacle.shape == ids.shape and float(gt["cell"]) == 0.03
        assert gt["true_ranges"].shape == block.ranges.shape
        assert gt["true_pose"].shape == (block.n_scans, 6)
        names = {o["name"] for o in json.loads(str(gt["objects"]))}
    assert {"table", "pillar", "wall-east"} <= names
    assert (obstacle == 1).any()
    manifest = json.loads((out / "manifest.json").read_text())
    assert set(manifest["outputs"]) == {"scans.npz", "cloud.ply", "ground_truth.npz"}
    assert manifest["seeds"] == {"simulator": 3}
    assert manifest["results"]["survey"]["scans"] == block.n_scans
    assert manifest["config"]["plan"]["pan_stops_deg"] == [0.0]


def test_drive_writes_the_run_directory(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "drive"
    rc = main(
        ["drive", "--seconds", "1.0", "--speed", "0.25", "--via", "inprocess", "--out", str(out)]
    )
    assert rc == 0
    assert "drive: 13.0 m at 0.25 m/s, tilt -45.0 deg, 1.0 s: 38 scans" in capsys.readouterr().out
    block = load_range_log(out / "scans.npz")
    assert block.n_scans == 38
    np.testing.assert_allclose(np.diff(block.pose[:, 0]) / np.diff(block.t), 0.25, rtol=0.05)
    assert (out / "cloud.ply").exists() and (out / "ground_truth.npz").exists()


def test_bad_inputs_are_reported(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    plan = tmp_path / "plan.toml"
    plan.write_text("tilt_rate_deg_s = 12.0\n")
    rc = main(["survey", "--plan", str(plan), "--via", "inprocess", "--out", str(tmp_path / "x")])
    assert rc == 2
    assert "tilt: speed 12.000 deg/s exceeds the cap 8.0 deg/s" in capsys.readouterr().err
    plan.write_text("tilt_rate = 4.0\n")
    assert main(["survey", "--plan", str(plan), "--out", str(tmp_path / "x")]) == 2
    assert "plan.toml: tilt_rate: unknown key" in capsys.readouterr().err
    assert main(["demo", "--steps", "fly", "--out", str(tmp_path / "d")]) == 2
    assert "--steps: unknown step 'fly'" in capsys.readouterr().err


def test_demo_quick(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "demo"
    assert main(["demo", "--quick", "--via", "inprocess", "--out", str(out)]) == 0
    for step in ("survey", "drive"):
        assert (out / step / "scans.npz").exists() and (out / step / "manifest.json").exists()
    manifest = json.loads((out / "manifest.json").read_text())
    from workbench.app.commands.demo import STEPS

    assert manifest["results"]["steps"] == [s.name for s in STEPS]
    assert manifest["results"]["drive"]["scans"] == 563  # 15 s at 37.5 scans/s
    assert f"demo: {len(STEPS)} steps" in capsys.readouterr().out
    # the later steps read what the acquisition wrote
    assert (out / "drive" / "filtered-daf.npz").exists()
    assert (out / "map" / "map.npz").exists() and (out / "survey-map" / "map.npz").exists()
    assert manifest["results"]["map"]["map"]["scans"] == 563
    assert 0.0 <= manifest["results"]["filter"]["metrics"]["impulse_removed"] <= 1.0
    assert (out / "report.html").exists() and "report.html" in manifest["outputs"]
    # both maps carry the planner check: their route comes from the range log they were made of
    page = (out / "report.html").read_text()
    assert page.count("<b>blocked ") == 2, "a map of the demo has no planner check"
