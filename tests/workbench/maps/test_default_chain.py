"""`build_map` in Python and `workbench map` on the command line use one default filter chain."""

from __future__ import annotations

import numpy as np

from tests.workbench.maps.synth import drive_log
from tests.workbench.maps.test_pipeline import BOXES
from workbench.app.cli import main
from workbench.app.root import build_map
from workbench.filters.chainfiles import default_motion_chain
from workbench.io.mapfile import load_map
from workbench.rangelog import save_range_log


def _log_with_impulses():
    """A drive with boxes and impulse readings (a short range in the middle of the ground)."""
    block = drive_log(n_scans=160, boxes=BOXES, noise=0.002, seed=3)
    ranges = block.ranges.copy()
    gen = np.random.default_rng(8)
    scans = gen.integers(2, block.n_scans - 2, 60)
    beams = gen.integers(20, block.n_beams - 20, 60)
    ranges[scans, beams] *= 0.6  # 40 % short: a spike above the ground
    return block.replace(ranges=ranges)


def test_the_python_default_is_the_command_line_default(tmp_path, capsys) -> None:
    log = save_range_log(tmp_path / "drive.npz", _log_with_impulses())
    out = tmp_path / "run"
    assert main(["map", "--input", str(log), "--out", str(out)]) == 0
    capsys.readouterr()
    cli = load_map(out / "map.npz")
    python = build_map(f"npz://{log}")
    assert np.array_equal(cli.layers["memory"], python.layers["memory"])
    assert cli.obstacles == python.obstacles
    assert [f["method"] for f in python.meta["filters"]] == [
        f["method"] for f in default_motion_chain()
    ]
    # the default is a real filter: mapping every reading gives another map
    unfiltered = build_map(f"npz://{log}", filters="none")
    assert not np.array_equal(unfiltered.layers["memory"], python.layers["memory"])
