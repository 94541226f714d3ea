"""The message groups of an MCAP recording (one scan's messages share a ``sequence``), decoded,
from `records._mcap_records` (`_GroupReader`): channels whose chunk was damaged are decoded
from the summary's copy or the writer's announcement, and a group next to a cut or a damaged
chunk that lacks a topic of the last intact group is dropped.
"""

from __future__ import annotations

import logging
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from drivers.recording.records import _mcap_records
from drivers.recording.schema import (
    _CHANNEL_METADATA,
    CLOCK_METADATA,
    FORMAT_V1,
    MSGDEFS,
    RecordingError,
)

__all__: list[str] = []  # helpers of the other modules of the package

#: the recording's logger under the name it has always had (the CLI prints it, users filter on it)
log = logging.getLogger("drivers.recording")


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
                    if group:  # stamped with the previous origin (the writer closed its chunk)
                        yield from close()
                        group = {}
                    try:
                        self.origin_ns = int(record.metadata.get("origin_ns", 0))
                    except ValueError:
                        log.warning(
                            "%s: the clock origin %r is not a number; 0 used",
                            self.path,
                            record.metadata.get("origin_ns"),
                        )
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
                try:  # a damaged schema fails in the decoder factory, a damaged message here
                    dec = None if ch is None else self._decoder(ch)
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
