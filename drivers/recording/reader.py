"""Scans from a recording (`read_recording`): our MCAP, its telegrams decoded again through the
LMS parser and decoder (LaserScan, JointState, PoseStamped otherwise; the /1 format's clock and
tilt sign read as they were written), a ROS bag, or a range log.
"""

from __future__ import annotations

import logging
import math
import struct
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np

from drivers import ros_frames as RF
from drivers.lms2xx import protocol as P
from drivers.lms2xx.assembler import scan_block
from drivers.lms2xx.timing import ROTATION_HZ, beam_layout
from drivers.recording.bags import import_bag
from drivers.recording.decoder import (
    _laserscan_block,
    _msg_to_pose,
    _pan_tilt,
    _scan_rotation_hz,
    _seconds,
)
from drivers.recording.groups import _GroupReader
from drivers.recording.schema import (
    FORMAT_V1,
    TOPIC_JOINTS,
    TOPIC_POSE,
    TOPIC_SCAN,
    TOPIC_TELEGRAM,
    RecordingError,
)
from workbench.rangelog import load_range_log
from workbench.scan import ScanBlock

__all__ = [
    "read_recording",
]

#: the recording's logger under the name it has always had (the CLI prints it, users filter on it)
log = logging.getLogger("drivers.recording")


def read_recording(path: str | Path, *, tilt: float | None = None) -> Iterator[ScanBlock]:
    """Scans from a recording: our MCAP (telegrams re-decoded), a ROS 1 `.bag`, a ROS 2 bag
    directory or `.db3`, or a range log `.npz` — one-scan blocks (a range log: its scans).
    `tilt` (radians): the fixed tilt of a bag without JointState (`import_bag`); only bags."""
    path = Path(path)
    if not path.exists():
        msg = f"{path}: no such recording"
        raise RecordingError(msg)
    suffix = path.suffix.lower()
    is_bag = path.is_dir() or suffix in (".bag", ".db3")
    if tilt is not None and not is_bag:
        msg = f"{path}: a fixed tilt applies to ROS bags only"
        raise RecordingError(msg)
    if suffix == ".npz":
        yield from load_range_log(path)
    elif suffix == ".mcap":
        yield from _read_mcap(path)
    elif is_bag:
        yield from import_bag(path, tilt=tilt)
    else:
        msg = f"{path}: not a recording (expected .mcap, .bag, a ROS 2 bag directory, .db3 or .npz)"
        raise RecordingError(msg)


def _read_mcap(path: Path) -> Iterator[ScanBlock]:
    """Scans of one of our MCAP recordings, message group by message group (the messages of
    one scan share the MCAP ``sequence``).

    Only complete groups are yielded: a group next to a cut (``kill -9``) or a damaged chunk
    is checked against the topics of the last intact group and dropped when it lacks one. A
    damaged chunk or record is skipped (`_mcap_records`: a warning gives its byte range) and
    the replay goes on with the next intact chunk.
    """
    from mcap_ros2.decoder import DecoderFactory

    factory = DecoderFactory()
    parser = P.TelegramParser(events=False)
    meta: dict[str, Any] = {"source": str(path)}
    state: dict[str, Any] = {"last_t": -math.inf, "n": 0, "format": FORMAT_V1, "origin_ns": 0}
    reader = _GroupReader(path, factory)
    try:
        for group in reader.groups(meta, only=_SCAN_TOPICS):
            state["format"], state["origin_ns"] = reader.format, reader.origin_ns
            try:
                block = _group_to_block(group, parser, meta, state)
            except _DAMAGED_MESSAGE as err:  # a message decoded from a damaged schema lacks fields
                reader.dropped += 1
                log.debug("%s: a message group does not make a scan: %s", path, err)
                continue
            if block is not None:
                yield block
    except RecordingError:
        raise
    except _DAMAGED_RECORD as err:  # the mcap library's parse of a damaged record
        msg = f"{path}: a damaged MCAP record stops the replay after {state['n']} scans: {type(err).__name__}: {err}"
        raise RecordingError(msg) from err
    if reader.lost or reader.cut is not None or reader.dropped:
        parts = []
        if reader.lost:
            parts.append(
                f"{len(reader.lost)} damaged byte range(s) skipped "
                f"({sum(b - a for a, b in reader.lost)} bytes)"
            )
        if reader.cut is not None and reader.cut < reader.size:
            parts.append(
                f"the file ends inside a record at byte {reader.cut} of {reader.size} "
                "(a crash or kill -9 while recording)"
            )
        elif reader.cut is not None:
            parts.append("the recording was not finished (no summary: a crash or kill -9)")
        if reader.dropped:
            parts.append(f"{reader.dropped} incomplete message group(s) dropped")
        log.warning("%s: %s; replayed %d scans", path, "; ".join(parts), state["n"])


#: what a message decoded against a damaged schema raises in `_group_to_block`
_DAMAGED_MESSAGE = (AttributeError, TypeError, ValueError, KeyError, IndexError, OverflowError)
#: what the mcap library raises on a record it cannot parse (beyond `_mcap_records`' skipping)
_DAMAGED_RECORD = (*_DAMAGED_MESSAGE, EOFError, OSError, struct.error, UnicodeDecodeError)

_SCAN_TOPICS = frozenset((TOPIC_SCAN, TOPIC_TELEGRAM, TOPIC_JOINTS, TOPIC_POSE))


def _group_to_block(
    group: dict[str, Any], parser: P.TelegramParser, meta: dict[str, Any], state: dict[str, Any]
) -> ScanBlock | None:
    block: ScanBlock | None = None
    if TOPIC_TELEGRAM in group:
        msg, _ = group[TOPIC_TELEGRAM]
        tels = [t for t in parser.feed(bytes(msg.data)) if isinstance(t, P.Telegram)]
        if tels and tels[-1].command == P.Reply.MEASUREMENT:
            try:
                m = P.decode_measurement(tels[-1], measuring_mode=int(msg.measuring_mode))
                variant = P.VARIANT_BY_COUNT[m.n_values]
            except (P.ProtocolError, KeyError) as err:
                log.warning("%s: a recorded telegram does not decode: %s", meta.get("source"), err)
            else:
                block = scan_block(
                    m,
                    beam_layout(*variant),
                    float(msg.t),
                    {
                        **meta,
                        "units": m.units,
                        "scan_index": int(msg.scan_index),
                        "host_time": _seconds(msg.stamp),
                        "status": m.status,
                    },
                )
    v1 = state["format"] == FORMAT_V1
    if block is None and TOPIC_SCAN in group:
        scan = group[TOPIC_SCAN][0]
        # /1 wrote time_increment with a spurious deg2rad: its mirror was always 75 Hz
        rotation = ROTATION_HZ if v1 else _scan_rotation_hz(scan)
        block = _laserscan_block(
            scan, meta, origin_ns=int(state["origin_ns"]), layout_rotation_hz=rotation
        )
    if block is None:
        return None
    if TOPIC_JOINTS in group:
        js = group[TOPIC_JOINTS][0]
        pan, position = _pan_tilt(list(js.name), list(js.position))
        tilt = position if v1 else float(RF.rep103_tilt(position))  # /1: the workbench's sign
        block = block.replace(pan=np.array([pan]), tilt=np.array([tilt]))
    if TOPIC_POSE in group:
        block = block.replace(pose=_msg_to_pose(group[TOPIC_POSE][0])[None, :])
    if not block.t[0] > state["last_t"]:
        log.warning(
            "%s: scan at t=%r does not follow t=%r; skipped",
            meta.get("source"),
            block.t[0],
            state["last_t"],
        )
        return None
    state["last_t"] = float(block.t[0])
    state["n"] += 1
    return block
