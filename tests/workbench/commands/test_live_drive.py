"""`workbench drive --out DIR` maps live: the map equals `workbench map` on the drive's range log."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from workbench.app.cli import main
from workbench.io.mapfile import load_map
from workbench.resources import CONFIG_DIR

DRIVE = ["drive", "--seconds", "1.5", "--speed", "0.3", "--via", "inprocess", "--seed", "4"]


def _same_layers(a, b) -> None:
    assert set(a.layers) == set(b.layers)
    np.testing.assert_array_equal(a.origin, b.origin)
    for name, arr in a.layers.items():
        other = b.layers[name]
        assert arr.dtype == other.dtype and arr.shape == other.shape, name
        assert np.array_equal(arr, other, equal_nan=arr.dtype.kind == "f"), name
    assert a.obstacles == b.obstacles


@pytest.mark.parametrize(
    ("live_args", "map_args"),
    [
        ([], []),  # both default to the DAF in motion (σ(ρ) table, v from poses)
        ([], ["--filters", str(CONFIG_DIR / "filters" / "daf-pose-sigma-table.toml")]),
        (["--filter", "daf"], ["--filter", "daf"]),
        (
            ["--filters", str(CONFIG_DIR / "filters" / "daf-shadow.toml"), "--map-config",
             str(CONFIG_DIR / "maps" / "paper.toml")],
            ["--filters", str(CONFIG_DIR / "filters" / "daf-shadow.toml"), "--config",
             str(CONFIG_DIR / "maps" / "paper.toml")],
        ),
    ],
    ids=["default", "default-is-motion-chain", "daf", "chain-paper"],
)  # fmt: skip
def test_live_map_equals_the_offline_map_of_the_range_log(
    tmp_path: Path, capsys: pytest.CaptureFixture[str], live_args, map_args
) -> None:
    drive = tmp_path / "drive"
    assert main([*DRIVE, *live_args, "--out", str(drive)]) == 0
    printed = capsys.readouterr().out
    offline = tmp_path / "map"
    assert main(["map", "--input", str(drive / "scans.npz"), "--out", str(offline), *map_args]) == 0
    live, want = load_map(drive / "map.npz"), load_map(offline / "map.npz")
    _same_layers(live, want)
    assert live.meta["filters"] == want.meta["filters"]
    assert live.meta["config"] == want.meta["config"] and live.meta["live"] is True
    assert (live.layers["memory"] >= 1).any()  # the yard has obstacles in the first metre

    manifest = json.loads((drive / "manifest.json").read_text())
    assert {"scans.npz", "map.npz", "obstacles.json"} <= set(manifest["outputs"])
    summary = manifest["results"]["map"]
    offline_summary = json.loads((offline / "manifest.json").read_text())["results"]["map"]
    for key in ("scans", "points", "ticks", "cells", "cells_known", "obstacle_cells", "obstacles"):
        assert summary[key] == offline_summary[key], key
    assert summary["scans"] == manifest["results"]["drive"]["scans"] == 57  # 1.5 s at 37.5 Hz
    assert manifest["config"]["map"]["config"] == live.meta["config"]
    doc = json.loads((drive / "obstacles.json").read_text())
    assert len(doc["obstacles"]) == summary["obstacles"] == len(want.obstacles)
    assert (
        f"{summary['obstacle_cells']} obstacle cells, {summary['obstacles']} obstacles" in printed
    )


def test_live_map_progress_counts_the_memory(tmp_path: Path) -> None:
    from drivers.acquire import Acquisition
    from workbench.app.commands._acquisition import LiveMap
    from workbench.app.config import load_robot

    acq = Acquisition.drive(CONFIG_DIR / "scenes" / "yard.toml", seconds=1.0, seed=4, speed=0.3)
    live = LiveMap(load_robot(None), filter_name="none")
    seen = []

    def on_block(block) -> None:
        live.push(block)
        seen.append(live.postfix())

    acq.run("inprocess", on_block=on_block)
    assert len(seen) == 5  # 38 scans in blocks of 8
    layers = live.pipe.finish()
    cells = int((layers.layers["memory"] >= 1).sum())
    live.SEGMENT_EVERY = 0.0
    final = live.postfix()
    assert final["obstacle_cells"] == cells > 0
    assert final["obstacles"] == len(layers.obstacles)


def test_no_map_and_bad_map_options(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "plain"
    assert main([*DRIVE[:2], "0.5", *DRIVE[3:], "--no-map", "--out", str(out)]) == 0
    assert (out / "scans.npz").exists() and not (out / "map.npz").exists()
    manifest = json.loads((out / "manifest.json").read_text())
    assert "map" not in manifest["results"] and "obstacles.json" not in manifest["outputs"]
    capsys.readouterr()
    bad = tmp_path / "bogus"
    assert main([*DRIVE, "--filter", "bogus", "--out", str(bad)]) == 2
    assert "filters[0].method: unknown filter 'bogus'" in capsys.readouterr().err
    assert not bad.exists()  # refused before the drive started
    config = tmp_path / "bad.toml"
    config.write_text("[grid]\naggregate = 'min'\n")
    assert main([*DRIVE, "--map-config", str(config), "--out", str(bad)]) == 2
    assert "grid.aggregate: expected one of 'max', 'mean', 'last', got 'min'" in (
        capsys.readouterr().err
    )
