"""ROS messages → scan data: a LaserScan as a one-scan `ScanBlock` (the LMS beam layout where
the beams are an LMS variant), a JointState's pan and tilt, a PoseStamped's pose, a stamp's
seconds. Shared by the recording reader and the bag import.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from drivers.lms2xx import protocol as P
from drivers.lms2xx.timing import beam_layout
from workbench.scan import ScanBlock

__all__: list[str] = []  # helpers of the other modules of the package


def _seconds(stamp: Any) -> float:
    return float(stamp.sec) + float(stamp.nanosec) * 1e-9


def _msg_to_pose(msg: Any) -> np.ndarray:
    q = msg.pose.orientation
    w, x, y, z = q.w, q.x, q.y, q.z
    r00 = 1 - 2 * (y * y + z * z)
    r10 = 2 * (x * y + w * z)
    r20 = 2 * (x * z - w * y)
    r21 = 2 * (y * z + w * x)
    r22 = 1 - 2 * (x * x + y * y)
    # eq. (5): R = Rz(heading)·Ry(−pitch)·Rx(φ'), φ' the pitch-corrected roll of eq. (6)
    heading = math.atan2(r10, r00)
    pitch = math.asin(max(-1.0, min(1.0, r20)))
    roll_c = math.atan2(r21, r22)
    roll = math.asin(max(-1.0, min(1.0, math.sin(roll_c) * math.cos(pitch))))
    p = msg.pose.position
    return np.array([p.x, p.y, p.z, heading, pitch, roll])


def _scan_rotation_hz(msg: Any) -> float | None:
    """The mirror rate a LaserScan's timing implies (angle_increment / 2π / time_increment)."""
    inc, dt = abs(float(msg.angle_increment)), float(msg.time_increment)
    if not (inc > 0 and dt > 0):
        return None
    return round(inc / (2 * np.pi) / dt, 3)  # float32 fields: 7 digits


def _laserscan_block(
    msg: Any,
    meta: dict[str, Any],
    *,
    pan: float = 0.0,
    tilt: float = 0.0,
    origin_ns: int = 0,
    layout_rotation_hz: float | None = None,
) -> ScanBlock:
    """One LaserScan as a one-scan block. t = stamp − `origin_ns`; beam_time: the LMS beam
    layout (interlace included) at `layout_rotation_hz` when given and the beams are an LMS
    variant (our own recordings), else uniform steps of time_increment."""
    ranges = np.asarray(msg.ranges, dtype=np.float64)
    n = ranges.size
    bad = ~np.isfinite(ranges) | (ranges < msg.range_min) | (ranges > msg.range_max)
    ranges = np.where(bad, np.nan, ranges)
    angles = float(msg.angle_min) + np.arange(n) * float(msg.angle_increment)
    beam_time = np.arange(n) * float(msg.time_increment)
    variant = P.VARIANT_BY_COUNT.get(n)
    if layout_rotation_hz is not None and variant is not None:
        layout = beam_layout(*variant, rotation_hz=layout_rotation_hz)
        if np.allclose(layout.angles, angles, atol=1e-5):
            angles, beam_time = layout.angles, layout.beam_time
    stamp_ns = int(msg.header.stamp.sec) * 1_000_000_000 + int(msg.header.stamp.nanosec)
    return ScanBlock(
        t=np.array([(stamp_ns - origin_ns) * 1e-9]),
        ranges=ranges[None, :],
        angles=angles,
        pan=np.array([pan]),
        tilt=np.array([tilt]),
        beam_time=beam_time,
        meta={**meta, "frame_id": str(msg.header.frame_id)},
    )


def _pan_tilt(names: list[str], positions: list[float]) -> tuple[float, float]:
    pan = tilt = 0.0
    for name, pos in zip(names, positions, strict=False):
        low = name.lower()
        if "pan" in low or "yaw" in low:
            pan = float(pos)
        elif "tilt" in low or "pitch" in low or "nod" in low:
            tilt = float(pos)
    return pan, tilt
