"""The pan/tilt turret interface: limits, speed caps, `move_to`, `sweep`, angles at any time.

Angles are radians inside (SI), degrees in configs and in error messages. Tilt < 0 looks down
(PAPER §1: pan ±150°, tilt −50° … +15°, limited in use to 16°/s pan and 8°/s tilt). A command
outside the limits or above a cap is refused with an error naming the axis, the value and the
limit. Time is the turret's own timeline in seconds (for the simulator: scene/device time).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from workbench.errors import WorkbenchError
from workbench.schema import ConfigValueError, spec

__all__ = ["MORCS1_TURRET", "Axis", "Turret", "TurretConfig", "TurretError", "TurretLimits"]

Axis = Literal["pan", "tilt"]


@dataclass(frozen=True)
class TurretConfig:
    """Pan/tilt turret limits and speed caps (degrees, degrees per second): the `[turret]`
    table of `configs/robot/*.toml`. Every key is required in a file; `MORCS1_TURRET` is the
    paper's turret."""

    pan_min_deg: float = field(metadata=spec(lo=-180.0, hi=180.0))
    pan_max_deg: float = field(metadata=spec(lo=-180.0, hi=180.0))
    tilt_min_deg: float = field(metadata=spec(lo=-90.0, hi=90.0))
    tilt_max_deg: float = field(metadata=spec(lo=-90.0, hi=90.0))
    pan_speed_max_deg_s: float = field(metadata=spec(lo=0.0, hi=90.0, lo_open=True))
    tilt_speed_max_deg_s: float = field(metadata=spec(lo=0.0, hi=90.0, lo_open=True))
    accel_deg_s2: float = field(metadata=spec(lo=0.0, hi=1000.0, lo_open=True))
    step_deg: float = field(metadata=spec(lo=0.0, hi=1.0, lo_open=True))
    backlash_deg: float = field(metadata=spec(lo=0.0, hi=1.0))

    def __post_init__(self) -> None:
        if self.pan_min_deg >= self.pan_max_deg:
            raise ConfigValueError(
                "pan_min_deg",
                f"must be < pan_max_deg ({self.pan_max_deg!r}), got {self.pan_min_deg!r}",
            )
        if self.tilt_min_deg >= self.tilt_max_deg:
            raise ConfigValueError(
                "tilt_min_deg",
                f"must be < tilt_max_deg ({self.tilt_max_deg!r}), got {self.tilt_min_deg!r}",
            )


#: the paper's turret (PAPER §1): pan ±150°, tilt −50° … +15° (tilt < 0 looks down), limited in
#: use to 16°/s pan and 8°/s tilt; 40°/s² stepper ramps, 0.001° pulses (1.8° steps, 10×
#: micro-stepping, 180:1), 0.01° backlash. Equal to `[turret]` of `configs/robot/morcs1.toml`.
MORCS1_TURRET = TurretConfig(
    pan_min_deg=-150.0,
    pan_max_deg=150.0,
    tilt_min_deg=-50.0,
    tilt_max_deg=15.0,
    pan_speed_max_deg_s=16.0,
    tilt_speed_max_deg_s=8.0,
    accel_deg_s2=40.0,
    step_deg=0.001,
    backlash_deg=0.01,
)


class TurretError(WorkbenchError, ValueError):
    """A turret command was refused: the message names the axis, the value and the limit."""


@dataclass(frozen=True)
class TurretLimits:
    """Travel limits (rad), speed caps (rad/s), acceleration (rad/s²), pulse and backlash (rad)."""

    pan_min: float
    pan_max: float
    tilt_min: float
    tilt_max: float
    pan_speed_max: float
    tilt_speed_max: float
    accel: float
    step: float
    backlash: float

    @classmethod
    def from_config(cls, cfg: TurretConfig) -> TurretLimits:
        r = math.radians
        return cls(
            pan_min=r(cfg.pan_min_deg),
            pan_max=r(cfg.pan_max_deg),
            tilt_min=r(cfg.tilt_min_deg),
            tilt_max=r(cfg.tilt_max_deg),
            pan_speed_max=r(cfg.pan_speed_max_deg_s),
            tilt_speed_max=r(cfg.tilt_speed_max_deg_s),
            accel=r(cfg.accel_deg_s2),
            step=r(cfg.step_deg),
            backlash=r(cfg.backlash_deg),
        )

    def range_of(self, axis: Axis) -> tuple[float, float]:
        return (self.pan_min, self.pan_max) if axis == "pan" else (self.tilt_min, self.tilt_max)

    def cap_of(self, axis: Axis) -> float:
        return self.pan_speed_max if axis == "pan" else self.tilt_speed_max

    def check_target(self, axis: Axis, value: float) -> float:
        lo, hi = self.range_of(axis)
        eps = 1e-9
        if not math.isfinite(value) or value < lo - eps or value > hi + eps:
            msg = (
                f"{axis}: target {math.degrees(value):.3f} deg is outside the limit "
                f"{math.degrees(lo):.1f} ... {math.degrees(hi):.1f} deg"
            )
            raise TurretError(msg)
        return min(max(value, lo), hi)

    def check_speed(self, axis: Axis, speed: float | None) -> float:
        cap = self.cap_of(axis)
        if speed is None:
            return cap
        if not math.isfinite(speed) or speed <= 0:
            msg = f"{axis}: speed must be > 0 deg/s, got {math.degrees(speed):.3f} deg/s"
            raise TurretError(msg)
        if speed > cap * (1 + 1e-9):
            msg = (
                f"{axis}: speed {math.degrees(speed):.3f} deg/s exceeds the cap "
                f"{math.degrees(cap):.1f} deg/s"
            )
            raise TurretError(msg)
        return speed


class Turret(ABC):
    """A pan/tilt head. Commands are queued on the turret's timeline; angles can be asked for
    at any time (past or future), which is what deskewing and simulation need."""

    limits: TurretLimits

    @abstractmethod
    def move_to(
        self,
        *,
        pan: float | None = None,
        tilt: float | None = None,
        pan_speed: float | None = None,
        tilt_speed: float | None = None,
        at: float | None = None,
    ) -> float:
        """Move one or both axes (rad) at up to the given speeds (rad/s; default: the caps),
        starting at time `at` or when the previous command ends. Returns the arrival time (s)."""

    @abstractmethod
    def encoder_at(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """(pan, tilt) as the encoders read them at times t (s): arrays of t's shape, rad."""

    def angles_at(self, t: np.ndarray | float) -> tuple[np.ndarray, np.ndarray]:
        """The true mechanical (pan, tilt) at t; a real turret only knows its encoders."""
        return self.encoder_at(t)

    @property
    @abstractmethod
    def busy_until(self) -> float:
        """The time (s) at which the last queued command ends."""

    def sweep(
        self,
        axis: Axis,
        start: float,
        stop: float,
        speed: float,
        *,
        at: float | None = None,
    ) -> tuple[float, float]:
        """Go to `start` at the cap, then sweep to `stop` at `speed` (rad, rad/s).

        Returns (t_start, t_end) of the sweep proper.
        """
        self.limits.check_target(axis, start)
        self.limits.check_target(axis, stop)
        self.limits.check_speed(axis, speed)
        t0 = self.move_to(**{axis: start}, at=at)
        t1 = self.move_to(**{axis: stop, f"{axis}_speed": speed})
        return t0, t1
