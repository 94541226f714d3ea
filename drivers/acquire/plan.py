"""Survey planning: a field of view and sweep rates (`configs/plans/*.toml`) become tilt sweeps
at pan stops, checked against the turret's limits and caps (PAPER §1)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from drivers.lms2xx.timing import beam_layout
from drivers.robot_config import MORCS1, LMSConfig, RobotConfig, TurretConfig
from drivers.turret import Turret, VirtualTurret
from workbench.errors import InputError
from workbench.schema import ConfigValueError, load_config, spec

__all__ = ["SurveyPlan", "SurveyPlanConfig", "load_plan", "plan_from_config", "plan_survey"]


# -- configuration -----------------------------------------------------------------------------


@dataclass(frozen=True)
class SurveyPlanConfig:
    """A survey request (`configs/plans/*.toml`): field of view and sweep rates, degrees."""

    name: str = ""
    azimuth_min_deg: float = field(default=-180.0, metadata=spec(lo=-360.0, hi=360.0))
    azimuth_max_deg: float = field(default=180.0, metadata=spec(lo=-360.0, hi=360.0))
    tilt_min_deg: float = field(default=-50.0, metadata=spec(lo=-90.0, hi=90.0))
    tilt_max_deg: float = field(default=15.0, metadata=spec(lo=-90.0, hi=90.0))
    tilt_rate_deg_s: float = field(default=8.0, metadata=spec(lo=0.0, hi=90.0, lo_open=True))
    #: pan moves between stops; default the turret's cap
    pan_rate_deg_s: float | None = None
    #: neighbouring scan fans overlap this much (the fan's edges never see the ground)
    overlap_deg: float = field(default=60.0, metadata=spec(lo=0.0, hi=179.0))

    def __post_init__(self) -> None:
        if self.azimuth_min_deg >= self.azimuth_max_deg:
            raise ConfigValueError(
                "azimuth_min_deg",
                f"must be < azimuth_max_deg ({self.azimuth_max_deg!r}), got {self.azimuth_min_deg!r}",
            )
        if self.azimuth_max_deg - self.azimuth_min_deg > 360.0:
            raise ConfigValueError("azimuth_max_deg", "the azimuth range spans more than 360 deg")
        if self.tilt_min_deg >= self.tilt_max_deg:
            raise ConfigValueError(
                "tilt_min_deg",
                f"must be < tilt_max_deg ({self.tilt_max_deg!r}), got {self.tilt_min_deg!r}",
            )


def load_plan(path: str | Path) -> SurveyPlanConfig:
    """Read a survey plan TOML (`configs/plans/*.toml`)."""
    return load_config(path, SurveyPlanConfig)


# -- survey planning ---------------------------------------------------------------------------


@dataclass(frozen=True)
class SurveyPlan:
    """Turret sweeps covering a field of view, checked against the turret's limits and caps.

    Angles in radians, rates in rad/s, times in seconds. `sweeps` are the tilt sweeps proper as
    (t_start, t_end, pan, tilt_from, tilt_to); the turret starts at pan = tilt = 0 and moves to
    the first stop at its caps (scans are recorded all along).
    """

    pan_stops: tuple[float, ...]
    tilt_range: tuple[float, float]
    tilt_rate: float
    pan_rate: float
    fan: float
    azimuth: tuple[float, float]
    sweeps: tuple[tuple[float, float, float, float, float], ...]
    duration: float
    scan_period: float
    n_beams: int
    turret: TurretConfig

    @property
    def n_scans(self) -> int:
        return math.ceil(self.duration / self.scan_period)

    @property
    def line_spacing(self) -> float:
        """Tilt between consecutive scans during a sweep, rad."""
        return self.tilt_rate * self.scan_period

    @property
    def expected_readings(self) -> int:
        return self.n_scans * self.n_beams

    def program(self, turret: Turret) -> list[tuple[float, float]]:
        """Queue the plan on `turret` (from its current timeline); returns sweep intervals."""
        lo, hi = self.tilt_range
        out = []
        for k, pan in enumerate(self.pan_stops):
            start, stop = (lo, hi) if k % 2 == 0 else (hi, lo)
            turret.move_to(pan=pan, tilt=start, pan_speed=self.pan_rate)
            out.append(turret.sweep("tilt", start, stop, self.tilt_rate))
        return out

    def describe(self) -> str:
        d = math.degrees
        lines = [
            f"survey plan: azimuth {d(self.azimuth[0]):.1f} ... {d(self.azimuth[1]):.1f} deg "
            f"with the {d(self.fan):.0f} deg scan fan: {len(self.pan_stops)} pan stop(s) at "
            + ", ".join(f"{d(p):.1f}" for p in self.pan_stops)
            + " deg",
            f"  tilt {d(self.tilt_range[0]):.1f} ... {d(self.tilt_range[1]):.1f} deg at "
            f"{d(self.tilt_rate):.2f} deg/s (pan moves at {d(self.pan_rate):.1f} deg/s)",
            f"  duration {self.duration:.1f} s: {self.n_scans} scans x {self.n_beams} beams = "
            f"{self.expected_readings:,} readings",
            f"  line spacing {d(self.line_spacing):.3f} deg between scans "
            f"({self.line_spacing * 5.0 * 100:.1f} cm at 5 m, {self.line_spacing * 10.0 * 100:.1f} cm at 10 m)",
        ]
        for k, (t0, t1, pan, a, b) in enumerate(self.sweeps):
            lines.append(
                f"  sweep {k + 1}: pan {d(pan):.1f} deg, tilt {d(a):.1f} -> {d(b):.1f} deg, "
                f"t = {t0:.2f} ... {t1:.2f} s"
            )
        return "\n".join(lines)

    __str__ = describe


def plan_survey(
    azimuth_deg: tuple[float, float] = (-180.0, 180.0),
    tilt_deg: tuple[float, float] = (-50.0, 15.0),
    *,
    tilt_rate_deg_s: float | None = None,
    pan_rate_deg_s: float | None = None,
    overlap_deg: float = 60.0,
    turret: TurretConfig | None = None,
    lms: LMSConfig | None = None,
) -> SurveyPlan:
    """Plan tilt sweeps at pan stops that cover `azimuth_deg` × `tilt_deg`.

    The scan fan covers pan ± fov/2 (±90° for the 180° variant). Near its edges (λ → ±90°)
    the beams lie along the tilt axis and never reach the ground, which leaves a blind strip
    beside the robot, so neighbouring fans overlap by `overlap_deg`: one stop when the width
    fits in one fan, else ⌈(width − fov) / (fov − overlap)⌉ + 1 stops spread evenly; a full
    circle takes ⌈360 / (fov − overlap)⌉ evenly spaced stops (three, at −120°, 0°, 120°, with
    the defaults). Raises `drivers.turret.TurretError` naming
    the axis, the value and the limit when the request exceeds the turret.
    """
    from drivers.turret import TurretError

    turret = turret or MORCS1.turret
    lms = lms or MORCS1.lms
    vt = VirtualTurret(turret)
    lim = vt.limits
    a0, a1 = (math.radians(a) for a in azimuth_deg)
    if not a0 < a1:
        msg = f"survey: azimuth range must be increasing, got {azimuth_deg!r}"
        raise InputError(msg)
    fan = math.radians(lms.field_of_view_deg)
    overlap = math.radians(overlap_deg)
    if not 0.0 <= overlap < fan:
        msg = f"survey: overlap_deg must be in [0, {lms.field_of_view_deg}), got {overlap_deg!r}"
        raise InputError(msg)
    width = a1 - a0
    if width >= 2 * math.pi - 1e-9:
        n_stops = math.ceil(2 * math.pi / (fan - overlap) - 1e-9)
        centre = 0.5 * (a0 + a1)
        stops = list(centre + (np.arange(n_stops) - (n_stops - 1) / 2) * 2 * math.pi / n_stops)
    elif width <= fan + 1e-9:
        stops = [0.5 * (a0 + a1)]
    else:
        n_stops = math.ceil((width - fan) / (fan - overlap) - 1e-9) + 1
        stops = list(a0 + fan / 2 + np.arange(n_stops) * (width - fan) / (n_stops - 1))
    for s in stops:
        if s < lim.pan_min - 1e-9 or s > lim.pan_max + 1e-9:
            msg = (
                f"pan: a stop at {math.degrees(s):.1f} deg is needed to cover azimuth "
                f"{azimuth_deg[0]} ... {azimuth_deg[1]} deg, outside the limit "
                f"{math.degrees(lim.pan_min):.1f} ... {math.degrees(lim.pan_max):.1f} deg"
            )
            raise TurretError(msg)
    t_lo, t_hi = (lim.check_target("tilt", math.radians(t)) for t in tilt_deg)
    if not t_lo < t_hi:
        msg = f"survey: tilt range must be increasing, got {tilt_deg!r}"
        raise InputError(msg)
    tilt_rate = lim.check_speed(
        "tilt", None if tilt_rate_deg_s is None else math.radians(tilt_rate_deg_s)
    )
    pan_rate = lim.check_speed(
        "pan", None if pan_rate_deg_s is None else math.radians(pan_rate_deg_s)
    )
    layout = beam_layout(float(lms.field_of_view_deg), float(lms.resolution_deg), lms.scan_rate_hz)
    plan = SurveyPlan(
        pan_stops=tuple(float(s) for s in stops),
        tilt_range=(t_lo, t_hi),
        tilt_rate=tilt_rate,
        pan_rate=pan_rate,
        fan=fan,
        azimuth=(a0, a1),
        sweeps=(),
        duration=0.0,
        scan_period=layout.scan_period,
        n_beams=layout.n_beams,
        turret=turret,
    )
    intervals = plan.program(vt)
    sweeps = tuple(
        (t0, t1, s, *((t_lo, t_hi) if k % 2 == 0 else (t_hi, t_lo)))
        for k, ((t0, t1), s) in enumerate(zip(intervals, plan.pan_stops, strict=True))
    )
    return dataclasses.replace(plan, sweeps=sweeps, duration=vt.busy_until)


def plan_from_config(cfg: SurveyPlanConfig | None, robot: RobotConfig) -> SurveyPlan:
    cfg = cfg or SurveyPlanConfig()
    return plan_survey(
        (cfg.azimuth_min_deg, cfg.azimuth_max_deg),
        (cfg.tilt_min_deg, cfg.tilt_max_deg),
        tilt_rate_deg_s=cfg.tilt_rate_deg_s,
        pan_rate_deg_s=cfg.pan_rate_deg_s,
        overlap_deg=cfg.overlap_deg,
        turret=robot.turret,
        lms=robot.lms,
    )
