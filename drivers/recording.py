"""Recordings: MCAP files with ROS 2 message encoding, their replay, and ROS 1 / ROS 2 bag import.

A recording holds, per scan, the exact LMS telegram with its host receive time (replayed through
the same parser and decoder), a `sensor_msgs/msg/LaserScan`, a `sensor_msgs/msg/JointState` for
the turret (REP 103 sign: `drivers.ros_frames.rep103_tilt`) and a `geometry_msgs/msg/PoseStamped`
for the robot when known (DESIGN.md §3), with `/tf`, `/tf_static` and the turret's URDF on
`/robot_description`, so Foxglove's 3D panel places every scan. Stamps are epoch times: the
recording's start plus the scan's device time (the origin is the file's 'workbench.clock'
metadata; a telegram keeps its device time in its `t` field). Writes are append-only and flushed
at least every second: a file cut by ``kill -9`` replays up to its last complete chunk.
Registers the ``replay://`` source scheme.
"""

from __future__ import annotations

import contextlib
import json
import logging
import math
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any, BinaryIO

import numpy as np

from drivers import ros_frames as RF
from drivers.lms2xx import protocol as P
from drivers.lms2xx.assembler import scan_block
from drivers.lms2xx.timing import ROTATION_HZ, beam_layout
from workbench.geometry import Mount
from workbench.messages import Encoded
from workbench.rangelog import load_range_log
from workbench.scan import ScanBlock

__all__ = [
    "TOPIC_JOINTS",
    "TOPIC_POSE",
    "TOPIC_ROBOT_DESCRIPTION",
    "TOPIC_SCAN",
    "TOPIC_TELEGRAM",
    "TOPIC_TF",
    "TOPIC_TF_STATIC",
    "Encoded",
    "Recorder",
    "RecordingError",
    "RosEncoder",
    "import_bag",
    "read_recording",
    "stream_journal",
]

log = logging.getLogger(__name__)

TOPIC_SCAN = "/lms/scan"
TOPIC_TELEGRAM = "/lms/telegram"
TOPIC_JOINTS = "/turret/joint_states"
TOPIC_POSE = "/robot/pose"
TOPIC_TF = "/tf"
TOPIC_TF_STATIC = "/tf_static"
TOPIC_ROBOT_DESCRIPTION = "/robot_description"
#: /2: epoch stamps, JointState tilt in the REP 103 sign, /tf; /1 (earlier versions): stamps = device
#: time, tilt in the workbench's sign, LaserScan time_increment 57x too small
FORMAT = "workbench-recording/2"
FORMAT_V1 = "workbench-recording/1"
#: the metadata record of the clock: origin_ns = epoch ns of device time 0
CLOCK_METADATA = "workbench.clock"

_SEP = "=" * 80 + "\n"
_TIME = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
_HEADER = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
MSGDEFS = {
    "sensor_msgs/msg/LaserScan": (
        "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\nfloat32 angle_increment\n"
        "float32 time_increment\nfloat32 scan_time\nfloat32 range_min\nfloat32 range_max\n"
        "float32[] ranges\nfloat32[] intensities\n" + _SEP + _HEADER + _SEP + _TIME
    ),
    "sensor_msgs/msg/JointState": (
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n"
        + _SEP
        + _HEADER
        + _SEP
        + _TIME
    ),
    "geometry_msgs/msg/PoseStamped": (
        "std_msgs/Header header\ngeometry_msgs/Pose pose\n"
        + _SEP
        + _HEADER
        + _SEP
        + _TIME
        + _SEP
        + "MSG: geometry_msgs/Pose\ngeometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n"
        + _SEP
        + "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n"
        + _SEP
        + "MSG: geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w\n"
    ),
    # our own: the exact bytes of one LMS telegram and what decoding it needs
    "lms2xx_msgs/msg/Telegram": (
        "# one LMS2xx telegram exactly as received, STX through CRC\n"
        "builtin_interfaces/Time stamp  # host receive time\n"
        "uint8[] data\n"
        "uint8 measuring_mode  # config byte D: the distance mask\n"
        "int64 scan_index  # the client's unwrapped real-time scan index (-1 unknown)\n"
        "float64 t  # the scan time the client gave the scan, s\n" + _SEP + _TIME
    ),
    **RF.MSGDEFS,
}
_TOPIC_TYPES = {
    TOPIC_SCAN: "sensor_msgs/msg/LaserScan",
    TOPIC_TELEGRAM: "lms2xx_msgs/msg/Telegram",
    TOPIC_JOINTS: "sensor_msgs/msg/JointState",
    TOPIC_POSE: "geometry_msgs/msg/PoseStamped",
    TOPIC_TF: "tf2_msgs/msg/TFMessage",
    TOPIC_TF_STATIC: "tf2_msgs/msg/TFMessage",
    TOPIC_ROBOT_DESCRIPTION: "std_msgs/msg/String",
}


class RecordingError(ValueError):
    """A recording or bag that cannot be read or written; the message names the file."""


def _stamp(t: float) -> dict[str, int]:
    ns = round(t * 1e9)
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def _stamp_ns(ns: int) -> dict[str, int]:
    return {"sec": ns // 1_000_000_000, "nanosec": ns % 1_000_000_000}


def _seconds(stamp: Any) -> float:
    return float(stamp.sec) + float(stamp.nanosec) * 1e-9


def _pose_to_msg(pose: np.ndarray) -> dict[str, Any]:
    tf = RF.odom_transform(pose)
    return {
        "position": {"x": float(pose[0]), "y": float(pose[1]), "z": float(pose[2])},
        "orientation": dict(zip("xyzw", tf.rotation, strict=True)),
    }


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
    fixed by the first scan (its host receive time, else the wall clock, minus its device time);
    a source whose times are epoch times already (the client's host clock) gets origin 0.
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

    def set_origin(self, block: ScanBlock, host: float | None) -> int:
        """Fix the clock origin from the first scan (see the class docstring); returns it."""
        if self.origin_ns is None:
            t0 = float(block.t[0])
            if block.meta.get("clock") == "host" or t0 > 1e8:
                self.origin_ns = 0  # already epoch seconds
            else:
                wall = host if host is not None else time.time()
                self.origin_ns = round(wall * 1e9) - round(t0 * 1e9)
        return self.origin_ns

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


class Recorder:
    """Write scans to an MCAP file (ROS 2 message encoding), append-only.

    Parameters
    ----------
    path : str or Path
        A new `.mcap` file (an existing file is never overwritten: nothing recorded is lost).
    flush_interval : float
        Seconds between flushes of the chunk in progress (a background thread); a crash loses at
        most this much.
    chunk_size : int
        Bytes per MCAP chunk (zstd-compressed) before one is closed anyway.
    metadata : dict, optional
        Strings stored as the file's 'workbench' metadata record (device, config, command).
    joint_states : bool
        Write the turret's pan/tilt as JointState (False for a bare LMS, whose pan/tilt are 0).
    frame_id : str
        The LaserScan frame.
    mount, robot_description, origin_ns :
        As for `RosEncoder` (`self.encoder`): the frames on /tf, the URDF on /robot_description,
        the clock origin.
    listeners : list of callables, optional
        Each gets every `Encoded` message written (a live view shows what is recorded).
    """

    def __init__(
        self,
        path: str | Path,
        *,
        flush_interval: float = 1.0,
        chunk_size: int = 64 * 1024,
        metadata: dict[str, Any] | None = None,
        joint_states: bool = True,
        frame_id: str = RF.FRAME_LASER,
        mount: Mount | None = None,
        robot_description: str | None = None,
        listeners: list[Any] | None = None,
        origin_ns: int | None = None,
    ) -> None:
        from mcap.writer import CompressionType, Writer

        self.path = Path(path)
        if self.path.suffix.lower() != ".mcap":
            msg = f"{self.path}: a recording is an .mcap file"
            raise RecordingError(msg)
        self.path.parent.mkdir(parents=True, exist_ok=True)
        try:
            self._fh: BinaryIO = open(self.path, "xb")
        except FileExistsError as err:
            msg = f"{self.path}: exists already; a recording is never overwritten (choose another --out)"
            raise RecordingError(msg) from err
        self.encoder = RosEncoder(
            mount=mount,
            robot_description=robot_description,
            joint_states=joint_states,
            frame_id=frame_id,
            origin_ns=origin_ns,
        )
        self._clock_written = False
        self.listeners = list(listeners or [])
        self.flush_interval = flush_interval
        # chunks are closed here, between message groups (`_group_done`), never by the writer
        # in the middle of one: a file cut after any chunk holds whole scans only
        self.chunk_size = chunk_size
        self._writer = Writer(self._fh, chunk_size=2**62, compression=CompressionType.ZSTD)
        self._writer.start(profile="ros2", library="turret-workbench drivers.recording")
        mount_ = self.encoder.mount
        meta = {
            "format": FORMAT,
            "mount": json.dumps({"d0": mount_.d0, "d1": mount_.d1, "d2": mount_.d2}),
            **{k: v if isinstance(v, str) else json.dumps(v) for k, v in (metadata or {}).items()},
        }
        self._writer.add_metadata("workbench", meta)
        self._schemas: dict[tuple[str, str], int] = {}
        self._channels: dict[str, int] = {}
        self._lock = threading.Lock()
        self._pending = 0  # message bytes in the chunk in progress
        self._last_flush = time.monotonic()
        self._dirty = False
        self._closed = False
        self.scans = 0
        for message in self.encoder.static():
            self._put(message)
        self._writer.flush()
        self._stop = threading.Event()
        self._flusher = threading.Thread(
            target=self._flush_loop, name="recorder-flush", daemon=True
        )
        self._flusher.start()

    def __enter__(self) -> Recorder:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def joint_states(self) -> bool:
        return self.encoder.joint_states

    @property
    def topics(self) -> list[str]:
        """The topics written so far."""
        return sorted(self._channels)

    @property
    def frame_id(self) -> str:
        return self.encoder.frame_id

    def _flush_loop(self) -> None:
        while not self._stop.wait(self.flush_interval / 2):
            self.flush()

    def flush(self) -> None:
        """Close the chunk in progress and hand everything to the operating system."""
        with self._lock:
            if self._dirty and not self._closed:
                self._flush_locked()

    def _flush_locked(self) -> None:
        self._writer.flush()
        self._pending = 0
        self._dirty = False
        self._last_flush = time.monotonic()

    def _group_done(self) -> None:
        """One scan's messages are in: close the chunk when it is full or half a flush
        interval old (the flusher thread covers a source that pauses)."""
        self._dirty = True
        if (
            self._pending >= self.chunk_size
            or time.monotonic() - self._last_flush >= self.flush_interval / 2
        ):
            self._flush_locked()

    def _announce(self, topic: str, datatype: str, channel_id: int, schema_id: int) -> None:
        """A metadata record (outside the chunks) naming the channel: a reader still decodes
        its messages when the chunk holding the channel record is damaged."""
        self._writer.add_metadata(
            _CHANNEL_METADATA,
            {
                "id": str(channel_id),
                "topic": topic,
                "schema": datatype,
                "schema_id": str(schema_id),
                "encoding": "cdr",
            },
        )

    def _put(self, m: Any) -> None:
        if m.topic not in self._channels:  # schema and channel go into the chunk before the message
            key = (m.schema_name, m.schema_encoding)
            if key not in self._schemas:
                self._schemas[key] = self._writer.register_schema(
                    m.schema_name, m.schema_encoding, m.schema
                )
            self._channels[m.topic] = self._writer.register_channel(
                m.topic, m.message_encoding, self._schemas[key]
            )
            if m.schema_encoding == "ros2msg" and m.schema_name in MSGDEFS:
                self._announce(m.topic, m.schema_name, self._channels[m.topic], self._schemas[key])
        self._pending += len(m.data)
        self._writer.add_message(
            self._channels[m.topic],
            log_time=m.log_ns,
            data=m.data,
            publish_time=m.log_ns,
            sequence=m.sequence,
        )
        for listener in self.listeners:
            listener(m)

    def put(self, messages: Any) -> None:
        """Write already encoded messages: `self.encoder.scans(...)` (what `write` does), or
        anything with the fields of `Encoded`, e.g. the Foxglove map channels of
        `workbench.io.foxglove`."""
        with self._lock:
            if self._closed:
                msg = f"{self.path}: the recorder is closed"
                raise RecordingError(msg)
            if not self._clock_written and self.encoder.origin_ns is not None:
                # before the chunk of the first scan: a reader meets it first
                origin = str(self.encoder.origin_ns)
                self._writer.add_metadata(CLOCK_METADATA, {"origin_ns": origin})
                self._clock_written = True
            for m in messages:
                self._put(m)
                if m.topic == TOPIC_SCAN:
                    self.scans += 1
            self._group_done()  # whole batches only: a chunk never splits a scan's messages

    def write(
        self,
        block: ScanBlock,
        *,
        telegram: tuple[bytes, float] | None = None,
        measuring_mode: int = 0,
    ) -> None:
        """Record the scans of `block`; `telegram` = (raw bytes, host receive time) of a
        one-scan block from the LMS client (`LMS2xx.last_telegram`)."""
        with self._lock:
            if self._closed:
                msg = f"{self.path}: the recorder is closed"
                raise RecordingError(msg)
            messages = self.encoder.scans(block, telegram=telegram, measuring_mode=measuring_mode)
        self.put(messages)

    def close(self) -> None:
        """Finish the file (summary and footer) and close it."""
        if self._closed:
            return
        self._stop.set()
        self._flusher.join(timeout=5.0)
        with self._lock:
            self._writer.finish()
            self._closed = True
            self._fh.close()


@contextlib.contextmanager
def stream_journal(
    out: str | Path, *, metadata: dict[str, Any] | None = None, joint_states: bool = False
) -> Iterator[Recorder]:
    """A `Recorder` for scans that must outlive whatever stops their stream (Ctrl-C, a device
    lost for good, ``kill -9``): for ``out`` = ``X.mcap`` the recording itself; for any other
    output (a range log written at the end) the journal ``X.partial.mcap`` beside it, removed
    once `out` has been written inside the ``with`` block, kept otherwise (with a warning
    naming it: ``workbench replay`` gives its scans back)."""
    out = Path(out)
    path = out if out.suffix.lower() == ".mcap" else out.with_name(out.name + ".partial.mcap")
    started = time.time_ns()
    rec = Recorder(path, metadata=metadata, joint_states=joint_states)
    try:
        yield rec
    finally:
        rec.close()
        if path != out:
            written = out.exists() and out.stat().st_mtime_ns >= started - 10_000_000
            if written or rec.scans == 0:
                path.unlink(missing_ok=True)
            else:
                log.warning(
                    "%s was not written; the %d scans that arrived are in %s", out, rec.scans, path
                )


# -- reading -------------------------------------------------------------------------------


def read_recording(path: str | Path) -> Iterator[ScanBlock]:
    """Scans from a recording: our MCAP (telegrams re-decoded), a ROS 1 `.bag`, a ROS 2 bag
    directory or `.db3`, or a range log `.npz` — one-scan blocks (a range log: its scans)."""
    path = Path(path)
    if not path.exists():
        msg = f"{path}: no such recording"
        raise RecordingError(msg)
    suffix = path.suffix.lower()
    if suffix == ".npz":
        yield from load_range_log(path)
    elif suffix == ".mcap":
        yield from _read_mcap(path)
    elif path.is_dir() or suffix in (".bag", ".db3"):
        yield from import_bag(path)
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
    for group in reader.groups(meta, only=_SCAN_TOPICS):
        state["format"], state["origin_ns"] = reader.format, reader.origin_ns
        block = _group_to_block(group, parser, meta, state)
        if block is not None:
            yield block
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


class _GroupReader:
    """Message groups of an MCAP file, decoded, from `_mcap_records` (see `_read_mcap`)."""

    def __init__(self, path: Path, factory: Any) -> None:
        self.path = path
        self.factory = factory
        self.lost: list[tuple[int, int]] = []
        self.cut: int | None = None
        self.size = path.stat().st_size
        self.dropped = 0
        self.schemas: dict[int, Any] = {}
        self.channels: dict[int, Any] = {}
        self.fallback_schemas: dict[int, Any] = {}
        self.fallback_channels: dict[int, Any] = {}
        self.decoders: dict[int, Any] = {}
        self.format = FORMAT_V1  # the "workbench" metadata record's format
        self.origin_ns = 0  # epoch ns of device time 0 (CLOCK_METADATA; 0 in /1 files)

    def _channel(self, channel_id: int) -> Any:
        ch = self.channels.get(channel_id)
        if ch is None:  # its chunk was damaged: the summary's copy, or our announcement
            ch = self.fallback_channels.get(channel_id)
        return ch

    def _decoder(self, ch: Any) -> Any:
        dec = self.decoders.get(ch.id)
        if dec is None:
            schema = self.schemas.get(ch.schema_id) or self.fallback_schemas.get(ch.schema_id)
            if schema is None:
                return None
            dec = self.decoders[ch.id] = self.factory.decoder_for(ch.message_encoding, schema)
        return dec

    def groups(self, meta: dict[str, Any], only: Any = None) -> Iterator[dict[str, Any]]:
        """The message groups (one scan's messages share a sequence), only of the topics in
        `only` when given (the other channels: /tf, the URDF, Foxglove products, are passed
        over)."""
        from mcap.records import Channel, Message, Metadata, Schema

        self._load_summary()
        group: dict[str, Any] = {}
        group_seq: int | None = None
        suspect = False  # the open group touches a cut, a damaged range or an undecodable message
        gap = False  # a cut or damaged range since the open group began: the next one is suspect
        expected: frozenset[str] | None = None  # the topics of the last intact group

        def close() -> Iterator[dict[str, Any]]:
            nonlocal expected
            topics = frozenset(group)
            if suspect:
                want = expected
                if want is None:  # no intact group yet: every channel the data section defined
                    want = frozenset(
                        ch.topic
                        for ch in self.channels.values()
                        if only is None or ch.topic in only
                    )
                if not topics >= want:
                    self.dropped += 1
                    log.warning(
                        "%s: an incomplete message group (sequence %s: %s, lacks %s) next to a "
                        "cut or damaged chunk; dropped",
                        self.path,
                        group_seq,
                        ", ".join(sorted(topics)) or "nothing",
                        ", ".join(sorted(want - topics)),
                    )
                    return
            else:
                expected = topics
            yield group

        for kind, item in _mcap_records(self.path, self._chunk_starts):
            if kind == "lost":
                a, b, why = item
                self.lost.append((a, b))
                log.warning(
                    "%s: bytes %d-%d (%d bytes) are damaged (%s); skipped, replay resumes at "
                    "byte %d",
                    self.path,
                    a,
                    b,
                    b - a,
                    why,
                    b,
                )
                suspect = suspect or bool(group)
                gap = True
                continue
            if kind == "cut":
                self.cut = int(item)
                suspect = True
                continue
            record = item
            if isinstance(record, Schema):
                self.schemas[record.id] = record
            elif isinstance(record, Channel):
                self.channels[record.id] = record
            elif isinstance(record, Metadata):
                if record.name == "workbench":
                    self.format = record.metadata.get("format", FORMAT_V1)
                    meta.update({k: v for k, v in record.metadata.items() if k != "format"})
                elif record.name == CLOCK_METADATA:
                    self.origin_ns = int(record.metadata.get("origin_ns", 0))
                elif record.name == _CHANNEL_METADATA:
                    self._announced(record.metadata)
            elif isinstance(record, Message):
                known = self._channel(record.channel_id)
                if only is not None and known is not None and known.topic not in only:
                    continue
                if record.sequence != group_seq and group:
                    yield from close()
                    group = {}
                if not group:  # a new group begins
                    suspect, gap = gap, False
                group_seq = record.sequence
                ch = self._channel(record.channel_id)
                dec = None if ch is None else self._decoder(ch)
                try:
                    if dec is None:
                        msg = f"channel {record.channel_id} is not defined"
                        raise RecordingError(msg)
                    group[ch.topic] = (dec(record.data), record.log_time)
                except Exception as err:  # its definition was in a damaged chunk, or garbage
                    log.debug("%s: a message does not decode: %s", self.path, err)
                    if group:
                        suspect = True
                    else:
                        gap = True
        if group:
            yield from close()

    def _announced(self, fields: dict[str, str]) -> None:
        from mcap.records import Channel, Schema

        try:
            cid, sid, datatype = int(fields["id"]), int(fields["schema_id"]), fields["schema"]
        except (KeyError, ValueError):
            return
        if datatype in MSGDEFS:
            self.fallback_schemas.setdefault(
                sid,
                Schema(id=sid, name=datatype, encoding="ros2msg", data=MSGDEFS[datatype].encode()),
            )
        self.fallback_channels.setdefault(
            cid,
            Channel(
                id=cid,
                topic=fields.get("topic", ""),
                message_encoding=fields.get("encoding", "cdr"),
                schema_id=sid,
                metadata={},
            ),
        )

    def _load_summary(self) -> None:
        """Schemas, channels and chunk offsets from the summary of a finished file (the
        library's seeking reader); a cut or damaged summary gives none."""
        from mcap.reader import SeekingReader

        self._chunk_starts: list[int] = []
        try:
            with open(self.path, "rb") as fh:
                summary = SeekingReader(fh).get_summary()
        except Exception:  # no footer (a cut file) or a damaged summary
            return
        if summary is None:
            return
        self.fallback_schemas.update(summary.schemas)
        self.fallback_channels.update(summary.channels)
        self._chunk_starts = sorted(c.chunk_start_offset for c in summary.chunk_indexes)


#: metadata record announcing a channel outside the chunks (a damaged chunk loses its channels)
_CHANNEL_METADATA = "workbench.channel"
_MCAP_MAGIC = b"\x89MCAP0\r\n"
#: opcode, record length, message start and end time, uncompressed size, CRC: then compression
_CHUNK_FIXED = 1 + 8 + 8 + 8 + 8 + 4
_CHUNK_SIGNATURES = (b"\x04\x00\x00\x00zstd", b"\x03\x00\x00\x00lz4", b"\x00\x00\x00\x00")


def _next_chunk(view: Any, start: int, size: int, known: list[int]) -> int:
    """Offset of the next plausible chunk record at or after `start` (`size` if none): the
    next chunk the summary's index knows, or a chunk header found by its layout (opcode 0x06,
    a record length that agrees with the compression name and the data length inside)."""
    import bisect
    import struct

    best = size
    k = bisect.bisect_left(known, start)
    if k < len(known):
        best = known[k]
    for sig in _CHUNK_SIGNATURES:
        i = view.find(sig, start + _CHUNK_FIXED, best + _CHUNK_FIXED)
        while 0 <= i < best + _CHUNK_FIXED:
            s = i - _CHUNK_FIXED
            tail = i + len(sig)
            if view[s] == 0x06 and tail + 8 <= size:
                (length,) = struct.unpack_from("<Q", view, s + 1)
                (data_len,) = struct.unpack_from("<Q", view, tail)
                if length == tail + 8 + data_len - (s + 9) and s + 9 + length <= size:
                    best = min(best, s)
                    break
            i = view.find(sig, i + 1, best + _CHUNK_FIXED)
    return best


def _plausible_record(view: Any, pos: int, size: int) -> bool:
    import struct

    if pos + 9 > size:
        return pos == size
    (length,) = struct.unpack_from("<Q", view, pos + 1)
    return 0x01 <= view[pos] <= 0x0F and pos + 9 + length <= size


def _after_chunk(
    view: Any, start: int, chunk: Any, pos: int, size: int, known: list[int]
) -> int | None:
    """Where the record after an intact chunk starts, when the reader is not there: a
    damaged length field (the record's, or the data's inside it) that the chunk's CRC does
    not cover. None when the reader is where both lengths say."""
    import struct

    (length,) = struct.unpack_from("<Q", view, start + 1)
    outer = start + 9 + length
    inner = start + _CHUNK_FIXED + 4 + len(chunk.compression.encode()) + 8 + len(chunk.data)
    if outer == inner == pos:
        return None
    nxt = _next_chunk(view, start + 1, size, known)
    for cand in sorted({outer, inner}):
        if cand <= nxt and _plausible_record(view, cand, size):
            return cand
    return nxt


def _mcap_records(path: Path, known_chunks: list[int]) -> Iterator[tuple[str, Any]]:
    """The records of an MCAP file in file order, chunks broken up, surviving damage:
    ``("record", r)``; ``("lost", (start, end, why))`` for a byte range skipped (a chunk whose
    CRC or compression fails is skipped by its length; a record header that makes no sense is
    skipped to the next chunk found by `_next_chunk`); ``("cut", offset)`` when the file ends
    inside a record or without a footer (a crash or ``kill -9`` while recording).

    The library's `StreamReader` reads the records (``emit_chunks``: the chunks are opened here,
    one at a time, so a bad one does not end the iteration); only the resynchronisation after
    a damaged record header is ours.
    """
    import mmap
    import struct

    from mcap.records import Chunk, DataEnd, Footer, Message
    from mcap.stream_reader import StreamReader, breakup_chunk

    size = path.stat().st_size
    if size < len(_MCAP_MAGIC):
        if not _MCAP_MAGIC.startswith(path.read_bytes()):
            msg = f"{path}: not an MCAP recording (no MCAP magic)"
            raise RecordingError(msg)
        yield "cut", 0
        return
    with open(path, "rb") as fh, mmap.mmap(fh.fileno(), 0, access=mmap.ACCESS_READ) as view:
        pos = len(_MCAP_MAGIC)
        if view[:pos] != _MCAP_MAGIC:
            if not _plausible_record(view, pos, size) or view[pos] != 0x01:
                msg = f"{path}: not an MCAP recording (no MCAP magic)"
                raise RecordingError(msg)
            yield "lost", (0, pos, "the MCAP magic")
        chunked = False  # chunks seen: a message outside them is a damaged chunk header
        data_end = False  # the data section is over: damage after it costs no scans
        while pos < size:
            if pos + 9 > size:
                yield "cut", pos
                return
            op = view[pos]
            (length,) = struct.unpack_from("<Q", view, pos + 1)
            end = pos + 9 + length
            problem = None
            if op >= 0x80 and not 0x01 <= op & 0x7F <= 0x0F and end <= size:
                pos = end  # a user record: not ours to read (0x81-0x8F: a flipped top bit)
                continue
            if not 0x01 <= op <= 0x0F:
                problem = f"an unknown record type 0x{op:02X}"
            elif end > size:
                problem = "a record longer than the rest of the file"
            else:
                fh.seek(pos)
                try:  # the library reads the record (a chunk is not opened by it)
                    reader = StreamReader(
                        fh, skip_magic=True, emit_chunks=True, record_size_limit=size
                    )
                    record = next(reader.records)
                except Exception as err:
                    problem = f"a record that does not parse ({type(err).__name__})"
            if problem is None and isinstance(record, Chunk):
                try:
                    inner = breakup_chunk(record, validate_crc=True)
                except Exception as err:  # its CRC, zstd or a record inside it
                    problem = f"a chunk that does not open ({str(err)[:80]})"
                else:
                    chunked = True
                    for r in inner:
                        yield "record", r
                    resume = _after_chunk(view, pos, record, fh.tell(), size, known_chunks)
                    pos = end if resume is None else resume
                    continue
            elif problem is None and (
                _record_size(record) != end - pos or (chunked and isinstance(record, Message))
            ):  # e.g. a chunk whose opcode was flipped into another record type
                problem = f"a {type(record).__name__} record that does not parse"
            if problem is not None:
                if data_end:  # the summary: the data are all read
                    return
                resume = _resume_after(view, pos, size, known_chunks)
                if resume is None:  # the file ends inside this record
                    yield "cut", pos
                    return
                yield "lost", (pos, resume, problem)
                pos = resume
                continue
            if isinstance(record, DataEnd):
                data_end = True
            yield "record", record
            if isinstance(record, Footer):
                return
            pos = end
        if not data_end:
            yield "cut", size


def _record_size(record: Any) -> int:
    """The bytes `record` takes when written (opcode and length field included)."""
    from mcap.data_stream import RecordBuilder

    builder = RecordBuilder()
    record.write(builder)
    return len(builder.end())


def _resume_after(view: Any, start: int, size: int, known: list[int]) -> int | None:
    """Where to go on after the damaged record at `start`: the end its length field gives
    when a plausible record starts there and no chunk starts before it, else the next chunk.
    None when the record runs past the end of the file and no chunk follows (a cut file)."""
    import struct

    nxt = _next_chunk(view, start + 1, size, known)
    end = None
    if start + 9 <= size:
        (length,) = struct.unpack_from("<Q", view, start + 1)
        end = start + 9 + length
    if end is None or end > size:
        return None if nxt >= size else nxt
    if end <= nxt and _plausible_record(view, end, size):
        return end
    return nxt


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


# -- ROS bags ------------------------------------------------------------------------------


def import_bag(path: str | Path, *, scan_topic: str | None = None) -> Iterator[ScanBlock]:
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
        for conn, _, raw in reader.messages(connections=joints):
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
