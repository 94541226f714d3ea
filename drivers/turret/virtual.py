"""A virtual stepper turret: 0.001° per pulse, 0.01° backlash, trapezoidal speed profiles capped
at 16°/s pan and 8°/s tilt (PAPER §1; limits and caps from a `TurretConfig`, by default `MORCS1_TURRET`).

Every command becomes a segment on a per-axis timeline, so encoder and true angles are exact,
vectorised functions of time: the simulator evaluates them at each beam's own time.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from drivers.turret.base import MORCS1_TURRET, Axis, Turret, TurretConfig, TurretLimits

__all__ = ["VirtualTurret"]


@dataclass(frozen=True)
class _Segment:
    t0: float
    p0: float
    p1: float
    v: float  # cruise (or peak) speed, rad/s
    a: float
    t_acc: float
    duration: float
    out0: float  # output shaft angle at t0 (backlash state)


def _profile(distance: float, v_max: float, accel: float) -> tuple[float, float, float]:
    """Trapezoid (or triangle) for `distance`: (peak speed, acceleration time, total time)."""
    if distance <= 0:
        return v_max, 0.0, 0.0
    if distance >= v_max * v_max / accel:
        t_acc = v_max / accel
        return v_max, t_acc, 2 * t_acc + (distance - v_max * t_acc) / v_max
    v = math.sqrt(distance * accel)
    return v, v / accel, 2 * v / accel


class _AxisTimeline:
    def __init__(self, start: float, step: float, backlash: float) -> None:
        self.step, self.backlash = step, backlash
        self.start = start
        self.segments: list[_Segment] = []
        self._table: np.ndarray | None = None
        # the output shaft sits at the low side of the play, as after a positive approach
        self.out_start = self._quantise(start) - backlash / 2

    def _quantise(self, p: np.ndarray | float) -> np.ndarray | float:
        return np.rint(np.asarray(p) / self.step) * self.step

    @property
    def end_time(self) -> float:
        return self.segments[-1].t0 + self.segments[-1].duration if self.segments else 0.0

    @property
    def end_position(self) -> float:
        return self.segments[-1].p1 if self.segments else self.start

    def _out_after(self, seg: _Segment) -> float:
        m = float(self._quantise(seg.p1))
        return min(max(seg.out0, m - self.backlash / 2), m + self.backlash / 2)

    def add(self, t0: float, target: float, v_max: float, accel: float) -> float:
        p0 = self.end_position
        out0 = self._out_after(self.segments[-1]) if self.segments else self.out_start
        v, t_acc, duration = _profile(abs(target - p0), v_max, accel)
        self.segments.append(_Segment(t0, p0, target, v, accel, t_acc, duration, out0))
        return t0 + duration

    def evaluate(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(motor angle quantised to pulses, output shaft angle) at times t."""
        t = np.asarray(t, dtype=np.float64)
        if not self.segments:
            m = np.full(t.shape, float(self._quantise(self.start)))
            return m, np.full(t.shape, self.out_start)
        if self._table is None or len(self._table) != len(self.segments):
            self._table = np.array(
                [(s.t0, s.p0, s.p1, s.v, s.a, s.t_acc, s.duration, s.out0) for s in self.segments]
            )
        table = self._table
        i = np.searchsorted(table[:, 0], t, side="right") - 1
        before = i < 0
        t0, p0, p1, v, a, t_acc, dur, out0 = table[np.maximum(i, 0)].T
        tau = np.clip(t - t0, 0.0, dur)
        cruise = np.maximum(dur - 2 * t_acc, 0.0)
        t1 = np.clip(tau, 0.0, t_acc)
        t2 = np.clip(tau - t_acc, 0.0, cruise)
        t3 = np.clip(tau - t_acc - cruise, 0.0, t_acc)
        s = 0.5 * a * t1**2 + v * t2 + (v * t3 - 0.5 * a * t3**2)
        dist = np.abs(p1 - p0)
        s = np.where(tau >= dur, dist, np.minimum(s, dist))
        motor = p0 + np.sign(p1 - p0) * s
        motor = np.where(before, self.start, motor)
        out0 = np.where(before, self.out_start, out0)
        mq = self._quantise(motor)
        out = np.clip(out0, mq - self.backlash / 2, mq + self.backlash / 2)
        return mq, out


class VirtualTurret(Turret):
    """The paper's turret, simulated: exact encoder and shaft angles at any time.

    Parameters
    ----------
    config : TurretConfig — limits, caps, acceleration, pulse, backlash (default
        `MORCS1_TURRET`, the paper's turret; the composition root passes the robot file's).
    pan, tilt : starting angles in radians (default 0, 0).
    """

    def __init__(
        self, config: TurretConfig = MORCS1_TURRET, *, pan: float = 0.0, tilt: float = 0.0
    ) -> None:
        cfg = config
        self.config = cfg
        self.limits = TurretLimits.from_config(cfg)
        lim = self.limits
        self._axes = {
            "pan": _AxisTimeline(lim.check_target("pan", pan), lim.step, lim.backlash),
            "tilt": _AxisTimeline(lim.check_target("tilt", tilt), lim.step, lim.backlash),
        }

    @property
    def busy_until(self) -> float:
        return max(ax.end_time for ax in self._axes.values())

    def move_to(
        self,
        *,
        pan: float | None = None,
        tilt: float | None = None,
        pan_speed: float | None = None,
        tilt_speed: float | None = None,
        at: float | None = None,
    ) -> float:
        lim = self.limits
        plan: list[tuple[Axis, float, float]] = []
        for axis, target, speed in (("pan", pan, pan_speed), ("tilt", tilt, tilt_speed)):
            if target is None:
                if speed is not None:
                    lim.check_speed(axis, speed)
                continue
            plan.append((axis, lim.check_target(axis, float(target)), lim.check_speed(axis, speed)))
        start = self.busy_until if at is None else max(float(at), self.busy_until)
        end = start
        for axis, target, speed in plan:
            end = max(end, self._axes[axis].add(start, target, speed, lim.accel))
        return end

    def encoder_at(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        return self._axes["pan"].evaluate(t)[0], self._axes["tilt"].evaluate(t)[0]

    def angles_at(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        return self._axes["pan"].evaluate(t)[1], self._axes["tilt"].evaluate(t)[1]

    def segments(self, axis: Axis) -> list[tuple[float, float, float, float]]:
        """The queued moves of one axis as (t_start, t_end, from, to) — rad and s."""
        return [(s.t0, s.t0 + s.duration, s.p0, s.p1) for s in self._axes[axis].segments]
