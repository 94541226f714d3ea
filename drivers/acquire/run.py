"""Acquisition runs: turret surveys and ground-looking drives, delivering `ScanBlock`s.

`survey` (robot still; tilt sweeps at pan stops covering a field of view within the turret's
limits and caps → one full 3D cloud) and `drive` (robot moving at 0.20–0.35 m/s with the tilt at
−45° → an accumulated world cloud), PAPER §1 and §7. `Acquisition` builds the scene, turret,
robot and `SimSource`, takes the scans from `drivers.acquire.wiring` (in-process, on a
pseudo-terminal, or a device URL) and attaches per-beam times, turret encoder angles, robot poses
and the simulator's labels to every scan; it keeps the truth the protocol does not carry.
"""

from __future__ import annotations

import contextlib
import logging
import math
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any

import numpy as np

from drivers.acquire import wiring
from drivers.acquire.errors import AcquisitionError
from drivers.acquire.plan import SurveyPlan, SurveyPlanConfig, plan_from_config
from drivers.lms2xx.timing import BeamLayout, beam_layout
from drivers.robot_config import MORCS1, RobotConfig
from drivers.sim.beam import BeamModel
from drivers.sim.robot import PathConfig, Robot, load_path
from drivers.sim.scene import Scene, load_scene
from drivers.sim.simulated import SimSource, beam_model_for
from drivers.turret import Turret, VirtualTurret
from workbench.errors import InputError
from workbench.geometry import Mount
from workbench.resources import CONFIG_DIR
from workbench.scan import ScanBlock

__all__ = ["PAPER_SPEEDS", "VIA_SIM", "Acquisition", "as_scene", "default_path", "drive", "survey"]

log = logging.getLogger(__name__)

#: drive speeds of the paper's experiment (PAPER §7), m/s
PAPER_SPEEDS = (0.20, 0.35)
VIA_SIM = ("inprocess", "pty")


def as_scene(scene: Scene | str | Path) -> Scene:
    return scene if isinstance(scene, Scene) else load_scene(scene)


def default_path(scene: Scene) -> PathConfig:
    """`configs/paths/<scene name>.toml` when it exists, else 10 m straight from the station."""
    candidate = CONFIG_DIR / "paths" / f"{scene.name}.toml"
    if candidate.exists():
        return load_path(candidate)
    st = scene.station
    return PathConfig(name=f"{scene.name}-straight", start=(st.x, st.y), heading_deg=st.heading_deg)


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
            raise InputError(msg)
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
            raise InputError(msg)
        for parts in self._truth.values():
            parts.clear()
        if via == "inprocess":
            raw = wiring.inprocess_blocks(self.source, self.layout, self.n_scans, self.model.scale)
            yield wiring.rechunk(self._attach_all(raw, sim=True), scans_per_block)
        elif via == "pty":
            lms, units = self.robot_config.lms, self.model.units
            with wiring.pty_blocks(
                self.source, lms, units=units, seed=self.seed, t_end=self.t_end
            ) as raw:
                # the client's one-scan blocks are joined first: poses and truth per block
                yield self._attach_all(wiring.rechunk(raw, scans_per_block), sim=True)
        elif "://" in via:
            with _open_device(via) as raw:
                cut = wiring.until_done(raw, self.t_end, rebase=True)
                yield wiring.rechunk(self._attach_all(cut, sim=False), scans_per_block)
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

    @property
    def t_end(self) -> float:
        """The device time of the run's end: half a scan period after its last scan."""
        return (self.n_scans - 0.5) * self.layout.scan_period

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
        see `drivers.sim.simulated.TurnTruth`): true_range (noise-free centre-ray range, NaN for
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


def _open_device(url: str) -> Any:
    """The device behind `url` (``lms://`` or ``lms+socket://``): a drive or survey through a
    real port. Only device schemes: a ``sim://`` source runs an acquisition itself."""
    from drivers.urlhandler import split_url

    scheme, target, query = split_url(url)
    if scheme == "lms":
        from drivers.urlhandler import lms as handler
    elif scheme == "lms+socket":
        from drivers.urlhandler import lms_socket as handler
    else:
        msg = f"via {url!r}: an acquisition runs through a device (lms://, lms+socket://)"
        raise AcquisitionError(msg)
    return handler.open_url(target, query)
