"""What feeds the virtual LMS291 (a `drivers.rangesource.RangeSource`): the built-in room (through
the simulator's beam model) and a range-log player."""

from __future__ import annotations

from typing import ClassVar

import numpy as np

from drivers.rangesource import Measurement
from drivers.sim import Hits
from drivers.sim.beam import BeamModel
from drivers.sim.simulated import SimSource
from workbench.errors import InputError
from workbench.geometry import Mount
from workbench.scan import ScanBlock

__all__ = ["LogRangeSource", "RoomSource"]


class _Room:
    """The room as the simulator's beam model sees a scene: `cast_rays` → `Hits`.

    Vertical surfaces only (an endless floor-to-ceiling room): the far wall x = depth with its
    doorway (|y| < 0.5 m, nothing behind it within range), the side walls y = ±half_width up to
    the far wall, the pillar and the walking person (vertical cylinders).
    """

    #: object ids (as a scene's: k ≥ 1) and reflectivities
    FAR_WALL, LEFT_WALL, RIGHT_WALL, PILLAR, PERSON = 1, 2, 3, 4, 5
    REFLECTIVITY: ClassVar[dict[int, float]] = {
        FAR_WALL: 0.6,
        LEFT_WALL: 0.6,
        RIGHT_WALL: 0.6,
        PILLAR: 0.4,
        PERSON: 0.3,
    }
    PILLAR_AT, PILLAR_R = (3.0, 1.5), 0.3
    PERSON_X, PERSON_R = 2.0, 0.25

    def __init__(self, depth: float, half_width: float) -> None:
        self.depth = depth
        self.half_width = half_width

    @staticmethod
    def person_y(times: np.ndarray) -> np.ndarray:
        phase = np.mod(times, 8.0) / 8.0
        return -2.0 + 4.0 * (1.0 - np.abs(2.0 * phase - 1.0))

    @staticmethod
    def _cylinder(
        o: np.ndarray, d: np.ndarray, cx: np.ndarray | float, cy: np.ndarray | float, r: float
    ) -> tuple[np.ndarray, np.ndarray]:
        """Distance along unit rays (o, d) to a vertical cylinder, and |cos| of the incidence."""
        px, py = o[:, 0] - cx, o[:, 1] - cy
        a = d[:, 0] ** 2 + d[:, 1] ** 2
        b = px * d[:, 0] + py * d[:, 1]
        c = px * px + py * py - r * r
        disc = b * b - a * c
        with np.errstate(invalid="ignore", divide="ignore"):
            t = (-b - np.sqrt(np.where(disc >= 0, disc, 0.0))) / a
        t = np.where((disc >= 0) & (a > 1e-24) & (t > 0), t, np.inf)
        with np.errstate(invalid="ignore"):
            nx, ny = (px + t * d[:, 0]) / r, (py + t * d[:, 1]) / r
            cos = np.abs(d[:, 0] * nx + d[:, 1] * ny)
        return t, np.where(np.isfinite(t), cos, 0.0)

    def cast_rays(
        self,
        rays: np.ndarray,
        times: np.ndarray | None = None,
        *,
        repeat: int = 1,
        nthreads: int = 0,
    ) -> Hits:
        """(n, 6) rays (origin, unit direction); `times` per ray of one of `repeat` blocks."""
        rays = np.asarray(rays, dtype=np.float64)
        o, d = rays[:, :3], rays[:, 3:]
        n = len(rays)
        t = np.full(n, np.inf)
        oid = np.full(n, -1, np.int32)
        cos = np.zeros(n)

        def closer(tc: np.ndarray, cc: np.ndarray, k: int) -> None:
            sel = tc < t
            t[sel], oid[sel], cos[sel] = tc[sel], k, cc[sel]

        with np.errstate(invalid="ignore", divide="ignore"):
            tf = np.where(d[:, 0] > 1e-12, (self.depth - o[:, 0]) / d[:, 0], np.inf)
            door = np.abs(o[:, 1] + tf * d[:, 1]) < 0.5
            closer(np.where((tf > 0) & ~door, tf, np.inf), np.abs(d[:, 0]), self.FAR_WALL)
            for sign, k in ((1.0, self.LEFT_WALL), (-1.0, self.RIGHT_WALL)):
                ts = np.where(
                    sign * d[:, 1] > 1e-12, (sign * self.half_width - o[:, 1]) / d[:, 1], np.inf
                )
                ts = np.where((ts > 0) & (o[:, 0] + ts * d[:, 0] <= self.depth), ts, np.inf)
                closer(ts, np.abs(d[:, 1]), k)
        closer(*self._cylinder(o, d, *self.PILLAR_AT, self.PILLAR_R), self.PILLAR)
        if times is not None:
            y = np.tile(self.person_y(np.asarray(times, dtype=np.float64)), repeat)
            closer(*self._cylinder(o, d, self.PERSON_X, y, self.PERSON_R), self.PERSON)
        refl = np.zeros(n)
        for k, r in self.REFLECTIVITY.items():
            refl[oid == k] = r
        return Hits(t=t, object_id=oid, cos_incidence=cos, reflectivity=refl)


class RoomSource(SimSource):
    """The built-in scene, measured through the simulator's LMS291 beam model: a 12 × 6 m room
    seen from its middle, an open doorway in the far wall (no echo), a pillar, and a person
    walking across at 1 m/s.

    Scanner at the origin looking along +x; walls at x = 6 m and y = ±3 m; the doorway
    (|y| < 0.5 m) opens onto nothing within range; pillar r = 0.3 m at (3.0, 1.5); the person
    (r = 0.25 m) at x = 2 m, y sweeping −2 … 2 m and back (period 8 s). The readings carry the
    model's σ(ρ) range noise, mixed pixels at the pillar's and the person's edges, impulse
    noise and dropouts (`drivers.sim.rays.BeamModel`, default: its defaults in mm, so that
    the device's own units set the resolution); deterministic for a `seed` (keyed to the
    mirror turn, as every simulator source).
    """

    def __init__(
        self,
        *,
        depth: float = 6.0,
        half_width: float = 3.0,
        model: BeamModel | None = None,
        seed: int = 0,
    ) -> None:
        super().__init__(
            _Room(depth, half_width),
            model=model if model is not None else BeamModel(units="mm"),
            mount=Mount(d0=0.0, d1=0.0, d2=0.0),
            seed=seed,
            keep_truth=False,
        )
        self.depth = depth
        self.half_width = half_width

    person_y = staticmethod(_Room.person_y)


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

    #: every beam is looked up on its own: many mirror turns per call give the same readings
    many_turns = True

    def __init__(
        self, block: ScanBlock, *, loop: bool = True, max_angle_error: float = np.deg2rad(0.3)
    ) -> None:
        if block.n_scans < 1:
            msg = "LogRangeSource: the range log has no scans"
            raise InputError(msg)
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
