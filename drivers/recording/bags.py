"""ROS 1 and ROS 2 bags (rosbags) → one-scan `ScanBlock`s: the LaserScan messages, pan and tilt
interpolated from the JointState messages; in a bag without them (most bags of a fixed scanner),
the tilt is the pitch of the scan's frame in /tf or /tf_static, or a fixed tilt given by the
caller, or 0.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from drivers import ros_frames as RF
from drivers.recording.decoder import _laserscan_block, _pan_tilt, _seconds
from drivers.recording.schema import RecordingError
from workbench.scan import ScanBlock

__all__ = [
    "import_bag",
]

#: the recording's logger under the name it has always had (the CLI prints it, users filter on it)
log = logging.getLogger("drivers.recording")


#: what rosbags, sqlite3 and the CDR/ROS 1 deserialisers raise on a damaged bag (rosbags'
#: ReaderError and AnyReaderError are Exceptions; a damaged ROS 1 index trips an AssertionError)
_BAG_FAILURES = (Exception,)


def import_bag(
    path: str | Path, *, scan_topic: str | None = None, tilt: float | None = None
) -> Iterator[ScanBlock]:
    """LaserScan messages of a ROS 1 or ROS 2 bag as one-scan blocks (see `_import_bag`); every
    failure of rosbags or of a damaged message is one `RecordingError` naming the file."""
    path = Path(path)
    n = 0
    try:
        for block in _import_bag(path, scan_topic=scan_topic, tilt=tilt):
            n += 1
            yield block
    except RecordingError:
        raise
    except _BAG_FAILURES as err:
        msg = f"{path}: not a readable ROS bag (after {n} scans): {type(err).__name__}: {err}"
        raise RecordingError(msg) from err


def _import_bag(
    path: Path, *, scan_topic: str | None = None, tilt: float | None = None
) -> Iterator[ScanBlock]:
    """LaserScan messages of a ROS 1 or ROS 2 bag as one-scan blocks; pan/tilt from JointState
    (joints named like 'pan'/'yaw' and 'tilt'/'pitch'/'nod'), interpolated at each scan's stamp.
    The tilt joint is read in the REP 103 sign (right-handed about +y: positive looks down) and
    converted with `ros_frames.rep103_tilt`.

    Without JointState messages: pan 0 and the tilt `tilt` (radians, the workbench's sign:
    negative looks down) if given, else the pitch of the scan's frame (its ``header.frame_id``)
    in the /tf and /tf_static transforms whose child it is (interpolated in time; REP 103 sign
    converted), else 0 (logged). `tilt` given with JointState messages is an error.

    Ranges outside [range_min, range_max] and non-finite ones become NaN; scans whose stamp
    does not increase are skipped (logged).
    """
    from rosbags.highlevel import AnyReader, AnyReaderError
    from rosbags.typesys import Stores, get_typestore

    path = Path(path)
    try:
        reader = AnyReader([path], default_typestore=get_typestore(Stores.ROS2_HUMBLE))
        reader.open()
    except (AnyReaderError, OSError, ValueError) as err:
        msg = f"{path}: not a readable ROS bag: {err}"
        raise RecordingError(msg) from err
    try:
        scans = [
            c
            for c in reader.connections
            if c.msgtype == "sensor_msgs/msg/LaserScan"
            and (scan_topic is None or c.topic == scan_topic)
        ]
        if not scans:
            found = sorted({f"{c.topic} ({c.msgtype})" for c in reader.connections})
            msg = f"{path}: no sensor_msgs/LaserScan topic{'' if scan_topic is None else ' ' + scan_topic} (topics: {', '.join(found) or 'none'})"
            raise RecordingError(msg)
        joints = [c for c in reader.connections if c.msgtype == "sensor_msgs/msg/JointState"]
        if joints and tilt is not None:
            msg = f"{path}: a fixed tilt was given but the bag has JointState ({joints[0].topic})"
            raise RecordingError(msg)
        jt: list[float] = []
        jp: list[tuple[float, float]] = []
        # (rosbags reads an empty list of connections as "every topic": only with joints)
        for conn, _, raw in reader.messages(connections=joints) if joints else ():
            js = reader.deserialize(raw, conn.msgtype)
            jt.append(_seconds(js.header.stamp))
            pan, position = _pan_tilt(list(js.name), list(js.position))
            jp.append((pan, float(RF.rep103_tilt(position))))  # ROS joints: REP 103 sign
        order = np.argsort(jt) if jt else np.zeros(0, int)
        jt_arr = np.asarray(jt)[order]
        jp_arr = np.asarray(jp).reshape(-1, 2)[order]
        meta: dict[str, object] = {"source": str(path)}
        tf_t = tf_tilt = np.zeros(0)
        if not joints and tilt is None:
            tf_t, tf_tilt, frame = _tf_tilts(reader, scans)
            if tf_t.size:
                meta["tilt_from"] = f"tf: pitch of {frame!r}"
            else:
                log.warning("%s: no JointState and no tf of the scan frame: tilt 0", path)
                meta["tilt_from"] = "none (0)"
        elif not joints and tilt is not None:
            meta["tilt_from"] = f"fixed {math.degrees(tilt):g} deg"
        last = -math.inf
        skipped = 0
        for conn, _, raw in reader.messages(connections=scans):
            msg = reader.deserialize(raw, conn.msgtype)
            t = _seconds(msg.header.stamp)
            if not t > last:
                skipped += 1
                continue
            last = t
            pan, scan_tilt = 0.0, 0.0 if tilt is None else float(tilt)
            if jt_arr.size:
                pan = float(np.interp(t, jt_arr, jp_arr[:, 0]))
                scan_tilt = float(np.interp(t, jt_arr, jp_arr[:, 1]))
            elif tf_t.size:
                scan_tilt = float(np.interp(t, tf_t, tf_tilt))
            yield _laserscan_block(msg, {**meta, "topic": conn.topic}, pan=pan, tilt=scan_tilt)
        if skipped:
            log.warning(
                "%s: %d LaserScan messages with non-increasing stamps skipped", path, skipped
            )
    finally:
        reader.close()


def _tf_tilts(reader: Any, scans: list[Any]) -> tuple[np.ndarray, np.ndarray, str | None]:
    """(stamps s, workbench tilts rad, frame) of the scan frame's pitch in /tf and /tf_static:
    the transforms whose child is the first scan's ``header.frame_id`` (static ones at the
    first scan's time); empty arrays when there is none."""
    frame = None
    t_first = 0.0
    for conn, _, raw in reader.messages(connections=scans[:1]):
        first = reader.deserialize(raw, conn.msgtype)
        frame, t_first = str(first.header.frame_id).lstrip("/"), _seconds(first.header.stamp)
        break
    tfs = [c for c in reader.connections if c.msgtype == "tf2_msgs/msg/TFMessage"]
    times: list[float] = []
    tilts: list[float] = []
    for conn, _, raw in reader.messages(connections=tfs) if tfs and frame else ():
        tf = reader.deserialize(raw, conn.msgtype)
        for tr in tf.transforms:
            if str(tr.child_frame_id).lstrip("/") != frame:
                continue
            q = tr.transform.rotation
            # pitch (rotation about +y, REP 103: positive looks down) of the ZYX Euler angles
            sin_p = max(-1.0, min(1.0, 2.0 * (q.w * q.y - q.z * q.x)))
            static = conn.topic.endswith("tf_static")
            times.append(t_first if static else _seconds(tr.header.stamp))
            tilts.append(float(RF.rep103_tilt(math.asin(sin_p))))
    order = np.argsort(times, kind="stable")
    return np.asarray(times)[order], np.asarray(tilts)[order], frame
