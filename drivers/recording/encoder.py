"""Scans → the ROS 2 (CDR) messages of a recording or a live view (`RosEncoder`): per scan the
LMS telegram, a LaserScan, the turret's JointState (REP 103 sign), the robot's PoseStamped and
/tf, stamped in epoch time; /tf_static and the URDF once.
"""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from drivers import ros_frames as RF
from drivers.lms2xx import protocol as P
from drivers.lms2xx.timing import ROTATION_HZ, beam_layout
from drivers.recording.schema import (
    _TOPIC_TYPES,
    MSGDEFS,
    TOPIC_JOINTS,
    TOPIC_POSE,
    TOPIC_ROBOT_DESCRIPTION,
    TOPIC_SCAN,
    TOPIC_TELEGRAM,
    TOPIC_TF,
    TOPIC_TF_STATIC,
    Encoded,
    RecordingError,
)
from workbench.geometry import Mount
from workbench.scan import ScanBlock

__all__ = [
    "RosEncoder",
    "laserscan_timing",
]


def _stamp(t: float) -> dict[str, int]:
    ns = round(t * 1e9)
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def _stamp_ns(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def _pose_to_msg(pose: np.ndarray) -> dict[str, Any]:
    tf = RF.odom_transform(pose)
    return {
        "position": {"x": float(pose[0]), "y": float(pose[1]), "z": float(pose[2])},
        "orientation": dict(zip("xyzw", tf.rotation, strict=True)),
    }


def _rotation_hz(block: ScanBlock) -> float:
    """The mirror's turns per second behind `block.beam_time` (the LMS layout scaled), 75 Hz when
    the beams are not an LMS layout."""
    variant = P.VARIANT_BY_COUNT.get(block.n_beams)
    if variant is None or block.beam_time is None:
        return ROTATION_HZ
    ref = beam_layout(*variant).beam_time
    span = float(np.ptp(block.beam_time))
    if span <= 0:
        return ROTATION_HZ
    rotation = ROTATION_HZ * float(np.ptp(ref)) / span
    if not np.allclose(
        block.beam_time - block.beam_time[0], ref * ROTATION_HZ / rotation, atol=1e-7
    ):
        return ROTATION_HZ
    return rotation


def laserscan_timing(block: ScanBlock) -> tuple[float, float]:
    """(time_increment, scan_time) of a LaserScan of `block`, seconds.

    time_increment: the time between two beams `angle_increment` apart within one mirror turn
    (angle_increment / 2π / rotation_hz: 1.85e-5 s at 0.5°; the 0.5° and 0.25° interlace have no
    LaserScan form); scan_time: the scan period, turns per scan / rotation_hz (26.7 ms at 0.5°).
    """
    rotation = _rotation_hz(block)
    res = abs(float(np.median(np.diff(block.angles)))) if block.n_beams > 1 else 0.0
    n_turns = max(1, round(math.radians(1.0) / res)) if res else 1
    return (res / (2 * np.pi) / rotation if res else 0.0), n_turns / rotation


class RosEncoder:
    """Scans → the ROS 2 (CDR) messages of a recording, for a file or a live view.

    Parameters
    ----------
    mount : Mount, optional
        The scanner mount (d0, d1, d2) for /tf and the URDF (default: the paper's MORCS-1).
    robot_description : str, optional
        The URDF on /robot_description (default: `ros_frames.turret_urdf(mount)`).
    joint_states : bool
        Write the turret's pan/tilt as JointState (False for a bare LMS, whose pan/tilt are 0).
    frame_id : str
        The LaserScan frame.

    origin_ns : int, optional
        Epoch nanoseconds of device time 0 (an export: the run's start minus its first scan time).

    Stamps are epoch times: `origin_ns` + the scan's device time; unless given, the origin is
    fixed by the first scan (its host receive time, else the wall clock, minus its device time)
    or by the least-delayed of the first scans (`set_origin_least_delayed`, what `record` does);
    a source whose times are epoch times already (the client's host clock) gets origin 0. With
    telegrams and an origin from the first one, the origin follows the least-delayed telegram so
    far (the smallest receive time minus device time): a first telegram that arrived backlogged
    cannot stamp the recording in the future, and `Recorder` writes a clock record whenever the
    origin moves. Either way a scan with a telegram is never stamped after the telegram's receive
    time (its log time).
    """

    def __init__(
        self,
        *,
        mount: Mount | None = None,
        robot_description: str | None = None,
        joint_states: bool = True,
        frame_id: str = RF.FRAME_LASER,
        origin_ns: int | None = None,
    ) -> None:
        from mcap_ros2._dynamic import serialize_dynamic

        self.mount = mount or Mount()
        self.robot_description = robot_description or RF.turret_urdf(self.mount)
        self.joint_states = joint_states
        self.frame_id = frame_id
        self.origin_ns: int | None = origin_ns
        self._encoders: dict[str, Any] = {}
        self._serialize = serialize_dynamic
        self._seq = 0
        self._host_anchored = False  # the origin came from a receive time: it may move back
        #: the log time (receive time, else stamp) of the last scan encoded, epoch ns
        self.last_log_ns = 0

    def encode(self, topic: str, message: dict[str, Any], log_ns: int, seq: int = 0) -> Encoded:
        """One message of one of the recording's topics, CDR-encoded."""
        datatype = _TOPIC_TYPES[topic]
        text = MSGDEFS[datatype]
        if datatype not in self._encoders:
            self._encoders[datatype] = self._serialize(datatype, text)[datatype]
        data = self._encoders[datatype](message)
        return Encoded(topic, datatype, "ros2msg", text.encode(), "cdr", data, log_ns, seq)

    def channels(self) -> list[Encoded]:
        """Every topic this encoder writes, as messages without data (to advertise a live view's
        channels before the first scan)."""
        topics = [t for t in _TOPIC_TYPES if t != TOPIC_TELEGRAM]
        if not self.joint_states:
            topics.remove(TOPIC_JOINTS)
        return [
            Encoded(t, _TOPIC_TYPES[t], "ros2msg", MSGDEFS[_TOPIC_TYPES[t]].encode(), "cdr", b"", 0)
            for t in topics
        ]

    def static(self, now_ns: int | None = None) -> list[Encoded]:
        """/tf_static (map → odom, turret_tilt → laser) and /robot_description, at `now_ns`
        (default: the clock origin when it is fixed, else now)."""
        if now_ns is None:
            now_ns = time.time_ns() if self.origin_ns is None else self.origin_ns
        stamp = _stamp_ns(now_ns)
        return [
            self.encode(
                TOPIC_TF_STATIC, RF.tf_message(RF.static_transforms(self.mount), stamp), now_ns
            ),
            self.encode(TOPIC_ROBOT_DESCRIPTION, {"data": self.robot_description}, now_ns),
        ]

    def tf_at_rest(self, log_ns: int) -> Encoded:
        """One /tf at `log_ns` with the robot at the origin and the turret at pan = tilt = 0:
        joins /tf_static's ``map`` → ``odom`` and ``turret_tilt`` → ``laser`` into one tree in a
        file without scans (a map-only export)."""
        frames = [RF.odom_transform(None), *RF.turret_transforms(0.0, 0.0, self.mount)]
        return self.encode(TOPIC_TF, RF.tf_message(frames, _stamp_ns(log_ns)), log_ns)

    def set_origin(self, block: ScanBlock, host: float | None) -> int:
        """Fix the clock origin from the first scan, or move it back to a less-delayed telegram
        (see the class docstring); returns it."""
        if self.origin_ns is None:
            t0 = float(block.t[0])
            if block.meta.get("clock") == "host" or t0 > 1e8:
                self.origin_ns = 0  # already epoch seconds
            else:
                wall = host if host is not None else time.time()
                self.origin_ns = round(wall * 1e9) - round(t0 * 1e9)
                self._host_anchored = host is not None
        elif self._host_anchored and host is not None:
            # the least-delayed telegram anchors the clock (receive time - device time)
            self.origin_ns = min(self.origin_ns, round(host * 1e9) - round(float(block.t[0]) * 1e9))
        return self.origin_ns

    def set_origin_least_delayed(self, times: list[tuple[float, float]]) -> int:
        """Fix the clock origin on the least-delayed of the first scans: `times` holds their
        (device time, host receive time) pairs, s. A telegram that waited in a buffer arrives
        late; anchored on it, every later scan would be stamped after its own receipt."""
        if self.origin_ns is None and times:
            self.origin_ns = min(round(host * 1e9) - round(t * 1e9) for t, host in times)
        return int(self.origin_ns or 0)

    def scans(
        self,
        block: ScanBlock,
        *,
        telegram: tuple[bytes, float] | None = None,
        measuring_mode: int = 0,
    ) -> list[Encoded]:
        """The messages of every scan of `block`: the telegram (if given), LaserScan, JointState,
        PoseStamped (if the block has poses) and /tf. One sequence number per scan groups them."""
        if telegram is not None and block.n_scans != 1:
            msg = f"a telegram belongs to one scan, got a block of {block.n_scans}"
            raise RecordingError(msg)
        origin = self.set_origin(block, None if telegram is None else telegram[1])
        res = float(np.median(np.diff(block.angles))) if block.n_beams > 1 else 0.0
        time_increment, scan_time = laserscan_timing(block)
        units = block.meta.get("units", "cm")
        range_max = 81.82 if units == "cm" else 8.182
        out = []
        for k in range(block.n_scans):
            t = float(block.t[k])
            stamp_ns = origin + round(t * 1e9)
            log_ns = round(telegram[1] * 1e9) if telegram is not None else stamp_ns
            stamp_ns = min(stamp_ns, log_ns)  # a scan is never stamped after its receipt
            seq = self._seq & 0xFFFFFFFF
            self._seq += 1
            stamp = _stamp_ns(stamp_ns)
            header = {"stamp": stamp, "frame_id": self.frame_id}
            if telegram is not None:
                tel = {
                    "stamp": _stamp(telegram[1]),
                    "data": bytes(telegram[0]),
                    "measuring_mode": measuring_mode,
                    "scan_index": int(block.meta.get("scan_index", -1)),
                    "t": t,
                }
                out.append(self.encode(TOPIC_TELEGRAM, tel, log_ns, seq))
            scan = {
                "header": header,
                "angle_min": float(block.angles[0]),
                "angle_max": float(block.angles[-1]),
                "angle_increment": res,
                "time_increment": time_increment,
                "scan_time": scan_time,
                "range_min": 0.0,
                "range_max": range_max,
                "ranges": block.ranges[k].astype(np.float32).tolist(),
                "intensities": [],
            }
            out.append(self.encode(TOPIC_SCAN, scan, log_ns, seq))
            self.last_log_ns = max(self.last_log_ns, log_ns)
            pan, tilt = float(block.pan[k]), float(block.tilt[k])
            if self.joint_states:
                joints = {
                    "header": {"stamp": stamp, "frame_id": ""},
                    "name": [RF.JOINT_PAN, RF.JOINT_TILT],
                    "position": [pan, float(RF.rep103_tilt(tilt))],
                    "velocity": [],
                    "effort": [],
                }
                out.append(self.encode(TOPIC_JOINTS, joints, log_ns, seq))
            pose = None if block.pose is None else block.pose[k]
            if pose is not None:
                out.append(
                    self.encode(
                        TOPIC_POSE,
                        {
                            "header": {"stamp": stamp, "frame_id": RF.FRAME_ODOM},
                            "pose": _pose_to_msg(pose),
                        },
                        log_ns,
                        seq,
                    )
                )
            frames = [RF.odom_transform(pose), *RF.turret_transforms(pan, tilt, self.mount)]
            out.append(self.encode(TOPIC_TF, RF.tf_message(frames, stamp), log_ns, seq))
        return out
