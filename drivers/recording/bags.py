"""ROS 1 and ROS 2 bags (rosbags) → one-scan `ScanBlock`s: the LaserScan messages, pan and tilt
interpolated from the JointState messages.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Iterator
from pathlib import Path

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


def import_bag(path: str | Path, *, scan_topic: str | None = None) -> Iterator[ScanBlock]:
    """LaserScan messages of a ROS 1 or ROS 2 bag as one-scan blocks (see `_import_bag`); every
    failure of rosbags or of a damaged message is one `RecordingError` naming the file."""
    path = Path(path)
    n = 0
    try:
        for block in _import_bag(path, scan_topic=scan_topic):
            n += 1
            yield block
    except RecordingError:
        raise
    except _BAG_FAILURES as err:
        msg = f"{path}: not a readable ROS bag (after {n} scans): {type(err).__name__}: {err}"
        raise RecordingError(msg) from err


def _import_bag(path: Path, *, scan_topic: str | None = None) -> Iterator[ScanBlock]:
    """LaserScan messages of a ROS 1 or ROS 2 bag as one-scan blocks; pan/tilt from JointState
    (joints named like 'pan'/'yaw' and 'tilt'/'pitch'/'nod'), interpolated at each scan's stamp.
    The tilt joint is read in the REP 103 sign (right-handed about +y: positive looks down) and
    converted with `ros_frames.rep103_tilt`.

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
        jt: list[float] = []
        jp: list[tuple[float, float]] = []
        # (rosbags reads every connection when given none: no JointState, no joint messages)
        for conn, _, raw in reader.messages(connections=joints) if joints else ():
            js = reader.deserialize(raw, conn.msgtype)
            jt.append(_seconds(js.header.stamp))
            pan, position = _pan_tilt(list(js.name), list(js.position))
            jp.append((pan, float(RF.rep103_tilt(position))))  # ROS joints: REP 103 sign
        order = np.argsort(jt) if jt else np.zeros(0, int)
        jt_arr = np.asarray(jt)[order]
        jp_arr = np.asarray(jp).reshape(-1, 2)[order]
        meta = {"source": str(path)}
        last = -math.inf
        skipped = 0
        for conn, _, raw in reader.messages(connections=scans):
            msg = reader.deserialize(raw, conn.msgtype)
            t = _seconds(msg.header.stamp)
            if not t > last:
                skipped += 1
                continue
            last = t
            pan = tilt = 0.0
            if jt_arr.size:
                pan = float(np.interp(t, jt_arr, jp_arr[:, 0]))
                tilt = float(np.interp(t, jt_arr, jp_arr[:, 1]))
            yield _laserscan_block(msg, {**meta, "topic": conn.topic}, pan=pan, tilt=tilt)
        if skipped:
            log.warning(
                "%s: %d LaserScan messages with non-increasing stamps skipped", path, skipped
            )
    finally:
        reader.close()
