"""What feeds the virtual LMS291 (a `drivers.source.RangeSource`): the built-in room and a
range-log player."""

from __future__ import annotations

import numpy as np

from drivers.source import Measurement
from workbench.scan import Label, ScanBlock

__all__ = ["LogRangeSource", "RoomSource"]


class RoomSource:
    """The built-in scene: a 12 × 6 m room seen from its middle, an open doorway in the far
    wall (no echo), a pillar, and a person walking across at 1 m/s. Deterministic, no noise.

    Scanner at the origin looking along +x; walls at x = 6 m and y = ±3 m; the doorway
    (|y| < 0.5 m) opens onto nothing within range; pillar r = 0.3 m at (3.0, 1.5); the person
    (r = 0.25 m) at x = 2 m, y sweeping −2 … 2 m and back (period 8 s).
    """

    def __init__(self, *, depth: float = 6.0, half_width: float = 3.0) -> None:
        self.depth = depth
        self.half_width = half_width

    @staticmethod
    def _circle(
        ux: np.ndarray, uy: np.ndarray, cx: np.ndarray | float, cy: np.ndarray | float, r: float
    ) -> np.ndarray:
        b = ux * cx + uy * cy
        disc = b * b - (cx * cx + cy * cy - r * r)
        hit = (disc >= 0) & (b > 0)
        d = b - np.sqrt(np.where(hit, disc, 0.0))
        return np.where(hit & (d > 0), d, np.inf)

    def person_y(self, times: np.ndarray) -> np.ndarray:
        phase = np.mod(times, 8.0) / 8.0
        return -2.0 + 4.0 * (1.0 - np.abs(2.0 * phase - 1.0))

    def measure(self, times: np.ndarray, angles: np.ndarray) -> Measurement:
        ux, uy = np.cos(angles), np.sin(angles)
        with np.errstate(divide="ignore", invalid="ignore"):
            d_front = np.where(ux > 1e-12, self.depth / ux, np.inf)
            y_front = d_front * uy
            d_front = np.where(np.abs(y_front) < 0.5, np.inf, d_front)  # the doorway
            d_side = np.where(np.abs(uy) > 1e-12, self.half_width / np.abs(uy), np.inf)
            d_side = np.where(
                d_side * ux <= self.depth, d_side, np.inf
            )  # the walls end at the far wall
        d = np.minimum(d_front, d_side)
        d = np.minimum(d, self._circle(ux, uy, 3.0, 1.5, 0.3))
        d = np.minimum(d, self._circle(ux, uy, 2.0, self.person_y(np.asarray(times)), 0.25))
        ranges = np.where(np.isfinite(d), d, np.nan)
        codes = np.where(np.isfinite(d), 0, 8191).astype(np.uint16)
        labels = np.where(np.isfinite(d), Label.VALID, Label.DROPOUT).astype(np.uint8)
        return Measurement(ranges=ranges, codes=codes, labels=labels)


class LogRangeSource:
    """A `RangeSource` replaying a range log: device time τ reads the scan whose
    ``t − t[0] ≤ τ`` (the latest started), at the nearest logged beam angle.

    Parameters
    ----------
    block : ScanBlock
        The log. Scans at the device's scan period replay exactly (scan i → log scan i).
    loop : bool
        Start again from the first scan after the last one (for a device that runs until stopped).
    max_angle_error : float
        Beams further than this (rad) from any logged beam read 'no echo'.
    """

    def __init__(
        self, block: ScanBlock, *, loop: bool = True, max_angle_error: float = np.deg2rad(0.3)
    ) -> None:
        if block.n_scans < 1:
            msg = "LogRangeSource: the range log has no scans"
            raise ValueError(msg)
        self.block = block
        self.loop = loop
        self.max_angle_error = max_angle_error
        self._t = block.t - block.t[0]
        step = float(np.median(np.diff(self._t))) if block.n_scans > 1 else 1.0
        self._duration = float(self._t[-1]) + step
        self._order = np.argsort(block.angles)
        self._sorted = block.angles[self._order]

    def measure(self, times: np.ndarray, angles: np.ndarray) -> Measurement:
        times = np.asarray(times, dtype=np.float64)
        tau = np.mod(times, self._duration) if self.loop else times
        scan = np.clip(
            np.searchsorted(self._t, tau + 1e-9, side="right") - 1, 0, self.block.n_scans - 1
        )
        k = np.clip(np.searchsorted(self._sorted, angles), 1, max(1, self._sorted.size - 1))
        k0 = np.clip(k - 1, 0, self._sorted.size - 1)
        k1 = np.clip(k, 0, self._sorted.size - 1)
        nearer = np.where(
            np.abs(self._sorted[k1] - angles) < np.abs(self._sorted[k0] - angles), k1, k0
        )
        beam = self._order[nearer]
        ranges = self.block.ranges[scan, beam].copy()
        far = np.abs(self.block.angles[beam] - angles) > self.max_angle_error
        if not self.loop:
            far |= times > self._duration
        ranges[far] = np.nan
        nan = np.isnan(ranges)
        if self.block.codes is not None:
            codes = np.where(nan, self.block.codes[scan, beam], 0).astype(np.uint16)
            codes[nan & (codes < 8183)] = 8191
        else:
            codes = np.where(nan, 8191, 0).astype(np.uint16)
        labels = self.block.labels[scan, beam].copy() if self.block.labels is not None else None
        return Measurement(ranges=ranges, codes=codes, labels=labels)
