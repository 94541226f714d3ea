"""The MCAP files every conformance test reads: one of each kind the workbench writes."""

from __future__ import annotations

from pathlib import Path

import pytest

from workbench.app.cli import main

DRIVE = ["drive", "--seconds", "1.0", "--speed", "0.3", "--via", "inprocess", "--seed", "4"]
SIM = "sim://configs/scenes/yard.toml?seconds=2&seed=3"


@pytest.fixture(scope="session")
def mcaps(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """{name: path} of one MCAP of each kind the workbench writes."""
    tmp = tmp_path_factory.mktemp("rosbags")
    run = tmp / "drive"
    assert main([*DRIVE, "--out", str(run)]) == 0
    assert main(["export", str(run), "--out", str(tmp / "export.mcap")]) == 0
    # a run made from a cloud: a map and a cloud, no scans
    assert main(["map", "--input", str(run / "cloud.ply"), "--out", str(tmp / "cloudmap")]) == 0
    assert main(["export", str(tmp / "cloudmap"), "--out", str(tmp / "map-only.mcap")]) == 0
    for name, extra in (("record-map", ["--map"]), ("record", [])):
        out = tmp / f"{name}.mcap"
        assert main(["record", "--port", SIM, "--count", "40", *extra, "--out", str(out)]) == 0
    return {p.stem: p for p in tmp.glob("*.mcap")}
