"""The records of an MCAP file in file order, surviving damage (`_mcap_records`): a chunk whose
CRC or compression fails is skipped by its length, a record header that makes no sense is
skipped to the next chunk found by its layout, a file cut by a crash ends with a "cut".
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path
from typing import Any

from drivers.recording.schema import RecordingError

__all__: list[str] = []  # helpers of the other modules of the package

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
