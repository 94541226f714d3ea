"""The incremental SICK LMS2xx telegram parser: bytes in any chunking → `telegram.Telegram`s
and ACK/NAK events, in order, resynchronising after garbage. Pure: no I/O.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from drivers.lms2xx.telegram import (
    ACK,
    MAX_LEN,
    NAK,
    REPLY_FLAG,
    STX,
    Control,
    Telegram,
    _split,
    crc16,
    crc16_frames,
)
from workbench import switches

__all__ = ["ParserCounters", "TelegramParser"]


@dataclass
class ParserCounters:
    """What the parser saw since it was made (cumulative over `reset`)."""

    good: int = 0  # complete telegrams with a valid CRC
    crc_failures: int = 0  # complete candidates whose CRC did not match
    bad_headers: int = 0  # STX followed by an impossible address, length or command
    incomplete: int = 0  # candidates cut off at the end of the input (`flush`)
    bytes_skipped: int = 0  # bytes that belong to no telegram and are no ACK/NAK event
    resyncs: int = 0  # candidates dropped: the parser stepped one byte on and rescanned
    acks: int = 0
    naks: int = 0

    def as_dict(self) -> dict[str, int]:
        return dict(self.__dict__)


#: buffers from this size on get their frames' CRCs in one call (`TelegramParser._frame_crcs`)
_BATCH_BYTES = 512


class TelegramParser:
    """Incremental framer: bytes in any chunking → telegrams and ACK/NAK events, in order.

    On a bad header, length or CRC it drops one byte and rescans, so a valid telegram after
    garbage is always found; it buffers at most one frame (`MAX_FRAME` bytes). ACK/NAK bytes
    are events only at a frame boundary (start, after a telegram or an event): inside noise they
    are counted as skipped bytes.

    Parameters
    ----------
    replies : bool or None
        True: accept LMS replies (address 0x80–0x8F, with a status byte; command ≥ 0x80).
        False: accept host requests (address 0x00–0x0F, no status; command < 0x80).
        None: both, the address deciding.
    events : bool
        Report ACK/NAK as `Control` items; otherwise only count them.

    Examples
    --------
    >>> p = TelegramParser()
    >>> [t for t in p.feed(bytes.fromhex("06 02 80 03 00 A0 00 10 16 0A"))]
    [<Control.ACK: 6>, Telegram(0xA0, 1 data bytes status=0x10)]
    """

    def __init__(self, *, replies: bool | None = True, events: bool = True) -> None:
        self.replies = replies
        self.events = events
        self.counters = ParserCounters()
        self._buf = bytearray()
        self._synced = True
        if replies is not False and switches.enabled(switches.LMS2XX):
            from drivers.lms2xx import _kernels

            _kernels.warm()  # not in the middle of a transaction's timeout

    @property
    def buffered(self) -> int:
        """Bytes held for an incomplete candidate (≤ MAX_FRAME)."""
        return len(self._buf)

    @property
    def pending(self) -> bool:
        """An STX with a plausible header is waiting for the rest of its frame."""
        return len(self._buf) >= 4 and self._header_ok(self._buf, 0) is True

    def reset(self) -> None:
        """Forget buffered bytes (e.g. after flushing the port); counters are kept."""
        self._buf.clear()
        self._synced = True

    def _header_ok(self, buf: bytearray, i: int) -> bool | None:
        """True plausible, False impossible, None needs more bytes."""
        n = len(buf) - i
        if n < 2:
            return None
        adr = buf[i + 1]
        is_reply = bool(adr & REPLY_FLAG)
        if adr & 0x70 or (self.replies is not None and is_reply != self.replies):
            return False
        if n < 4:
            return None
        length = buf[i + 2] | buf[i + 3] << 8
        if length < (2 if is_reply else 1) or length > MAX_LEN:
            return False
        if n < 5:
            return None
        return bool(buf[i + 4] & 0x80) == is_reply

    def feed(self, chunk: bytes | bytearray | memoryview) -> list[Telegram | Control]:
        """Add received bytes; return the telegrams and events completed by them, in order."""
        buf = self._buf
        buf += chunk
        return self._scan(final=False)

    def flush(self) -> list[Telegram | Control]:
        """End of input (or a silence longer than the LMS's 14 ms byte gap): a candidate still
        waiting for bytes is given up, and what follows its STX is scanned again."""
        return self._scan(final=True)

    def _emit_controls(self, segment: bytes | bytearray, out: list[Telegram | Control]) -> None:
        c = self.counters
        if not segment:
            return
        if not self._synced:
            c.bytes_skipped += len(segment)
            return
        # leading ACK/NAK bytes at a boundary are events; the first other byte loses sync
        k = 0
        for b in segment:
            if b == ACK or b == NAK:
                k += 1
                if b == ACK:
                    c.acks += 1
                else:
                    c.naks += 1
                if self.events:
                    out.append(Control(b))
            else:
                break
        if k < len(segment):
            c.bytes_skipped += len(segment) - k
            self._synced = False

    def _frame_crcs(self) -> dict[int, int]:
        """CRCs of the complete frames back to back from the buffer's first STX (the common
        case: a stream of telegrams) in one call — the compiled `_kernels.frame_crcs`, or
        `crc16_frames` — as {start: crc}. Only a guess at where frames are: `_scan` decides,
        and computes any other CRC itself."""
        buf = self._buf
        if switches.enabled(switches.LMS2XX):
            from drivers.lms2xx import _kernels

            starts, crcs = _kernels.frame_crcs(np.frombuffer(buf, np.uint8), STX, MAX_LEN)
            return dict(zip(starts.tolist(), crcs.tolist(), strict=True))
        n = len(buf)
        starts, lengths = [], []
        i = buf.find(STX)
        while 0 <= i and i + 4 <= n:
            length = buf[i + 2] | buf[i + 3] << 8
            end = i + 6 + length
            if end > n or length > MAX_LEN:
                break
            starts.append(i)
            lengths.append(length + 4)
            i = end if end < n and buf[end] == STX else buf.find(STX, end)
        if len(starts) < 2:
            return {}
        return dict(zip(starts, crc16_frames(buf, starts, lengths).tolist(), strict=True))

    def _scan(self, *, final: bool) -> list[Telegram | Control]:
        buf = self._buf
        c = self.counters
        out: list[Telegram | Control] = []
        pos = 0
        n = len(buf)
        # a stream (at least a B0 telegram's worth): every CRC in one call
        crcs = self._frame_crcs() if n >= _BATCH_BYTES else {}
        while pos < n:
            i = buf.find(STX, pos)
            if i < 0:
                self._emit_controls(buf[pos:], out)
                pos = n
                break
            if i > pos:
                self._emit_controls(buf[pos:i], out)
            pos = i
            ok = self._header_ok(buf, i)
            if ok is None or (ok and n - i < 6 + (buf[i + 2] | buf[i + 3] << 8)):
                if not final:
                    break  # wait for the rest of the header or frame
                c.incomplete += 1
                ok = False
            elif ok:
                length = buf[i + 2] | buf[i + 3] << 8
                end = i + 6 + length
                raw = bytes(buf[i:end])
                crc = crcs.get(i)
                if (crc16(raw[:-2]) if crc is None else crc) == (raw[-2] | raw[-1] << 8):
                    c.good += 1
                    out.append(_split(raw, has_status=bool(raw[1] & REPLY_FLAG)))
                    self._synced = True
                    pos = end
                    continue
                c.crc_failures += 1
                ok = False
            else:
                c.bad_headers += 1
            # drop the STX and rescan from the next byte
            c.resyncs += 1
            c.bytes_skipped += 1
            self._synced = False
            pos = i + 1
        del buf[:pos]
        return out
