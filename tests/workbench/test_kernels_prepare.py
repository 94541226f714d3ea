"""`workbench.app.kernels.prepare`: the kernels compiled or loaded before a timed run, its cost kept
out of the scans/s and written beside it."""

from __future__ import annotations

import json

from tests.workbench.maps.synth import drive_log
from workbench.app.cli import main
from workbench.app.kernels import prepare
from workbench.rangelog import save_range_log


def test_prepare_loads_the_kernels_and_is_nothing_on_the_reference_paths(monkeypatch) -> None:
    assert prepare() >= 0.0
    monkeypatch.setenv("WORKBENCH_MAPS_KERNELS", "0")
    monkeypatch.setenv("WORKBENCH_LMS2XX_KERNELS", "0")
    assert prepare(filters=False) is None
    monkeypatch.setenv("WORKBENCH_FILTERS_KERNELS", "off")
    assert prepare() is None


def test_map_writes_the_kernel_time_beside_its_throughput(tmp_path) -> None:
    log = save_range_log(tmp_path / "drive.npz", drive_log(n_scans=40))
    assert main(["map", "-i", str(log), "-o", str(tmp_path / "run"), "--filter", "none"]) == 0
    results = json.loads((tmp_path / "run" / "manifest.json").read_text())["results"]["map"]
    assert results["kernel_seconds"] >= 0.0 and results["scans_per_s"] > 0
