"""When each beam of an LMS2xx scan is measured: the mirror's 75 Hz turns and the interlace.

A complete scan at resolution r takes 1/r° turns of the mirror (1, 2 or 4 at 1°, 0.5°, 0.25°).
Turn k measures the beams at offset k·r on a 1° raster (the device's partial-scan index,
start angle −90° + 0.25°·index); within a turn the mirror sweeps 360° per rotation, so a beam at
device angle a (0 … 180°) is measured a/360 of a rotation after the turn starts. Shared by the
client (ScanBlock.beam_time), the virtual device and the simulator.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.errors import InputError

__all__ = ["ROTATION_HZ", "BeamLayout", "beam_layout"]

ROTATION_HZ = 75.0


@dataclass(frozen=True)
class BeamLayout:
    """The beams of one complete scan.

    angles : (n_beams,) float64 — λ in radians (0 ahead, positive left), increasing.
    beam_time : (n_beams,) float64 — seconds from the start of the scan's first turn.
    turn : (n_beams,) int64 — which mirror turn measures the beam (0 … n_turns − 1).
    n_turns : int — turns per complete scan; scan period = n_turns / rotation_hz.
    """

    angles: np.ndarray
    beam_time: np.ndarray
    turn: np.ndarray
    n_turns: int
    rotation_hz: float

    @property
    def n_beams(self) -> int:
        return int(self.angles.size)

    @property
    def scan_period(self) -> float:
        return self.n_turns / self.rotation_hz


def beam_layout(
    fov_deg: float = 180.0, resolution_deg: float = 0.5, rotation_hz: float = ROTATION_HZ
) -> BeamLayout:
    """The beam angles and per-beam times of a complete scan (see module docstring)."""
    if fov_deg not in (100.0, 180.0):
        msg = f"field of view must be 100 or 180 deg, got {fov_deg!r}"
        raise InputError(msg)
    if resolution_deg not in (0.25, 0.5, 1.0):
        msg = f"resolution must be 0.25, 0.5 or 1.0 deg, got {resolution_deg!r}"
        raise InputError(msg)
    n_turns = round(1.0 / resolution_deg)
    n_beams = round(fov_deg / resolution_deg) + 1
    device_deg = (180.0 - fov_deg) / 2 + resolution_deg * np.arange(n_beams)  # LMS 0 … 180°
    offset_steps = np.rint((device_deg - device_deg[0]) / resolution_deg).astype(np.int64) % n_turns
    turn = offset_steps
    rotation = 1.0 / rotation_hz
    beam_time = turn * rotation + device_deg / 360.0 * rotation
    return BeamLayout(
        angles=np.deg2rad(device_deg - 90.0),
        beam_time=beam_time,
        turn=turn,
        n_turns=n_turns,
        rotation_hz=rotation_hz,
    )
