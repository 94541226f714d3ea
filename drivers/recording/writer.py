"""Scans → an MCAP file (`Recorder`), append-only: messages from `encoder.RosEncoder`, chunks
closed between whole scans and flushed at least every second, so a file cut by ``kill -9``
replays up to its last complete chunk; `stream_journal` keeps the scans of a stream that is cut.
"""

from __future__ import annotations

import contextlib
import json
import logging
import threading
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any, BinaryIO

from drivers import ros_frames as RF
from drivers.recording.encoder import RosEncoder
from drivers.recording.schema import (
    _CHANNEL_METADATA,
    CLOCK_METADATA,
    FORMAT,
    MSGDEFS,
    TOPIC_SCAN,
    RecordingError,
    offered_qos_profiles,
)
from workbench.geometry import Mount
from workbench.scan import ScanBlock

__all__ = [
    "Recorder",
    "stream_journal",
]

#: the recording's logger under the name it has always had (the CLI prints it, users filter on it)
log = logging.getLogger("drivers.recording")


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
        self._clock_written: int | None = None  # the origin of the last clock record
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
        self._last_log = 0  # the latest log time written, epoch ns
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
                m.topic,
                m.message_encoding,
                self._schemas[key],
                metadata={"offered_qos_profiles": offered_qos_profiles(m.topic)},
            )
            if m.schema_encoding == "ros2msg" and m.schema_name in MSGDEFS:
                self._announce(m.topic, m.schema_name, self._channels[m.topic], self._schemas[key])
        self._pending += len(m.data)
        log_ns = m.log_ns
        if m.topic.startswith("/map/") and self._last_log:
            # a map product is logged when it is written, at the latest log time before it:
            # made on its own thread from scans already recorded, it would otherwise log a time
            # later scans precede (its data time is its header stamp)
            log_ns = self._last_log
        self._last_log = max(self._last_log, log_ns)
        self._writer.add_message(
            self._channels[m.topic],
            log_time=log_ns,
            data=m.data,
            publish_time=log_ns,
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
            origin = self.encoder.origin_ns
            if origin is not None and origin != self._clock_written:
                # before the chunk of the scans it stamps: a reader meets it first (the chunk
                # in progress, stamped with the previous origin, goes out before it)
                if self._clock_written is not None and self._dirty:
                    self._flush_locked()
                self._writer.add_metadata(CLOCK_METADATA, {"origin_ns": str(origin)})
                self._clock_written = origin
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
