"""The virtual LMS291's built-in room reads through the simulator's beam model: `workbench
calibrate` on a static recording of it recovers the σ(ρ) the model was given (issue 12, item 6)."""

from __future__ import annotations

import tomllib
from pathlib import Path

import numpy as np

from drivers.lms2xx import protocol as P
from drivers.lms2xx.assembler import ScanAssembler
from drivers.lms2xx.device import LMS291Device
from drivers.lms2xx.feeds import RoomSource
from drivers.sim.beam import BeamModel
from workbench.app.cli import main
from workbench.rangelog import save_range_log
from workbench.scan import ScanBlock


def record_room(model: BeamModel, n_scans: int, seed: int) -> ScanBlock:
    """`n_scans` scans of the room as the device sends them (cm), decoded by the assembler."""
    dev = LMS291Device(RoomSource(model=model, seed=seed), paced=False)
    asm = ScanAssembler(measuring_mode=dev.config.measuring_mode)
    telegrams = P.TelegramParser().feed(b"".join(dev.stream_bytes(n_scans)))
    blocks = [asm.push(tel, 0.0) for tel in telegrams]
    assert all(b is not None for b in blocks) and len(blocks) == n_scans
    return ScanBlock.concat(blocks)


def test_calibrate_on_the_room_recovers_the_sigma_it_was_given(tmp_path: Path) -> None:
    model = BeamModel(units="mm", sigma0_m=0.02, sigma_per_m=0.003)  # σ 2.6 … 4.0 cm in the room
    block = record_room(model, 300, seed=11)
    log = save_range_log(tmp_path / "room.npz", block)
    out = tmp_path / "sigma.toml"
    assert main(["calibrate", "--input", str(log), "--out", str(out)]) == 0
    table = tomllib.loads(out.read_text())
    edges, sigma = np.array(table["sigma"]["edges"]), np.array(table["sigma"]["sigma"])
    voters = np.array(table["calibration"]["beams_per_band"])
    beam_range = np.nanmedian(block.ranges, axis=0)
    checked = 0
    for k in np.flatnonzero(voters >= 20):  # the bands the room fills: 2–4 m and 4–8 m
        in_band = (beam_range >= edges[k]) & (beam_range < edges[k + 1])
        given = float(model.sigma(np.median(beam_range[in_band])))
        assert abs(sigma[k] - given) < 0.10 * given, (edges[k], sigma[k], given)
        checked += 1
    assert checked == 2
    # and the room is noisy at all: a noise-free model would give σ ≈ 0 after the quantum
    assert sigma[voters >= 20].min() > 0.02
