"""From range readings to robot and world points: the paper's eq. (1)–(6), vectorised.

Conventions (DESIGN.md §2): beam angle λ = 0 straight ahead, positive to the left; pan positive
counter-clockwise seen from above; **tilt negative looks down**, and eq. (2)–(3) are applied with
γp = −tilt. Robot pose (x, y, z, heading θ, pitch α nose-up positive, roll φ). NaN ranges give
NaN points. Pure numpy: no files, no devices.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.errors import InputError
from workbench.scan import ScanBlock

__all__ = [
    "Mount",
    "apply_pose",
    "corrected_roll",
    "ground_ranges",
    "height_error",
    "interpolate_at",
    "pose_matrix",
    "robot_to_world",
    "scan_to_robot",
    "scan_to_world",
    "tilt_to_robot_matrix",
]


@dataclass(frozen=True)
class Mount:
    """Where the scanner sits on the robot (PAPER §2, metres).

    d0 : height of the turret's tilt axis O1 above the robot frame Or (not in the paper).
    d1 : offset of the scan centre O2 from O1 along z1 (paper: 0.025 m).
    d2 : offset of O2 from O1 along x1 (paper: 0.075 m).
    """

    d0: float = 0.80
    d1: float = 0.025
    d2: float = 0.075


def scan_to_robot(
    ranges: np.ndarray,
    angles: np.ndarray,
    pan: np.ndarray | float,
    tilt: np.ndarray | float,
    mount: Mount,
) -> np.ndarray:
    """Eq. (1)–(3): readings in the scan plane to points in the robot frame.

    Parameters
    ----------
    ranges : (n_scans, n_beams) float — metres; NaN where no echo.
    angles : (n_beams,) float — beam angle λ in radians.
    pan, tilt : (n_scans,) or (n_scans, n_beams) float — radians (per beam for a moving turret);
        tilt < 0 looks down.
    mount : Mount

    Returns
    -------
    (n_scans, n_beams, 3) float64 — metres in Or (x forward, y left, z up); NaN for NaN ranges.
    """
    rho = np.asarray(ranges, dtype=np.float64)
    if rho.ndim != 2:
        msg = f"scan_to_robot: ranges must be (n_scans, n_beams), got shape {rho.shape}"
        raise InputError(msg)
    lam = np.asarray(angles, dtype=np.float64)
    if lam.shape != (rho.shape[1],):
        msg = f"scan_to_robot: angles must be ({rho.shape[1]},), got shape {lam.shape}"
        raise InputError(msg)
    gh = _per_reading("pan", pan, rho.shape)
    gp = -_per_reading("tilt", tilt, rho.shape)  # the paper's γp is positive looking down
    cl, sl = np.cos(lam)[None, :], np.sin(lam)[None, :]
    cp, sp = np.cos(gp), np.sin(gp)
    ch, sh = np.cos(gh), np.sin(gh)
    out = np.empty((*rho.shape, 3))
    # eq. (3), term by term
    out[..., 0] = rho * (cl * cp * ch - sl * sh) + mount.d2 * cp * ch + mount.d1 * sp * ch
    out[..., 1] = rho * (cl * cp * sh + sl * ch) + mount.d2 * cp * sh + mount.d1 * sp * sh
    out[..., 2] = -rho * cl * sp - mount.d2 * sp + mount.d1 * cp + mount.d0
    return out


def _per_reading(name: str, value: np.ndarray | float, shape: tuple[int, int]) -> np.ndarray:
    arr = np.asarray(value, dtype=np.float64)
    if arr.ndim == 0:
        return np.broadcast_to(arr, shape)
    if arr.shape == (shape[0],):
        return arr[:, None]
    if arr.shape == shape:
        return arr
    msg = f"{name} must be a scalar, ({shape[0]},) or {shape}, got shape {arr.shape}"
    raise InputError(msg)


def tilt_to_robot_matrix(pan: float, tilt: float, mount: Mount) -> np.ndarray:
    """Eq. (2) as a 4×4 homogeneous matrix: Trans(0,0,d0)·Rot(z,γh)·Rot(y,γp)·Trans(d2,0,d1)."""
    gp, gh = -tilt, pan

    def trans(x: float, y: float, z: float) -> np.ndarray:
        m = np.eye(4)
        m[:3, 3] = (x, y, z)
        return m

    rz = np.eye(4)
    rz[:2, :2] = [[np.cos(gh), -np.sin(gh)], [np.sin(gh), np.cos(gh)]]
    ry = np.eye(4)
    ry[0, 0], ry[0, 2], ry[2, 0], ry[2, 2] = np.cos(gp), np.sin(gp), -np.sin(gp), np.cos(gp)
    return trans(0, 0, mount.d0) @ rz @ ry @ trans(mount.d2, 0, mount.d1)


def corrected_roll(pitch: np.ndarray, roll: np.ndarray) -> np.ndarray:
    """Eq. (6): φ' = arcsin(sin φ / cos α), the inclinometer roll corrected for pitch."""
    pitch = np.asarray(pitch, dtype=np.float64)
    roll = np.asarray(roll, dtype=np.float64)
    ratio = np.sin(roll) / np.cos(pitch)
    if (np.abs(ratio) > 1 + 1e-12).any():
        i = int(np.flatnonzero(np.abs(np.ravel(ratio)) > 1 + 1e-12)[0])
        msg = (
            f"eq. (6): |sin(roll)/cos(pitch)| > 1 for pitch={np.ravel(pitch * np.ones_like(ratio))[i]!r}"
            f" rad, roll={np.ravel(roll * np.ones_like(ratio))[i]!r} rad: not a physical inclinometer pair"
        )
        raise InputError(msg)
    return np.arcsin(np.clip(ratio, -1.0, 1.0))


def _rotation(heading: np.ndarray, pitch: np.ndarray, roll: np.ndarray) -> tuple[np.ndarray, ...]:
    """Eq. (5)–(6): the nine entries (row-major) of the rotation Rot(z,θ)·Rot(y,−α)·Rot(x',φ') of
    T', with φ' = eq. (6) of the inclinometer roll. The one expansion of eq. (5): `pose_matrix`
    and `apply_pose` both take their terms from here."""
    ph = corrected_roll(pitch, roll)
    ct, st = np.cos(heading), np.sin(heading)
    ca, sa, cf, sf = np.cos(pitch), np.sin(pitch), np.cos(ph), np.sin(ph)
    return (
        ct * ca,
        -ct * sa * sf - st * cf,
        -ct * sa * cf + st * sf,
        st * ca,
        -st * sa * sf + ct * cf,
        -st * sa * cf - ct * sf,
        sa,
        ca * sf,
        ca * cf,
    )


def _check_pose(pose: np.ndarray) -> None:
    if pose.shape[-1] != 6:
        msg = f"pose must have 6 components (x, y, z, heading, pitch, roll), got shape {pose.shape}"
        raise InputError(msg)


def pose_matrix(pose: np.ndarray) -> np.ndarray:
    """Eq. (5): the robot pose (..., 6) as rotation (..., 3, 3) and translation (..., 3).

    Returns a (..., 4, 4) homogeneous matrix T' = Trans(x,y,z)·Rot(z,θ)·Rot(y,−α)·Rot(x',φ').
    """
    pose = np.asarray(pose, dtype=np.float64)
    _check_pose(pose)
    r = _rotation(pose[..., 3], pose[..., 4], pose[..., 5])
    m = np.zeros((*pose.shape[:-1], 4, 4))
    for i in range(3):
        for j in range(3):
            m[..., i, j] = r[3 * i + j]
    m[..., :3, 3] = pose[..., :3]
    m[..., 3, 3] = 1.0
    return m


def apply_pose(
    points: np.ndarray,
    x: np.ndarray | float,
    y: np.ndarray | float,
    z: np.ndarray | float,
    heading: np.ndarray | float,
    pitch: np.ndarray | float | None = None,
    roll: np.ndarray | float | None = None,
) -> np.ndarray:
    """Eq. (5)–(6) element by element: u|O = T'·u|Or, without (..., 4, 4) matrices.

    Parameters
    ----------
    points : (..., 3) float — metres in Or; NaN stays NaN.
    x, y, z, heading, pitch, roll : arrays that broadcast against ``points[..., 0]`` (a pose per
        point, per scan with a trailing axis, or scalars). pitch and roll None: a level robot;
        the terms that vanish are skipped.

    Returns
    -------
    (..., 3) float64 — metres in the world frame O. Each row is summed in one fixed order,
    (r0·px + r2·pz) + r1·py + t: the order in which numpy's einsum summed the matrix product
    that `robot_to_world` used before, so the bits did not change.
    """
    pts = np.asarray(points, dtype=np.float64)
    px, py, pz = pts[..., 0], pts[..., 1], pts[..., 2]
    if pitch is None and roll is None:
        ct, st = np.cos(heading), np.sin(heading)
        row0 = ct * px + (-st) * py + x
        row1 = st * px + ct * py + y
        row2 = pz + z
    else:
        r = _rotation(
            np.asarray(heading, dtype=np.float64),
            np.asarray(0.0 if pitch is None else pitch, dtype=np.float64),
            np.asarray(0.0 if roll is None else roll, dtype=np.float64),
        )
        row0 = r[0] * px + r[2] * pz + r[1] * py + x
        row1 = r[3] * px + r[5] * pz + r[4] * py + y
        row2 = r[6] * px + r[8] * pz + r[7] * py + z
    out = np.empty((*np.broadcast_shapes(np.shape(row0), np.shape(row1), np.shape(row2)), 3))
    out[..., 0], out[..., 1], out[..., 2] = row0, row1, row2
    return out


def robot_to_world(points: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """Eq. (5)–(6): robot-frame points to world points.

    Parameters
    ----------
    points : (..., 3) float — metres in Or; NaN stays NaN.
    pose : (6,) or any shape (..., 6) that broadcasts against `points[..., 0]`, e.g. (n_scans, 6)
        for (n_scans, n_beams, 3) points, or (n_scans, n_beams, 6) for per-beam poses.

    Returns
    -------
    Same shape as `points`, metres in the world frame O (`apply_pose` of the pose's components).
    """
    pts = np.asarray(points, dtype=np.float64)
    pose = np.asarray(pose, dtype=np.float64)
    if pts.shape[-1] != 3:
        msg = f"robot_to_world: points must be (..., 3), got shape {pts.shape}"
        raise InputError(msg)
    _check_pose(pose)
    # (n_scans, 6) poses apply to every beam of their scan
    lead = pose.shape[:-1]
    pose = pose.reshape(*lead, *(1,) * max(pts.ndim - 1 - len(lead), 0), 6)
    return apply_pose(pts, *(pose[..., c] for c in range(6)))


def interpolate_at(t: np.ndarray, values: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Piecewise-linear interpolation of `values` (n, ...) sampled at `t` (n,) at times `at`,
    extrapolating linearly from the first/last two samples (a scan's last beams come after its
    own time stamp). One sample: held constant."""
    t = np.asarray(t, dtype=np.float64)
    values = np.asarray(values, dtype=np.float64)
    at = np.asarray(at, dtype=np.float64)
    if t.size == 1:
        return np.broadcast_to(values[0], (*at.shape, *values.shape[1:])).copy()
    idx = np.clip(np.searchsorted(t, at, side="right") - 1, 0, t.size - 2)
    w = (at - t[idx]) / (t[idx + 1] - t[idx])
    w = w.reshape(w.shape + (1,) * (values.ndim - 1))
    return values[idx] * (1 - w) + values[idx + 1] * w


def _unwrap_pose(pose: np.ndarray) -> np.ndarray:
    pose = pose.copy()
    pose[:, 3] = np.unwrap(pose[:, 3])
    return pose


def scan_to_world(block: ScanBlock, mount: Mount) -> np.ndarray:
    """Every reading of `block` as a world point, deskewed per beam.

    Pan, tilt and pose are interpolated at each beam's own time t + beam_time (a moving turret
    or robot has moved between the first and the last beam of a scan).

    Returns
    -------
    (n_scans, n_beams, 3) float64 — metres in the world frame; NaN where no echo.
    """
    if block.beam_time is None or not np.any(block.beam_time):
        pan, tilt, pose = block.pan, block.tilt, block.poses()
        robot = scan_to_robot(block.ranges, block.angles, pan, tilt, mount)
        return robot_to_world(robot, pose)
    times = block.beam_times()
    pan = interpolate_at(block.t, block.pan, times)
    tilt = interpolate_at(block.t, block.tilt, times)
    robot = scan_to_robot(block.ranges, block.angles, pan, tilt, mount)
    if block.pose is None:
        return robot_to_world(robot, np.zeros(6))
    pose = interpolate_at(block.t, _unwrap_pose(block.pose), times)
    return robot_to_world(robot, pose)


def height_error(
    ranges: np.ndarray,
    angles: np.ndarray,
    tilt: np.ndarray | float,
    *,
    d_range: float,
    d_angle: float,
    d_tilt: float,
    mount: Mount,
) -> np.ndarray:
    """Eq. (4): first-order bound on the height error, Σ |∂z/∂x| · Δx (metres).

    ∂z/∂ρ = −cλ sγp, ∂z/∂λ = ρ sλ sγp, ∂z/∂γp = −(ρ cλ cγp + d2 cγp + d1 sγp), with γp = −tilt.

    Parameters
    ----------
    ranges : (n_scans, n_beams) float — metres.
    angles : (n_beams,) float — radians.
    tilt : scalar, (n_scans,) or (n_scans, n_beams) — radians, negative looks down.
    d_range : metres (Δρ); d_angle : radians (Δλ); d_tilt : radians (Δγp).

    Returns
    -------
    (n_scans, n_beams) float64 — |Δz| bound in metres; NaN where the range is NaN.
    """
    rho = np.asarray(ranges, dtype=np.float64)
    lam = np.asarray(angles, dtype=np.float64)[None, :]
    gp = -_per_reading("tilt", tilt, rho.shape)
    cl, sl, cp, sp = np.cos(lam), np.sin(lam), np.cos(gp), np.sin(gp)
    dz_drho = -cl * sp
    dz_dlam = rho * sl * sp
    dz_dgp = -(rho * cl * cp + mount.d2 * cp + mount.d1 * sp)
    return np.abs(dz_drho) * d_range + np.abs(dz_dlam) * d_angle + np.abs(dz_dgp) * d_tilt


def ground_ranges(angles: np.ndarray, tilt: float, mount: Mount) -> np.ndarray:
    """(n_beams,) float — the range at which each beam meets flat ground z_r = 0 (NaN if never).

    Solves eq. (3) z_r = 0 for ρ: ρ = (d1 cγp − d2 sγp + d0) / (cλ sγp).
    """
    lam = np.asarray(angles, dtype=np.float64)
    gp = -tilt
    denom = np.cos(lam) * np.sin(gp)
    num = mount.d1 * np.cos(gp) - mount.d2 * np.sin(gp) + mount.d0
    with np.errstate(divide="ignore", invalid="ignore"):
        rho = num / denom
    return np.where((denom > 1e-12) & (rho > 0), rho, np.nan)
