"""3DTK "uos" nodding scans: frames, `.pose` files, and scans to and from `ScanBlock`s.

The importer recovers each scan line's tilt and every beam's range and angle from the points, so
eq. (1)-(3) with `THREEDTK_MOUNT` rebuild them exactly.
"""

from __future__ import annotations

import io
import logging
import math
from pathlib import Path
from typing import Any

import numpy as np

from drivers.importers.errors import ThreeDTKError
from workbench.geometry import Mount, scan_to_robot
from workbench.scan import ScanBlock

__all__ = [
    "LMS_SCAN_PERIOD_S",
    "THREEDTK_MOUNT",
    "THREEDTK_NO_RETURN_M",
    "load_3dtk_pose",
    "load_3dtk_scan",
    "pose_from_3dtk",
    "robot_to_threedtk",
    "save_3dtk_scan",
    "threedtk_to_robot",
]

log = logging.getLogger(__name__)

#: The nodding unit's geometry as the 3DTK points encode it: the scan centre lies ON the tilt
#: axis (every scan line is a plane through the origin, so d1 = 0; ranges measured from the
#: origin are whole millimetres and the beam angles exact 0.5° steps, so d2 = 0), and the
#: points are given in the scanner's own frame (d0 = 0: the robot frame here *is* the tilt axis).
THREEDTK_MOUNT = Mount(d0=0.0, d1=0.0, d2=0.0)

#: 3DTK (left-handed, cm: x right, y up, z forward) -> robot frame (m: x forward, y left, z up)
_P = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
#: In the LMS's 15-bit mm mode (32 m) values >= 32759 mm (0x7FF7) are special codes, not
#: distances (32767 no echo, 32765 overflow, 32763 SNR too small, 32759 above maximum); 3DTK
#: keeps them as points at 3275.9 … 3276.7 cm.
THREEDTK_NO_RETURN_M = 32.759
#: The LMS's 0.5° scan period: the uos format carries no time, so scan lines are spaced by it.
LMS_SCAN_PERIOD_S = 1.0 / 37.5


# -- frames --------------------------------------------------------------------------------------
def threedtk_to_robot(points_cm: np.ndarray) -> np.ndarray:
    """3DTK points (..., 3) in cm (x right, y up, z forward) -> robot frame (..., 3) in metres."""
    pts = np.asarray(points_cm, dtype=np.float64)
    return pts @ _P.T / 100.0


def robot_to_threedtk(points_m: np.ndarray) -> np.ndarray:
    """Robot-frame points (..., 3) in metres -> 3DTK points (..., 3) in cm."""
    pts = np.asarray(points_m, dtype=np.float64)
    return pts @ _P * 100.0


def pose_from_3dtk(position_cm: np.ndarray, euler_deg: np.ndarray) -> np.ndarray:
    """A 3DTK `.pose` (translation cm, Euler angles deg) -> our pose (6,) (x, y, z, heading,
    pitch, roll) in metres and radians.

    3DTK applies p_world = Rx(rx)·Ry(ry)·Rz(rz)·p + t in its own left-handed frame
    (`EulerToMatrix4`); the same motion in the robot frame is P·R·Pᵀ, decomposed as eq. (5):
    Rot(z, θ)·Rot(y, −α)·Rot(x, φ') with the roll stored uncorrected, sin φ = sin φ'·cos α (eq. 6).
    """
    rx, ry, rz = np.deg2rad(np.asarray(euler_deg, dtype=np.float64))
    sx, cx, sy, cy, sz, cz = (
        math.sin(rx),
        math.cos(rx),
        math.sin(ry),
        math.cos(ry),
        math.sin(rz),
        math.cos(rz),
    )
    rot = np.array(
        [
            [cy * cz, -cy * sz, sy],
            [sx * sy * cz + cx * sz, -sx * sy * sz + cx * cz, -sx * cy],
            [-cx * sy * cz + sx * sz, cx * sy * sz + sx * cz, cx * cy],
        ]
    )
    r = _P @ rot @ _P.T
    pitch = math.asin(max(-1.0, min(1.0, r[2, 0])))
    heading = math.atan2(r[1, 0], r[0, 0])
    roll_corrected = math.atan2(r[2, 1], r[2, 2])
    roll = math.asin(math.sin(roll_corrected) * math.cos(pitch))
    xyz = _P @ np.asarray(position_cm, dtype=np.float64) / 100.0
    return np.array([*xyz, heading, pitch, roll])


def load_3dtk_pose(path: str | Path) -> np.ndarray:
    """Read a 3DTK `.pose` file ("x y z" cm, then "rx ry rz" deg) as our pose (6,)."""
    path = Path(path)
    try:
        words = path.read_text().split()
    except OSError as err:
        msg = f"{path}: cannot read 3DTK pose: {err}"
        raise ThreeDTKError(msg) from err
    try:
        values = [float(w) for w in words]
    except ValueError as err:
        msg = f"{path}: a 3DTK pose is 6 numbers 'x y z rx ry rz', got {' '.join(words)[:80]!r}"
        raise ThreeDTKError(msg) from err
    if len(values) != 6:
        msg = f"{path}: a 3DTK pose is 6 numbers 'x y z rx ry rz', got {len(values)}"
        raise ThreeDTKError(msg)
    return pose_from_3dtk(np.array(values[:3]), np.array(values[3:]))


# -- 3DTK uos ------------------------------------------------------------------------------------
def _read_uos_points(path: Path) -> np.ndarray:
    try:
        text = path.read_text()
    except (OSError, UnicodeDecodeError) as err:
        msg = f"{path}: cannot read 3DTK scan: {err}"
        raise ThreeDTKError(msg) from err
    lines = [ln for ln in text.splitlines() if ln.strip()]
    try:
        values = np.array(text.split(), dtype=np.float64)
    except ValueError:
        values = None
    if values is None or values.size != 3 * len(lines):
        for number, line in enumerate(text.splitlines(), start=1):
            words = line.split()
            if not words:
                continue
            ok = len(words) == 3
            if ok:
                try:
                    [float(w) for w in words]
                except ValueError:
                    ok = False
            if not ok:
                msg = f"{path}:{number}: a uos point is 3 numbers 'x y z' in cm, got {line.strip()[:80]!r}"
                raise ThreeDTKError(msg)
    if not lines:
        msg = f"{path}: empty 3DTK scan"
        raise ThreeDTKError(msg)
    pts = values.reshape(-1, 3)
    if not np.isfinite(pts).all():
        row = int(np.flatnonzero(~np.isfinite(pts).all(axis=1))[0])
        msg = f"{path}: point {row + 1} is not finite: {pts[row].tolist()}"
        raise ThreeDTKError(msg)
    return pts


def _split_lines(lam: np.ndarray, path: Path, beams_per_line: int | None) -> int:
    n = lam.size
    if beams_per_line is None:
        # the beam angle sweeps one way along a line and jumps back (by more than half the
        # field of view) at the next line
        span = float(lam.max() - lam.min())
        starts = np.flatnonzero(np.diff(lam) < -span / 2) + 1
        if starts.size == 0:
            msg = f"{path}: found a single scan line of {n} points; pass beams_per_line"
            raise ThreeDTKError(msg)
        beams_per_line = int(starts[0])
        lengths = np.diff(np.concatenate([[0], starts, [n]]))
        bad = np.flatnonzero(lengths != beams_per_line)
        if bad.size:
            k = int(bad[0])
            msg = (
                f"{path}: scan line {k} has {int(lengths[k])} points, the first has "
                f"{beams_per_line}: every line of a nodding scan must have the same beams"
            )
            raise ThreeDTKError(msg)
    if beams_per_line < 2 or n % beams_per_line:
        msg = f"{path}: {n} points do not split into lines of {beams_per_line} beams"
        raise ThreeDTKError(msg)
    return beams_per_line


def load_3dtk_scan(
    path: str | Path,
    *,
    pose: str | Path | bool | None = True,
    beams_per_line: int | None = None,
    line_period: float = LMS_SCAN_PERIOD_S,
    no_return: float = THREEDTK_NO_RETURN_M,
    plane_tolerance: float = 0.01,
) -> ScanBlock:
    """A 3DTK "uos" scan of a nodding 2D scanner (`scanNNN.3d`) as a ScanBlock.

    Each line of the file is one point "x y z" in cm in 3DTK's left-handed frame (x right, y up,
    z forward); consecutive points are the beams of one scan line, the lines follow the nod. Per
    line the tilt is recovered from the plane the line lies in (a plane through the tilt axis),
    per beam the range |p| and the angle in that plane; `workbench.geometry.scan_to_robot` with
    `THREEDTK_MOUNT` and `robot_to_threedtk` rebuild the points (to < 0.1 mm on the 3DTK samples).

    Parameters
    ----------
    path : the `.3d` file.
    pose : True reads `<stem>.pose` beside it when present; a path reads that file; False/None
        leaves `pose` unset. The pose applies to every line of the scan.
    beams_per_line : points per scan line; None finds it where the beam angle jumps back.
    line_period : seconds between scan lines (the format has no time stamps; default the LMS's
        0.5° scan period 1/37.5 s, an assumption recorded in `meta`).
    no_return : metres; ranges at or above it (the LMS's mm-mode codes >= 32759 mm) become NaN.
    plane_tolerance : metres; a point farther than this from its line's plane is an error (the
        file is not a nodding 2D scan or `beams_per_line` is wrong).

    Returns
    -------
    ScanBlock with `ranges (n_lines, n_beams)` m (NaN for no return), `angles (n_beams,)` rad
    (λ, 0 ahead, positive left), `tilt (n_lines,)` rad (negative looks down), `pan` 0,
    `codes` the range in mm as the LMS would report it, `meta` with the geometry found.
    """
    path = Path(path)
    pts_cm = _read_uos_points(path)
    robot = threedtk_to_robot(pts_cm)
    x, y, z = robot[:, 0], robot[:, 1], robot[:, 2]
    lam_raw = np.arctan2(y, np.hypot(x, z))
    b = _split_lines(lam_raw, path, beams_per_line)
    n_lines = pts_cm.shape[0] // b
    x, y, z = (c.reshape(n_lines, b) for c in (x, y, z))
    # the line's plane contains the y (beam-sweep) axis; its forward direction is the sum of the
    # line's points projected on x–z (all of them lie ahead: |λ| < 90°)
    tilt = np.arctan2(z.sum(axis=1), x.sum(axis=1))
    ct, st = np.cos(tilt)[:, None], np.sin(tilt)[:, None]
    off_plane = np.abs(-st * x + ct * z)
    worst = float(off_plane.max())
    if worst > plane_tolerance:
        i, j = np.unravel_index(int(np.argmax(off_plane)), off_plane.shape)
        msg = (
            f"{path}: point {i * b + j + 1} (line {i}, beam {j}) is {worst * 100:.2f} cm off its "
            f"scan line's plane (tolerance {plane_tolerance * 100:.2f} cm): not a nodding 2D scan "
            f"with {b} beams per line"
        )
        raise ThreeDTKError(msg)
    forward = ct * x + st * z
    rho = np.sqrt(x * x + y * y + z * z)
    lam_lines = np.arctan2(y, forward)
    angles = np.median(lam_lines, axis=0)
    step = float(np.median(np.diff(angles)))
    grid = angles[0] + step * np.arange(b)
    step_deg = round(math.degrees(step) * 1000) / 1000
    snapped = np.deg2rad(round(math.degrees(angles[0]) * 1000) / 1000 + step_deg * np.arange(b))
    if np.abs(angles - snapped).max() < np.deg2rad(0.005):
        angles = snapped  # a regular 0.5°/1° layout recovered: keep it exact
    elif np.abs(angles - grid).max() > np.deg2rad(0.05):
        log.warning("%s: beam angles are not evenly spaced (step %.4f°)", path, math.degrees(step))
    beam_dev = float(np.abs(lam_lines - angles[None, :]).max())
    codes = np.clip(np.round(rho * 1000.0), 0, 65535).astype(np.uint16)
    ranges = np.where(rho >= no_return - 5e-4, np.nan, rho)
    pose_arr = None
    pose_file: Path | None = None
    if pose is True:
        candidate = path.with_suffix(".pose")
        pose_file = candidate if candidate.exists() else None
    elif pose:
        pose_file = Path(pose)
    if pose_file is not None:
        pose_arr = np.broadcast_to(load_3dtk_pose(pose_file), (n_lines, 6)).copy()
    meta: dict[str, Any] = {
        "sensor": "SICK LMS2xx on a nodding unit (3DTK uos)",
        "source": str(path),
        "format": "3dtk-uos",
        "units": "converted from cm",
        "frame": "3DTK left-handed (x right, y up, z forward) -> robot (x forward, y left, z up)",
        "mount": {"d0": 0.0, "d1": 0.0, "d2": 0.0},
        "line_period_s": line_period,
        "line_period_assumed": True,
        "no_return_m": no_return,
        "n_no_return": int(np.isnan(ranges).sum()),
        "plane_residual_max_m": worst,
        "beam_angle_residual_max_rad": beam_dev,
        "tilt_first_deg": float(np.degrees(tilt[0])),
        "tilt_last_deg": float(np.degrees(tilt[-1])),
        "pose_file": str(pose_file) if pose_file else None,
    }
    return ScanBlock(
        t=np.arange(n_lines) * line_period,
        ranges=ranges,
        angles=angles,
        pan=np.zeros(n_lines),
        tilt=tilt,
        pose=pose_arr,
        codes=codes,
        meta=meta,
    )


def save_3dtk_scan(path: str | Path, block: ScanBlock) -> Path:
    """Write a nodding scan as a 3DTK uos `.3d` file (points in the scan's own frame, cm).

    Pan must be 0 (a nodding unit); a NaN range is written along its beam as its raw mm code
    when the block came from a uos file (`codes`), else as 32767 mm (no echo), as 3DTK does. The pose is not written (use a `.pose` file). Written atomically.
    """
    path = Path(path)
    if np.any(block.pan != 0):
        msg = f"{path}: a uos nodding scan has no pan axis, block has pan up to {float(np.abs(block.pan).max())} rad"
        raise ThreeDTKError(msg)
    mm_codes = block.codes is not None and block.meta.get("format") == "3dtk-uos"
    raw = block.codes / 1000.0 if mm_codes else np.full(block.ranges.shape, 32.767)
    ranges = np.where(np.isnan(block.ranges), raw, block.ranges)
    robot = scan_to_robot(ranges, block.angles, 0.0, block.tilt, THREEDTK_MOUNT)
    pts = robot_to_threedtk(robot).reshape(-1, 3)
    buf = io.StringIO()
    np.savetxt(buf, pts, fmt="%.8g")  # 1 µm at 30 m
    from workbench.atomic import write_text_atomic

    return write_text_atomic(path, buf.getvalue())
