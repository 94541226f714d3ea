"""The simulated robot: a path in time, its pose on the ground, and noisy odometry.

The robot follows waypoints (or a straight run at a speed and heading) at constant speed,
turning on the spot between legs. Pitch and roll come from the ground under its four wheels;
the pose is (x, y, z, heading, pitch, roll) as eq. (5)–(6) take it (roll as the inclinometer
reads it, φ; the geometry applies φ' = arcsin(sin φ / cos α)). Odometry integrates noisy wheel
distances along a gyro heading with a bias, and adds inclinometer noise.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Literal

import numpy as np

from workbench.errors import InputError
from workbench.schema import ConfigValueError, load_config, spec

__all__ = ["OdometryConfig", "PathConfig", "Robot", "load_path"]


@dataclass(frozen=True)
class OdometryConfig:
    """The odometry noise model (`model = "none"` makes odometry exact)."""

    model: Literal["none", "gaussian"] = "gaussian"
    #: per-run scale error of the wheel odometer (std, fraction of the distance)
    scale_sigma: float = field(default=0.005, metadata=spec(lo=0.0, hi=0.5))
    #: white noise on the distance, metres per sqrt(metre) travelled
    distance_noise_m: float = field(default=0.002, metadata=spec(lo=0.0, hi=1.0))
    #: per-run gyro bias (std), degrees per hour (fibre-optic gyro: a few deg/h)
    gyro_bias_deg_h: float = field(default=5.0, metadata=spec(lo=0.0, hi=10000.0))
    #: white noise on each heading reading, degrees
    gyro_noise_deg: float = field(default=0.01, metadata=spec(lo=0.0, hi=10.0))
    #: white noise on pitch and roll readings, degrees
    inclinometer_noise_deg: float = field(default=0.05, metadata=spec(lo=0.0, hi=10.0))
    rate_hz: float = field(default=100.0, metadata=spec(lo=1.0, hi=10000.0))


@dataclass(frozen=True)
class PathConfig:
    """A drive: waypoints, or `start` + `heading_deg` + `distance_m` (metres, degrees)."""

    name: str = ""
    speed_m_s: float = field(default=0.30, metadata=spec(lo=0.0, hi=1.5, lo_open=True))
    waypoints: tuple[tuple[float, float], ...] = ()
    start: tuple[float, float] = (0.0, 0.0)
    heading_deg: float = field(default=0.0, metadata=spec(lo=-360.0, hi=360.0))
    distance_m: float = field(default=10.0, metadata=spec(lo=0.0, hi=100000.0))
    turn_rate_deg_s: float = field(default=30.0, metadata=spec(lo=0.0, hi=360.0, lo_open=True))
    #: turret pose while driving (the paper: tilt -45 deg, looking at the ground)
    tilt_deg: float = field(default=-45.0, metadata=spec(lo=-90.0, hi=90.0))
    pan_deg: float = field(default=0.0, metadata=spec(lo=-180.0, hi=180.0))
    wheelbase_m: float = field(default=0.50, metadata=spec(lo=0.0, hi=10.0, lo_open=True))
    track_m: float = field(default=0.40, metadata=spec(lo=0.0, hi=10.0, lo_open=True))
    odometry: OdometryConfig = OdometryConfig()

    def __post_init__(self) -> None:
        if len(self.waypoints) == 1:
            raise ConfigValueError(
                "waypoints", "needs at least 2 points (or none: use start, heading_deg, distance_m)"
            )
        for a, b in zip(self.waypoints, self.waypoints[1:], strict=False):
            if math.dist(a, b) <= 0:
                raise ConfigValueError(
                    "waypoints", f"consecutive waypoints must differ, got {list(a)!r} twice"
                )


def load_path(path: str | Path) -> PathConfig:
    """Read a drive path TOML (`configs/paths/*.toml`)."""
    return load_config(path, PathConfig)


def _wrap(a: np.ndarray | float) -> np.ndarray | float:
    return (np.asarray(a) + math.pi) % (2 * math.pi) - math.pi


class Robot:
    """A robot moving along a path on a scene's ground.

    Parameters
    ----------
    path : PathConfig
    scene : drivers.sim.scene.Scene or None (None: flat ground at z = 0).
    speed : overrides `path.speed_m_s` (m/s).
    seed : seeds the odometry noise.
    """

    def __init__(
        self, path: PathConfig, scene=None, *, speed: float | None = None, seed: int = 0
    ) -> None:
        self.path = path
        self.scene = scene
        self.speed = float(speed if speed is not None else path.speed_m_s)
        if not (0 < self.speed <= 1.5):
            msg = f"robot speed must be in (0, 1.5] m/s, got {self.speed!r}"
            raise InputError(msg)
        self.seed = seed
        self._build_timeline()
        self._build_grid()

    @classmethod
    def stationary(
        cls, scene=None, *, x: float = 0.0, y: float = 0.0, heading: float = 0.0
    ) -> Robot:
        """A robot standing still at (x, y) with `heading` (rad): the survey pose, known exactly."""
        cfg = PathConfig(
            start=(x, y),
            heading_deg=math.degrees(heading),
            distance_m=0.0,
            odometry=OdometryConfig(model="none"),
        )
        return cls(cfg, scene)

    # -- the path in time ----------------------------------------------------------------------
    def _build_timeline(self) -> None:
        p = self.path
        if p.waypoints:
            pts = np.asarray(p.waypoints, dtype=np.float64)
        else:
            th = math.radians(p.heading_deg)
            a = np.asarray(p.start, dtype=np.float64)
            pts = np.array([a, a + p.distance_m * np.array([math.cos(th), math.sin(th)])])
        legs = np.diff(pts, axis=0)
        lengths = np.linalg.norm(legs, axis=1)
        headings = np.where(
            lengths > 0, np.arctan2(legs[:, 1], legs[:, 0]), math.radians(p.heading_deg)
        )
        omega = math.radians(p.turn_rate_deg_s)
        # segments: (t0, duration, x0, y0, heading0, dheading, length, s0)
        segs = []
        t, s = 0.0, 0.0
        heading = float(headings[0])
        for k, (pt, length, h) in enumerate(zip(pts[:-1], lengths, headings, strict=True)):
            if k > 0:
                turn = float(_wrap(h - heading))
                if abs(turn) > 1e-12:
                    dur = abs(turn) / omega
                    segs.append((t, dur, pt[0], pt[1], heading, turn, 0.0, s))
                    t += dur
                heading += turn
            dur = length / self.speed
            segs.append((t, dur, pt[0], pt[1], heading, 0.0, length, s))
            t += dur
            s += length
        self._segs = np.array(segs, dtype=np.float64).reshape(-1, 8)
        self.duration = t
        self.length = s

    def _planar(self, t: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """True (x, y, heading (unwrapped), arc length s) at times t."""
        t = np.asarray(t, dtype=np.float64)
        seg = self._segs
        i = np.clip(np.searchsorted(seg[:, 0], t, side="right") - 1, 0, len(seg) - 1)
        t0, dur, x0, y0, h0, dh, length, s0 = (seg[i, c] for c in range(8))
        with np.errstate(invalid="ignore", divide="ignore"):
            f = np.where(dur > 0, np.clip((t - t0) / dur, 0.0, 1.0), 1.0)
        heading = h0 + f * dh
        dist = f * length
        x = x0 + dist * np.cos(h0)
        y = y0 + dist * np.sin(h0)
        return x, y, heading, s0 + dist

    # -- pose on the ground --------------------------------------------------------------------
    def _attitude(
        self, x: np.ndarray, y: np.ndarray, heading: np.ndarray
    ) -> tuple[np.ndarray, ...]:
        """(z, pitch, roll) from the ground under the four wheels (plane fit)."""
        if self.scene is None:
            zero = np.zeros_like(x)
            return zero, zero, zero
        half_l, half_w = self.path.wheelbase_m / 2, self.path.track_m / 2
        c, s = np.cos(heading), np.sin(heading)
        wheel = {}
        for name, u, v in (
            ("fl", half_l, half_w),
            ("fr", half_l, -half_w),
            ("rl", -half_l, half_w),
            ("rr", -half_l, -half_w),
        ):
            wx = x + u * c - v * s
            wy = y + u * s + v * c
            h = self.scene.height_at(wx, wy)
            wheel[name] = np.where(np.isfinite(h), h, self.scene.ground_level(wx, wy))
        b = ((wheel["fl"] + wheel["fr"]) - (wheel["rl"] + wheel["rr"])) / (4 * half_l)
        cc = ((wheel["fl"] + wheel["rl"]) - (wheel["fr"] + wheel["rr"])) / (4 * half_w)
        z = (wheel["fl"] + wheel["fr"] + wheel["rl"] + wheel["rr"]) / 4
        t_u = np.stack([c, s, b], axis=-1)
        t_v = np.stack([-s, c, cc], axis=-1)
        z_axis = np.cross(t_u, t_v)
        z_axis /= np.linalg.norm(z_axis, axis=-1, keepdims=True)
        x_axis = t_u / np.linalg.norm(t_u, axis=-1, keepdims=True)
        y_axis = np.cross(z_axis, x_axis)
        pitch = np.arcsin(np.clip(x_axis[..., 2], -1, 1))
        roll = np.arcsin(np.clip(y_axis[..., 2], -1, 1))
        return z, pitch, roll

    def _build_grid(self) -> None:
        odo = self.path.odometry
        n = max(2, math.ceil(self.duration * odo.rate_hz) + 2)
        tg = np.arange(n) / odo.rate_hz
        x, y, heading, s = self._planar(tg)
        z, pitch, roll = self._attitude(x, y, heading)
        self._tg = tg
        self._true = np.stack([x, y, z, heading, pitch, roll], axis=1)
        if odo.model == "none":
            self._odo = self._true.copy()
            return
        rng = np.random.default_rng([self.seed, 0x0D0])
        scale = 1.0 + rng.normal(0.0, odo.scale_sigma)
        ds = np.diff(s, prepend=s[0])
        ds_meas = ds * scale + odo.distance_noise_m * np.sqrt(ds) * rng.standard_normal(n)
        bias = math.radians(rng.normal(0.0, odo.gyro_bias_deg_h) / 3600.0)
        head_meas = heading + bias * tg + math.radians(odo.gyro_noise_deg) * rng.standard_normal(n)
        incl = math.radians(odo.inclinometer_noise_deg)
        pitch_meas = pitch + incl * rng.standard_normal(n)
        roll_meas = roll + incl * rng.standard_normal(n)
        mid = np.concatenate([[head_meas[0]], 0.5 * (head_meas[1:] + head_meas[:-1])])
        x_meas = x[0] + np.cumsum(ds_meas * np.cos(mid) * np.cos(pitch_meas))
        y_meas = y[0] + np.cumsum(ds_meas * np.sin(mid) * np.cos(pitch_meas))
        z_meas = z[0] + np.cumsum(ds_meas * np.sin(pitch_meas))
        self._odo = np.stack([x_meas, y_meas, z_meas, head_meas, pitch_meas, roll_meas], axis=1)

    def _interp(self, table: np.ndarray, t: np.ndarray | float) -> np.ndarray:
        t = np.asarray(t, dtype=np.float64)
        flat = np.clip(t.ravel(), self._tg[0], self._tg[-1])
        out = np.stack([np.interp(flat, self._tg, table[:, c]) for c in range(6)], axis=-1)
        return out.reshape(*t.shape, 6)

    def true_pose(self, t: np.ndarray | float) -> np.ndarray:
        """(..., 6) float64 — the true pose at times t: x, y, z (m), heading, pitch, roll (rad).
        Before 0 and after the end of the path the robot stands still."""
        t = np.asarray(t, dtype=np.float64)
        x, y, heading, _ = self._planar(t)
        pose = self._interp(self._true, t)
        pose[..., 0], pose[..., 1], pose[..., 3] = x, y, heading
        return pose

    def odometry_pose(self, t: np.ndarray | float) -> np.ndarray:
        """(..., 6) float64 — the pose the robot believes (odometry + gyro + inclinometers)."""
        if self.path.odometry.model == "none":
            return self.true_pose(t)
        return self._interp(self._odo, t)

    def speed_at(self, t: np.ndarray | float) -> np.ndarray:
        """Forward speed (m/s) at times t: the path speed while driving, 0 when turning/stopped."""
        t = np.asarray(t, dtype=np.float64)
        seg = self._segs
        i = np.clip(np.searchsorted(seg[:, 0], t, side="right") - 1, 0, len(seg) - 1)
        driving = (seg[i, 6] > 0) & (t >= 0) & (t < self.duration)
        return np.where(driving, self.speed, 0.0)
