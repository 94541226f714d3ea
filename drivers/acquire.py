"""Acquisition: plan and run turret surveys and ground-looking drives, delivering `ScanBlock`s.

`survey` (robot still; tilt sweeps at pan stops covering a field of view within the turret's
limits and caps → one full 3D cloud) and `drive` (robot moving at 0.20–0.35 m/s with the tilt at
−45° → an accumulated world cloud), PAPER §1 and §7. Each runs (a) through the virtual LMS291 on
a pseudo-terminal with the real client (`via="pty"`), (b) in-process (`via="inprocess"`: the same
`SimSource` called exactly as the device calls it, turn k at k/75 s), giving identical output for
the same seed, or (c) against a real device URL (`via="lms:///dev/ttyUSB0"`) with a turret
object. Per-beam times, turret encoder angles and robot poses are attached to every scan.
"""

from __future__ import annotations

import contextlib
import dataclasses
import logging
import math
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from drivers.lms2xx.timing import BeamLayout, beam_layout
from drivers.robot_config import MORCS1, LMSConfig, RobotConfig, TurretConfig, load_robot_config
from drivers.sim.lidar import BeamModel
from drivers.sim.robot import PathConfig, Robot, load_path
from drivers.sim.scene import Scene, load_scene
from drivers.sim.source import SimSource, beam_model_for
from drivers.turret import Turret, VirtualTurret
from workbench.geometry import Mount, scan_to_world
from workbench.resources import CONFIG_DIR
from workbench.scan import Label, ScanBlock
from workbench.schema import ConfigValueError, load_config, spec

__all__ = [
    "Acquisition",
    "AcquisitionError",
    "SurveyPlan",
    "SurveyPlanConfig",
    "as_scene",
    "default_path",
    "drive",
    "load_path",
    "load_plan",
    "load_robot_config",
    "observed_ground_truth",
    "plan_survey",
    "survey",
]

log = logging.getLogger(__name__)

#: drive speeds of the paper's experiment (PAPER §7), m/s
PAPER_SPEEDS = (0.20, 0.35)
VIA_SIM = ("inprocess", "pty")


class AcquisitionError(RuntimeError):
    """An acquisition cannot run as asked (a missing driver, a bad mode, a device failure)."""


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


def as_scene(scene: Scene | str | Path) -> Scene:
    return scene if isinstance(scene, Scene) else load_scene(scene)


def default_path(scene: Scene) -> PathConfig:
    """`configs/paths/<scene name>.toml` when it exists, else 10 m straight from the station."""
    candidate = CONFIG_DIR / "paths" / f"{scene.name}.toml"
    if candidate.exists():
        return load_path(candidate)
    st = scene.station
    return PathConfig(name=f"{scene.name}-straight", start=(st.x, st.y), heading_deg=st.heading_deg)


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
        raise ValueError(msg)
    fan = math.radians(lms.field_of_view_deg)
    overlap = math.radians(overlap_deg)
    if not 0.0 <= overlap < fan:
        msg = f"survey: overlap_deg must be in [0, {lms.field_of_view_deg}), got {overlap_deg!r}"
        raise ValueError(msg)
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
        raise ValueError(msg)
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


# -- running an acquisition --------------------------------------------------------------------


def _device_values(ranges: np.ndarray, codes: np.ndarray, scale: float) -> np.ndarray:
    """The raw LMS values of a range image: value = rint(r · scale) where valid, else the code."""
    with np.errstate(invalid="ignore"):
        values = np.where(np.isfinite(ranges), np.rint(ranges * scale), codes)
    return values.astype(np.uint16)


class Acquisition:
    """One survey or drive: scene, turret, robot, the simulated LMS source and the scans.

    Build with `Acquisition.survey(...)` or `Acquisition.drive(...)`; then `run(via=...)`
    returns the whole `ScanBlock` and `stream(via=...)` yields labelled blocks as they come.
    The truth the LMS protocol does not carry (labels, true ranges, true poses) is attached
    or kept here (`true_ranges`, `true_poses`).
    """

    def __init__(
        self,
        scene: Scene,
        *,
        kind: str,
        turret: Turret,
        robot: Robot,
        robot_config: RobotConfig,
        duration: float,
        seed: int,
        model: BeamModel,
        plan: SurveyPlan | None = None,
        path: PathConfig | None = None,
        nthreads: int = 0,
        truth_fields: tuple[str, ...] = ("true_range",),
    ) -> None:
        self.scene = scene
        self.kind = kind
        self.turret = turret
        self.robot = robot
        self.robot_config = robot_config
        self.mount: Mount = robot_config.mount.to_mount()
        lms = robot_config.lms
        self.layout: BeamLayout = beam_layout(
            float(lms.field_of_view_deg), float(lms.resolution_deg), lms.scan_rate_hz
        )
        # the device's units are the beam model's: the robot's lms.units unless overridden
        self.model = model
        self.duration = float(duration)
        self.n_scans = max(1, math.ceil(self.duration / self.layout.scan_period - 1e-9))
        self.seed = int(seed)
        self.plan = plan
        self.path = path
        self.source = SimSource(
            scene,
            model=model,
            mount=self.mount,
            turret=turret,
            robot=robot,
            seed=seed,
            rotation_hz=lms.scan_rate_hz,
            nthreads=nthreads,
        )
        self.truth_fields = tuple(truth_fields)
        self._truth: dict[str, list[np.ndarray]] = {f: [] for f in self.truth_fields}

    # -- constructors --------------------------------------------------------------------------
    @classmethod
    def survey(
        cls,
        scene: Scene | str | Path,
        plan: SurveyPlan | SurveyPlanConfig | None = None,
        *,
        robot: RobotConfig | None = None,
        seed: int = 0,
        model: BeamModel | dict | None = None,
        seconds: float | None = None,
        nthreads: int = 0,
        truth_fields: tuple[str, ...] = ("true_range",),
    ) -> Acquisition:
        """A survey from the scene's station: the robot stands still, the turret sweeps."""
        scene = as_scene(scene)
        robot = robot or MORCS1
        if not isinstance(plan, SurveyPlan):
            plan = plan_from_config(plan, robot)
        turret = VirtualTurret(robot.turret)
        plan.program(turret)
        st = scene.station
        bot = Robot.stationary(scene, x=st.x, y=st.y, heading=math.radians(st.heading_deg))
        return cls(
            scene,
            kind="survey",
            turret=turret,
            robot=bot,
            robot_config=robot,
            duration=plan.duration if seconds is None else seconds,
            seed=seed,
            model=_model(scene, model, robot),
            plan=plan,
            nthreads=nthreads,
            truth_fields=truth_fields,
        )

    @classmethod
    def drive(
        cls,
        scene: Scene | str | Path,
        path: PathConfig | str | Path | None = None,
        *,
        speed: float | None = None,
        seconds: float | None = None,
        tilt_deg: float | None = None,
        robot: RobotConfig | None = None,
        seed: int = 0,
        model: BeamModel | dict | None = None,
        nthreads: int = 0,
        truth_fields: tuple[str, ...] = ("true_range",),
    ) -> Acquisition:
        """A drive along `path` (default: the scene's) at `speed` (m/s; the paper: 0.20–0.35)
        with the turret fixed at `tilt_deg` (default the path's, −45°)."""
        scene = as_scene(scene)
        robot = robot or MORCS1
        if path is None:
            path = default_path(scene)
        elif not isinstance(path, PathConfig):
            path = load_path(path)
        bot = Robot(path, scene, speed=speed, seed=seed)
        if not PAPER_SPEEDS[0] <= bot.speed <= PAPER_SPEEDS[1]:
            log.warning("drive speed %.2f m/s is outside the paper's 0.20-0.35 m/s", bot.speed)
        tilt = math.radians(path.tilt_deg if tilt_deg is None else tilt_deg)
        turret = VirtualTurret(robot.turret, pan=math.radians(path.pan_deg), tilt=tilt)
        duration = bot.duration if seconds is None else float(seconds)
        if duration <= 0:
            msg = f"drive: nothing to do (duration {duration!r} s)"
            raise ValueError(msg)
        return cls(
            scene,
            kind="drive",
            turret=turret,
            robot=bot,
            robot_config=robot,
            duration=duration,
            seed=seed,
            model=_model(scene, model, robot),
            path=path,
            nthreads=nthreads,
            truth_fields=truth_fields,
        )

    # -- streams -------------------------------------------------------------------------------
    @contextlib.contextmanager
    def stream(
        self, via: str = "inprocess", *, scans_per_block: int = 1
    ) -> Iterator[Iterator[ScanBlock]]:
        """A context yielding an iterator of labelled, posed ScanBlocks of `scans_per_block`."""
        if scans_per_block < 1:
            msg = f"scans_per_block must be >= 1, got {scans_per_block!r}"
            raise ValueError(msg)
        for parts in self._truth.values():
            parts.clear()
        if via == "inprocess":
            yield self._rechunk(
                self._attach_all(self._inprocess_blocks(), sim=True), scans_per_block
            )
        elif via == "pty":
            with self._pty_blocks() as raw:
                # the client's one-scan blocks are joined first: poses and truth per block
                yield self._attach_all(self._rechunk(raw, scans_per_block), sim=True)
        elif "://" in via:
            from drivers.sources import open_source

            with open_source(via) as raw:
                yield self._rechunk(
                    self._attach_all(self._until_done(raw, rebase=True), sim=False),
                    scans_per_block,
                )
        else:
            msg = f"via must be 'inprocess', 'pty' or a device URL (lms://...), got {via!r}"
            raise AcquisitionError(msg)

    def run(
        self,
        via: str = "inprocess",
        *,
        on_block: Callable[[ScanBlock], Any] | None = None,
        progress: Callable[[int], Any] | None = None,
        scans_per_block: int = 8,
    ) -> ScanBlock:
        """Acquire everything; `on_block(block)` sees each block as it arrives (live consumers),
        `progress(n)` is told how many scans were added. Returns all scans as one block."""
        blocks = []
        with self.stream(via, scans_per_block=scans_per_block) as it:
            for blk in it:
                blocks.append(blk)
                if on_block is not None:
                    on_block(blk)
                if progress is not None:
                    progress(blk.n_scans)
        return ScanBlock.concat(blocks)

    @staticmethod
    def _rechunk(blocks: Iterator[ScanBlock], size: int) -> Iterator[ScanBlock]:
        pending: list[ScanBlock] = []
        count = 0
        for blk in blocks:
            pending.append(blk)
            count += blk.n_scans
            while count >= size:
                joined = ScanBlock.concat(pending) if len(pending) > 1 else pending[0]
                yield joined.scans(slice(0, size))
                rest = joined.scans(slice(size, None))
                pending = [rest] if rest.n_scans else []
                count = rest.n_scans
        if count:
            yield ScanBlock.concat(pending) if len(pending) > 1 else pending[0]

    def _until_done(self, raw: Iterator[ScanBlock], *, rebase: bool) -> Iterator[ScanBlock]:
        """The device's scans up to the end of the run (device clock t; `rebase`: counted from
        the first scan received, for a real LMS whose counter started long ago)."""
        t_end = (self.n_scans - 0.5) * self.layout.scan_period
        t_first = None
        for blk in raw:
            if rebase:
                if t_first is None:
                    t_first = float(blk.t[0])
                blk = blk.replace(t=blk.t - t_first)
            keep = int(np.searchsorted(blk.t, t_end, side="right"))
            if keep:
                yield blk.scans(slice(0, keep)) if keep < blk.n_scans else blk
            if keep < blk.n_scans:
                break

    def _inprocess_blocks(self, chunk: int = 64) -> Iterator[ScanBlock]:
        """What the client would decode from the virtual device, computed in-process: the same
        `measure` calls (turn k at k / rotation_hz, each turn's beams in device order)."""
        lay = self.layout
        order = np.argsort(lay.turn, kind="stable")  # turn 0's beams, then turn 1's, ...
        scale = self.model.scale
        for i0 in range(0, self.n_scans, chunk):
            i1 = min(self.n_scans, i0 + chunk)
            t = np.arange(i0, i1) * lay.scan_period
            times = (t[:, None] + lay.beam_time[order][None, :]).ravel()
            angles = np.tile(lay.angles[order], i1 - i0)
            meas = self.source.measure(times, angles)
            ranges = np.empty((i1 - i0, lay.n_beams))
            codes = np.empty((i1 - i0, lay.n_beams), np.uint16)
            ranges[:, order] = meas.ranges.reshape(i1 - i0, -1)
            codes[:, order] = meas.codes.reshape(i1 - i0, -1)
            yield ScanBlock(
                t=t,
                ranges=ranges,
                angles=lay.angles,
                pan=np.zeros(i1 - i0),
                tilt=np.zeros(i1 - i0),
                beam_time=lay.beam_time,
                codes=_device_values(ranges, codes, scale),
                meta={},
            )

    @contextlib.contextmanager
    def _pty_blocks(self) -> Iterator[Iterator[ScanBlock]]:
        """The virtual LMS291 (unpaced) serving this run's `SimSource` on a pseudo-terminal, read
        by the real client: the bytes a real LMS291 would send, through the real decoder."""
        try:
            from drivers.lms2xx.client import LMS2xx
            from drivers.lms2xx.virtual import VirtualLMS291
        except ImportError as err:
            msg = (
                "via='pty' needs the virtual LMS291 and the LMS2xx client "
                f"(drivers.lms2xx.virtual, drivers.lms2xx.client): {err}; use via='inprocess'"
            )
            raise AcquisitionError(msg) from err
        lms = self.robot_config.lms
        variant = (lms.field_of_view_deg, lms.resolution_deg)
        with VirtualLMS291(source=self.source, paced=False, variant=variant, seed=self.seed) as dev:
            path = dev.serve_pty()
            client = LMS2xx(
                path,
                baud=lms.baud,
                fov_deg=lms.field_of_view_deg,
                res_deg=lms.resolution_deg,
                units=self.model.units,
                scan_index_origin=0,  # the virtual device counts from its first continuous scan
            )
            with client:
                yield self._until_done(client.stream(clock="device"), rebase=False)

    def _attach_all(self, blocks: Iterator[ScanBlock], *, sim: bool) -> Iterator[ScanBlock]:
        for blk in blocks:
            yield self._attach(blk, sim=sim)

    def _attach(self, blk: ScanBlock, *, sim: bool) -> ScanBlock:
        """Turret encoder angles and robot pose at scan time; labels from the simulator."""
        pan, tilt = self.turret.encoder_at(blk.t)
        pose = self.robot.odometry_pose(blk.t)
        labels = None
        if sim:
            beam_time = blk.beam_time if blk.beam_time is not None else self.layout.beam_time
            truth = self.source.truth(blk.t, beam_time, blk.angles, ("labels", *self.truth_fields))
            labels = truth["labels"]
            for name in self.truth_fields:
                self._truth[name].append(truth[name])
            self.source.forget_before(float(blk.t[0]))
        meta = {
            **blk.meta,
            "sensor": "SICK LMS291 (simulated)" if sim else blk.meta.get("sensor", "SICK LMS2xx"),
            "units": self.model.units,
            "scene": self.scene.name,
            "mode": self.kind,
            "seed": self.seed,
        }
        return blk.replace(pan=pan, tilt=tilt, pose=pose, labels=labels, meta=meta)

    # -- truth ---------------------------------------------------------------------------------
    def truth(self, name: str = "true_range") -> np.ndarray:
        """(n_scans, n_beams) — a kept diagnostic of the scans streamed so far (`truth_fields`,
        see `drivers.sim.source.TurnTruth`): true_range (noise-free centre-ray range, NaN for
        no surface), object_id, fg, bg, fg_object, bg_object, sigma."""
        if name not in self._truth:
            msg = f"truth field {name!r} was not kept (truth_fields={self.truth_fields!r})"
            raise KeyError(msg)
        parts = self._truth[name]
        return np.concatenate(parts) if parts else np.empty((0, self.layout.n_beams))

    @property
    def true_ranges(self) -> np.ndarray:
        """(n_scans, n_beams) float64 — noise-free centre-ray ranges of the scans streamed so far."""
        return self.truth("true_range")

    def true_poses(self, t: np.ndarray) -> np.ndarray:
        """(n, 6) — the true robot pose at times t (the block carries the odometry pose)."""
        return self.robot.true_pose(np.asarray(t, dtype=np.float64))

    def describe(self) -> str:
        if self.kind == "survey" and self.plan is not None:
            return self.plan.describe()
        return (
            f"drive: {self.robot.length:.1f} m at {self.robot.speed:.2f} m/s, tilt "
            f"{math.degrees(float(self.turret.encoder_at(0.0)[1])):.1f} deg, {self.duration:.1f} s: "
            f"{self.n_scans} scans x {self.layout.n_beams} beams = {self.n_scans * self.layout.n_beams:,} readings"
        )

    def config_dict(self) -> dict[str, Any]:
        """The run's configuration as plain data (manifests)."""
        out: dict[str, Any] = {
            "kind": self.kind,
            "scene": self.scene.to_dict(),
            "beam_model": dict(self.model.__dict__),
            "duration_s": self.duration,
            "n_scans": self.n_scans,
        }
        if self.plan is not None:
            out["plan"] = {
                "pan_stops_deg": [math.degrees(p) for p in self.plan.pan_stops],
                "tilt_range_deg": [math.degrees(t) for t in self.plan.tilt_range],
                "tilt_rate_deg_s": math.degrees(self.plan.tilt_rate),
                "pan_rate_deg_s": math.degrees(self.plan.pan_rate),
                "duration_s": self.plan.duration,
            }
        if self.path is not None:
            out["path"] = {
                **self.path.__dict__,
                "odometry": dict(self.path.odometry.__dict__),
                "speed_m_s": self.robot.speed,
            }
        return out


def _model(scene: Scene, model: BeamModel | dict | None, robot: RobotConfig) -> BeamModel:
    if isinstance(model, BeamModel):
        return model
    return beam_model_for(scene, model, defaults={"units": robot.lms.units})


# -- the functions of the issue ----------------------------------------------------------------


def survey(
    scene: Scene | str | Path,
    plan: SurveyPlan | SurveyPlanConfig | None = None,
    *,
    via: str = "inprocess",
    seed: int = 0,
    robot: RobotConfig | None = None,
    model: BeamModel | dict | None = None,
    on_block: Callable[[ScanBlock], Any] | None = None,
) -> ScanBlock:
    """Run a survey (see `Acquisition.survey`); the full 3D cloud is
    `workbench.cloud.block_to_cloud(block, mount)`."""
    acq = Acquisition.survey(scene, plan, robot=robot, seed=seed, model=model)
    return acq.run(via, on_block=on_block)


def drive(
    scene: Scene | str | Path,
    path: PathConfig | str | Path | None = None,
    *,
    speed: float | None = None,
    seconds: float | None = None,
    tilt_deg: float | None = None,
    via: str = "inprocess",
    seed: int = 0,
    robot: RobotConfig | None = None,
    model: BeamModel | dict | None = None,
    on_block: Callable[[ScanBlock], Any] | None = None,
) -> ScanBlock:
    """Run a drive (see `Acquisition.drive`); `on_block` receives each block as it arrives."""
    acq = Acquisition.drive(
        scene,
        path,
        speed=speed,
        seconds=seconds,
        tilt_deg=tilt_deg,
        robot=robot,
        seed=seed,
        model=model,
    )
    return acq.run(via, on_block=on_block)


def observed_ground_truth(
    scene: Scene,
    block: ScanBlock,
    mount: Mount,
    *,
    cell: float = 0.03,
    margin: float = 0.30,
    max_cells: int = 30_000_000,
) -> dict[str, Any]:
    """The scene's truth on a `cell` grid covering the area the scans observed.

    The grid is the bounding box of the valid-labelled world points (all finite ones without
    labels), padded by `margin`, clipped to the scene and snapped to multiples of `cell`.
    Returns arrays for `ground_truth.npz`: heights (n_x, n_y) float32 m (NaN outside),
    obstacle int8 (+1 / -1 / 0), object_ids int32, origin (2,), cell, min_height, and
    `objects` (a JSON string: the object list with heights).
    """
    import json

    pts = scan_to_world(block, mount)
    ok = np.isfinite(block.ranges)
    if block.labels is not None:
        ok &= block.labels == Label.VALID
    xy = pts[ok][:, :2]
    x0, x1, y0, y1 = scene.extent
    if xy.size:
        lo = np.maximum(xy.min(axis=0) - margin, (x0, y0))
        hi = np.minimum(xy.max(axis=0) + margin, (x1, y1))
    else:
        lo, hi = np.array([x0, y0]), np.array([x1, y1])
    origin = np.floor(lo / cell) * cell
    shape = np.maximum(np.ceil((hi - origin) / cell).astype(int), 1)
    if shape[0] * shape[1] > max_cells:
        msg = f"ground truth grid of {shape[0]} x {shape[1]} cells exceeds {max_cells}; use a larger cell"
        raise AcquisitionError(msg)
    gt = scene.ground_truth(origin, cell, (int(shape[0]), int(shape[1])))
    return {
        "heights": gt.heights.astype(np.float32),
        "obstacle": gt.obstacle,
        "object_ids": gt.object_ids,
        "origin": origin.astype(np.float64),
        "cell": np.float64(cell),
        "min_height": np.float64(scene.config.obstacle_min_height_m),
        "objects": np.array(json.dumps(scene.objects_truth())),
    }
