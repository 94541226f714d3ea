"""`workbench map`: files written, summary printed, errors named."""

from __future__ import annotations

import json

import numpy as np
import pytest

from tests.workbench.maps.synth import drive_log
from tests.workbench.maps.test_pipeline import BOXES
from workbench.app.cli import main
from workbench.app.root import build_map
from workbench.io.mapfile import load_map
from workbench.rangelog import save_range_log


@pytest.fixture(scope="module")
def log_path(tmp_path_factory):
    path = tmp_path_factory.mktemp("log") / "drive.npz"
    return save_range_log(path, drive_log(n_scans=240, boxes=BOXES, noise=0.002, seed=2))


@pytest.mark.parametrize("how", ["path", "url"])
def test_map_writes_layers_obstacles_and_manifest(log_path, tmp_path, capsys, how):
    source = str(log_path) if how == "path" else f"npz://{log_path}"
    out = tmp_path / "run"
    assert main(["map", "--input", source, "--out", str(out), "--filter", "none"]) == 0
    printed = capsys.readouterr().out
    layers = load_map(out / "map.npz")
    assert set(layers.layers) == {
        "height",
        "height_smoothed",
        "gradient",
        "memory",
        "avoidance",
        "hits",
        "last_hit",
        "unknown",
    }
    want = build_map(f"npz://{log_path}", filters="none")
    assert np.array_equal(layers.layers["memory"], want.layers["memory"])
    assert np.array_equal(layers.layers["avoidance"], want.layers["avoidance"])
    doc = json.loads((out / "obstacles.json").read_text())
    assert len(doc["obstacles"]) == len(layers.obstacles) >= 2
    manifest = json.loads((out / "manifest.json").read_text())
    assert set(manifest["outputs"]) == {"map.npz", "obstacles.json"}
    assert manifest["results"]["map"]["scans"] == 240
    assert manifest["results"]["map"]["obstacles"] == len(layers.obstacles)
    known = int((~layers.layers["unknown"]).sum())
    assert f"{known} known" in printed
    assert f"{len(layers.obstacles)} obstacles" in printed
    assert "max height 0.2" in printed  # the 20 cm box is listed with its height


def test_map_with_the_paper_config_and_the_daf(log_path, tmp_path, capsys):
    from workbench.resources import CONFIG_DIR

    out = tmp_path / "paper"
    args = ["map", "-i", str(log_path), "-o", str(out), "--config"]
    assert main([*args, str(CONFIG_DIR / "maps" / "paper.toml")]) == 0
    assert "mode paper" in capsys.readouterr().out
    assert load_map(out / "map.npz").meta["config"]["grid"]["aggregate"] == "last"


def test_map_errors_name_the_problem(tmp_path, capsys):
    assert main(["map", "-i", str(tmp_path / "missing.npz"), "-o", str(tmp_path / "o")]) == 2
    assert "missing.npz: no such range log" in capsys.readouterr().err
    bad = tmp_path / "bad.toml"
    bad.write_text("[grid]\naggregate = 'min'\n")
    assert main(["map", "-i", "x.npz", "-o", str(tmp_path / "o"), "-c", str(bad)]) == 2
    assert "grid.aggregate: expected one of 'max', 'mean', 'last', got 'min'" in (
        capsys.readouterr().err
    )
    assert main(["map", "-i", "nope://x", "-o", str(tmp_path / "o"), "-f", "none"]) == 2
    assert "unknown scheme 'nope'" in capsys.readouterr().err
