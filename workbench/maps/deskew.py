"""Per-beam deskew: the world point of every reading at its own beam time (eq. 1–6).

A moving turret or robot has moved between a scan's first and last beam, so pan, tilt and pose are
interpolated for every beam between its scan and the next one. The geometry itself (eq. 1–6) is
`workbench.geometry`'s; this module only chooses, per beam, which two scans to interpolate
between, so a stream gives the same points however it is cut into blocks. Pure numpy.
"""

from __future__ import annotations

import numpy as np

from workbench.geometry import Mount, apply_pose, robot_to_world, scan_to_robot

__all__ = ["deskewed_points"]


def _wrap(angle: np.ndarray) -> np.ndarray:
    return (angle + np.pi) % (2 * np.pi) - np.pi


def deskewed_points(
    ranges: np.ndarray,
    angles: np.ndarray,
    beam_time: np.ndarray | None,
    t: np.ndarray,
    pan: np.ndarray,
    tilt: np.ndarray,
    pose: np.ndarray,
    *,
    t_next: float | None,
    pan_next: float | None,
    tilt_next: float | None,
    pose_next: np.ndarray | None,
    t_prev: float | None = None,
    pan_prev: float | None = None,
    tilt_prev: float | None = None,
    pose_prev: np.ndarray | None = None,
    mount: Mount,
    select: tuple[np.ndarray, np.ndarray] | None = None,
) -> np.ndarray:
    """World points of consecutive scans, each beam at its own time (eq. 1–6).

    Pan, tilt and pose are interpolated for every beam between its scan and the next one
    (the scan after the last is `*_next`), or extrapolated from the previous scan at the end of a
    stream (`t_next` None). Only neighbouring scans are used and heading is interpolated through
    its wrapped difference, so the result does not depend on how a stream is cut into blocks;
    it equals `workbench.geometry.scan_to_world` on the whole log up to rounding.

    Parameters
    ----------
    ranges : (n_scans, n_beams) float64 — metres, NaN no echo. angles : (n_beams,) rad.
    beam_time : (n_beams,) s or None. t, pan, tilt : (n_scans,). pose : (n_scans, 6).
    select : optional (rows (k,), beams (k,)) int — compute only these readings.

    Returns
    -------
    (n_scans, n_beams, 3) float64 — metres, world frame; NaN for NaN ranges; (k, 3) with
    `select`.
    """
    n = t.size
    if beam_time is None or not np.any(beam_time):
        robot = scan_to_robot(ranges, angles, pan, tilt, mount)
        world = robot_to_world(robot, pose)
        return world if select is None else world[select[0], select[1]]
    # extended sequence [previous?] + scans + [next?]; scan i uses (i, i + 1) when it exists,
    # else (i − 1, i) (the end of a stream), else it is held (a lone scan)
    has_prev, has_next = t_prev is not None, t_next is not None
    te = np.concatenate([[t_prev] if has_prev else [], t, [t_next] if has_next else []])
    pane = np.concatenate([[pan_prev] if has_prev else [], pan, [pan_next] if has_next else []])
    tilte = np.concatenate([[tilt_prev] if has_prev else [], tilt, [tilt_next] if has_next else []])
    parts = [pose]
    if has_prev:
        parts.insert(0, np.reshape(pose_prev, (1, 6)))
    if has_next:
        parts.append(np.reshape(pose_next, (1, 6)))
    posee = np.vstack(parts)
    idx = np.arange(n) + int(has_prev)
    lo, hi = idx.copy(), idx + 1
    over = hi >= te.size
    lo[over], hi[over] = idx[over] - 1, idx[over]
    hold = lo < 0
    lo[hold] = hi[hold] = idx[hold]
    t1, t2 = te[lo], te[hi]
    pan1, pan2, tilt1, tilt2 = pane[lo], pane[hi], tilte[lo], tilte[hi]
    pose1, pose2 = posee[lo], posee[hi]
    span = np.where(hold, 1.0, t2 - t1)
    if select is None:
        shape = ranges.shape
        rows = np.repeat(np.arange(n), shape[1])
        beams = np.tile(np.arange(shape[1]), n)
    else:
        shape = None
        rows, beams = (np.asarray(a, dtype=np.intp) for a in select)
    # every reading as its own "scan" of one beam: the same arithmetic, element by element
    times = t[rows] + beam_time[beams]
    w = np.where(hold[rows], 0.0, (times - t1[rows]) / span[rows])
    pan_b = pan1[rows] * (1 - w) + pan2[rows] * w
    tilt_b = tilt1[rows] * (1 - w) + tilt2[rows] * w
    robot = scan_to_robot(
        ranges[rows, beams][None, :], angles[beams], pan_b[None, :], tilt_b[None, :], mount
    )[0]
    if pose1.any() or pose2.any():
        pose2 = pose2.copy()
        pose2[:, 3] = pose1[:, 3] + _wrap(pose2[:, 3] - pose1[:, 3])
        world = _pose_apply(robot, pose1, pose2, w, rows)
    else:
        world = robot_to_world(robot, np.zeros(6))
    return world if shape is None else world.reshape(*shape, 3)


def _pose_apply(
    robot: np.ndarray,
    pose1: np.ndarray,
    pose2: np.ndarray,
    w: np.ndarray,
    rows: np.ndarray | None = None,
) -> np.ndarray:
    """`robot_to_world(robot, pose1·(1 − w) + pose2·w)` for (k, 3) points and (k, 6) poses:
    the pose interpolated component by component, then `workbench.geometry.apply_pose` (eq. 5–6
    element by element, no (k, 4, 4) matrices). A level robot (pitch and roll 0 in every pose)
    skips the terms that vanish. With `rows` (k,), the poses are per scan and reading i uses scan
    rows[i] (one component at a time: no (k, 6) copies)."""

    def at(pose: np.ndarray, c: int) -> np.ndarray:
        return pose[:, c] if rows is None else np.ascontiguousarray(pose[:, c])[rows]

    def lerp(c: int) -> np.ndarray:
        return at(pose1, c) * v + at(pose2, c) * w

    v = 1 - w
    x, y, z, heading = lerp(0), lerp(1), lerp(2), lerp(3)
    if not (pose1[:, 4:].any() or pose2[:, 4:].any()):
        return apply_pose(robot, x, y, z, heading)
    return apply_pose(robot, x, y, z, heading, lerp(4), lerp(5))
