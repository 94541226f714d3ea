"""The simulator as a `RangeSource`: what each LMS beam measures at its own time (`sim://` is
`drivers.urlhandler.sim`).

The virtual LMS291 calls `SimSource.measure(times, angles)` once per mirror turn when paced and
for a batch of scans when unpaced (``many_turns``); the in-process acquisition 64 scans a call. Turret angles and robot pose are evaluated at every beam's time (they
are deterministic functions of time), and each turn's randomness is keyed by (seed, turn
index) so the same seed gives bit-identical readings whoever calls and however the calls are
grouped. Labels and true ranges do not travel over the LMS protocol: the source keeps them
(`truth`) for the acquisition to attach.
"""

from __future__ import annotations

import itertools
import math
import threading
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from drivers.lms2xx.timing import ROTATION_HZ
from drivers.rangesource import Measurement
from drivers.sim.beam import N_UNIFORMS, BeamModel, simulate_readings
from drivers.sim.rays import beam_rays
from drivers.urlhandler._query import parse_value
from workbench.errors import InputError
from workbench.geometry import Mount
from workbench.schema import from_mapping

__all__ = ["SimSource", "TurnTruth", "beam_model_for", "parse_value"]

#: diagnostics kept per turn (see lidar.Readings)
_TRUTH_FIELDS = ("labels", "true_range", "object_id", "fg", "bg", "fg_object", "bg_object", "sigma")


@dataclass(frozen=True)
class TurnTruth:
    """What the simulator knows about one mirror turn's readings (arrays of the turn's beams)."""

    times: np.ndarray
    angles: np.ndarray
    ranges: np.ndarray
    labels: np.ndarray
    true_range: np.ndarray
    object_id: np.ndarray
    fg: np.ndarray
    bg: np.ndarray
    fg_object: np.ndarray
    bg_object: np.ndarray
    sigma: np.ndarray


def beam_model_for(
    scene, overrides: dict[str, Any] | None = None, *, defaults: dict[str, Any] | None = None
) -> BeamModel:
    """The beam model: `overrides` over the scene's `[lidar]` table over `defaults` (e.g. the
    robot's units) over the BeamModel defaults, validated (errors name the scene file)."""
    data = {**(defaults or {}), **scene.config.lidar, **(overrides or {})}
    return from_mapping(data, BeamModel, source=scene.source, prefix="lidar")


class SimSource:
    """Ray-cast LMS291 readings of a scene, seen from a turret on a robot.

    Parameters
    ----------
    scene : drivers.sim.scene.Scene
    model : BeamModel (default: the scene's `[lidar]` table over the defaults).
    mount : workbench.geometry.Mount (default: the paper's robot).
    turret : a `drivers.turret.Turret` (its true `angles_at` are used), a callable
        t -> (pan, tilt) in rad, or None (pan = tilt = 0).
    robot : a `drivers.sim.robot.Robot` (its `true_pose`), a callable t -> (n, 6), or None
        (standing at the origin).
    seed : the reading noise seed.
    keep_truth : keep every turn's labels and true ranges for `truth()` (on by default).
    nthreads : Open3D ray-casting threads (0 = all cores).
    """

    #: `measure` takes the beams of many mirror turns at once (drivers.rangesource.RangeSource)
    many_turns = True

    def __init__(
        self,
        scene,
        *,
        model: BeamModel | None = None,
        mount: Mount | None = None,
        turret: Any = None,
        robot: Any = None,
        seed: int = 0,
        rotation_hz: float = ROTATION_HZ,
        keep_truth: bool = True,
        nthreads: int = 0,
    ) -> None:
        self.scene = scene
        self.model = model or beam_model_for(scene)
        self.mount = mount or Mount()
        self._turret = _turret_fn(turret)
        self._robot = _robot_fn(robot)
        self.seed = int(seed)
        if self.seed < 0:
            msg = f"seed must be >= 0, got {seed!r}"
            raise InputError(msg)
        self.rotation_hz = rotation_hz
        self.keep_truth = keep_truth
        self.nthreads = nthreads
        self.n_beams_measured = 0
        self._truth: dict[int, TurnTruth] = {}
        # the virtual LMS291 measures on its own thread while the acquisition reads the truth
        self._lock = threading.Lock()

    # -- the RangeSource protocol --------------------------------------------------------------
    def measure(self, times: np.ndarray, angles: np.ndarray) -> Measurement:
        """times : (n,) float64 s, non-decreasing; angles : (n,) float64 rad λ. The beams of
        one or more complete mirror turns, each turn's beams contiguous and in device order."""
        times = np.round(np.asarray(times, dtype=np.float64), 9)
        angles = np.round(np.asarray(angles, dtype=np.float64), 12)
        if times.shape != angles.shape or times.ndim != 1:
            msg = f"measure: times and angles must be equal (n,) arrays, got {times.shape} and {angles.shape}"
            raise InputError(msg)
        n = times.size
        if n == 0:
            empty = np.empty(0)
            return Measurement(empty, np.empty(0, np.uint16), np.empty(0, np.uint8))
        turn = np.floor(times * self.rotation_hz + 1e-6).astype(np.int64)
        if (np.diff(turn) < 0).any():
            msg = "measure: times must be non-decreasing (one mirror turn after another)"
            raise InputError(msg)
        if turn[0] < 0:
            msg = f"measure: times must be >= 0 (device time), got {float(times[0])!r}"
            raise InputError(msg)
        starts = np.flatnonzero(np.diff(turn, prepend=turn[0] - 1))
        bounds = np.append(starts, n)
        uniforms = np.empty((n, N_UNIFORMS))
        normals = np.empty(n)
        for a, b in itertools.pairwise(bounds):
            rng = np.random.default_rng([self.seed, int(turn[a])])
            uniforms[a:b] = rng.random((b - a, N_UNIFORMS))
            normals[a:b] = rng.standard_normal(b - a)
        pan, tilt = self._turret(times)
        pose = self._robot(times)
        origins, dirs, across, normal = beam_rays(angles, pan, tilt, pose, self.mount)
        readings = simulate_readings(
            self.scene, origins, dirs, across, normal, times, self.model, uniforms, normals,
            nthreads=self.nthreads,
        )  # fmt: skip
        self.n_beams_measured += n
        if self.keep_truth:
            with self._lock:
                self._keep(turn, bounds, times, angles, readings)
        return Measurement(ranges=readings.ranges, codes=readings.codes, labels=readings.labels)

    def _keep(
        self,
        turn: np.ndarray,
        bounds: np.ndarray,
        times: np.ndarray,
        angles: np.ndarray,
        readings: Any,
    ) -> None:
        for a, b in itertools.pairwise(bounds):
            self._truth[int(turn[a])] = TurnTruth(
                times=times[a:b],
                angles=angles[a:b],
                ranges=readings.ranges[a:b],
                **{f: getattr(readings, f)[a:b] for f in _TRUTH_FIELDS},
            )

    # -- what the protocol does not carry ------------------------------------------------------
    def turn_truth(self, turn: int) -> TurnTruth:
        try:
            with self._lock:
                return self._truth[turn]
        except KeyError:
            msg = f"no simulated readings kept for mirror turn {turn} (t = {turn / self.rotation_hz:.4f} s)"
            raise KeyError(msg) from None

    def truth(
        self,
        t: np.ndarray,
        beam_time: np.ndarray,
        angles: np.ndarray,
        fields: tuple[str, ...] = ("labels", "true_range"),
    ) -> dict[str, np.ndarray]:
        """The kept diagnostics of a block of scans, laid out as its range image.

        Parameters
        ----------
        t : (n_scans,) scan times (device clock, s); beam_time : (n_beams,) offsets;
        angles : (n_beams,) rad — the block's beams (to check the layout).

        Returns {field: (n_scans, n_beams) array} for `fields` (see `TurnTruth`).
        """
        t = np.asarray(t, dtype=np.float64)
        beam_time = np.asarray(beam_time, dtype=np.float64)
        offset = np.floor(np.round(beam_time, 9) * self.rotation_hz + 1e-6).astype(np.int64)
        first = np.floor(np.round(t, 9) * self.rotation_hz + 1e-6).astype(np.int64)
        out = {}
        for m in np.unique(offset):
            cols = np.flatnonzero(offset == m)
            kept = [self.turn_truth(int(turn)) for turn in first + m]
            for tt, turn in ((kept[0], first[0] + m), (kept[-1], first[-1] + m)):
                if tt.angles.size != cols.size or not np.allclose(
                    tt.angles, angles[cols], atol=1e-9
                ):
                    msg = (
                        f"mirror turn {int(turn)}: the kept beams do not match the block's layout "
                        f"({tt.angles.size} kept, {cols.size} expected)"
                    )
                    raise InputError(msg)
            for name in fields:
                values = np.stack([getattr(tt, name) for tt in kept])
                if name not in out:
                    out[name] = np.zeros((t.size, beam_time.size), dtype=values.dtype)
                out[name][:, cols] = values
        return out

    def forget_before(self, t: float) -> None:
        """Drop the kept diagnostics of turns that ended before time t (s): bounded memory."""
        limit = math.floor(t * self.rotation_hz)
        with self._lock:
            for turn in [k for k in self._truth if k < limit]:
                del self._truth[turn]


def _turret_fn(turret: Any) -> Callable[[np.ndarray], tuple[np.ndarray, np.ndarray]]:
    if turret is None:
        return lambda t: (np.zeros_like(t), np.zeros_like(t))
    if hasattr(turret, "angles_at"):
        return turret.angles_at
    if callable(turret):
        return turret
    msg = (
        f"turret must be a Turret, a callable t -> (pan, tilt) or None, got {type(turret).__name__}"
    )
    raise TypeError(msg)


def _robot_fn(robot: Any) -> Callable[[np.ndarray], np.ndarray]:
    if robot is None:
        return lambda t: np.zeros((np.size(t), 6))
    if hasattr(robot, "true_pose"):
        return robot.true_pose
    if callable(robot):
        return robot
    msg = f"robot must be a Robot, a callable t -> (n, 6) or None, got {type(robot).__name__}"
    raise TypeError(msg)
