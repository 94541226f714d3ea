"""SICK LMS2xx telegrams on the wire: the codes, the CRC16 and the framing. Pure: bytes in,
values out, no I/O.

Layout (reference `lms2xx-protocol.md` §1–3): ``STX ADR LEN_L LEN_H CMD DATA… [STATUS] CRC_L CRC_H``;
LEN counts CMD, DATA and (in replies) STATUS; the CRC runs from STX through STATUS. What the data
of a request or reply mean is `commands`', `replies`' and `measurement`'s; `parser` finds
telegrams in a byte stream.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from enum import IntEnum

import numpy as np

from drivers.lms2xx.errors import ChecksumError, ProtocolError
from workbench.errors import InputError

__all__ = [
    "ACK",
    "BAUD_CODES",
    "HOST_ADDRESS",
    "MAX_FRAME",
    "MAX_LEN",
    "NAK",
    "REPLY_FLAG",
    "STATUS_OK",
    "STX",
    "Command",
    "Control",
    "Mode",
    "Reply",
    "Telegram",
    "crc16",
    "crc16_frames",
    "crc16_reference",
    "frame",
    "parse_frame",
    "reply",
]

STX = 0x02
ACK = 0x06
NAK = 0x15
HOST_ADDRESS = 0x00
REPLY_FLAG = 0x80
#: the largest LEN accepted (401 values with real-time indices: TL p22 per [PM])
MAX_LEN = 814
#: STX, ADR, LEN (2), LEN bytes, CRC (2)
MAX_FRAME = 4 + MAX_LEN + 2
#: the status byte a healthy LMS sends (TL §8)
STATUS_OK = 0x10


class Command(IntEnum):
    """Request codes (host → LMS); the reply code is the request code + 0x80."""

    RESET = 0x10
    MODE = 0x20
    SCAN = 0x30
    STATUS = 0x31
    ERRORS = 0x32
    TYPE = 0x3A
    VARIANT = 0x3B
    READ_CONFIG = 0x74
    WRITE_CONFIG = 0x77


class Reply(IntEnum):
    """Reply codes (LMS → host)."""

    POWER_ON = 0x90
    RESET = 0x91
    NOT_ACKNOWLEDGED = 0x92
    MODE = 0xA0
    MEASUREMENT = 0xB0
    STATUS = 0xB1
    ERRORS = 0xB2
    TYPE = 0xBA
    VARIANT = 0xBB
    CONFIG = 0xF4
    CONFIG_WRITTEN = 0xF7


class Mode(IntEnum):
    """Operating modes of the `20` command (the baud rates are modes too)."""

    INSTALLATION = 0x00
    CONTINUOUS = 0x24
    REQUEST = 0x25
    PARTIAL = 0x2A
    BAUD_38400 = 0x40
    BAUD_19200 = 0x41
    BAUD_9600 = 0x42
    BAUD_500000 = 0x48


class Control(IntEnum):
    """Single bytes sent outside frames."""

    ACK = ACK
    NAK = NAK


BAUD_CODES = {38400: 0x40, 19200: 0x41, 9600: 0x42, 500000: 0x48}


# -- CRC16 ----------------------------------------------------------------------------------


def crc16_reference(data: bytes | bytearray | memoryview) -> int:
    """The SICK routine exactly as the manuals print it (slow; the oracle for `crc16`)."""
    crc = 0
    prev = 0
    for cur in bytes(data):
        if crc & 0x8000:
            crc = ((crc & 0x7FFF) << 1) ^ 0x8005
        else:
            crc = (crc << 1) & 0xFFFF
        crc ^= (prev << 8) | cur
        prev = cur
    return crc


def _crc_table(n_rows: int) -> np.ndarray:
    # The routine is linear over GF(2): crc = Σ x^(L-1-n)·(d[n-1]·x^8 + d[n]) mod P with
    # P = x^16 + 0x8005. So byte value b at k places from the end contributes
    # b·x^k (as "cur") + b·x^(k+7) (as "prev" of the next byte, absent for the last byte).
    powers = np.empty((n_rows + 8, 256), dtype=np.uint32)
    v = np.arange(256, dtype=np.uint32)
    for k in range(n_rows + 8):
        powers[k] = v
        high = (v & 0x8000) != 0
        v = ((v << 1) & 0xFFFF) ^ np.where(high, 0x8005, 0).astype(np.uint32)
    table = powers[:n_rows].copy()
    table[1:] ^= powers[8 : n_rows + 7]
    return table.astype(np.uint16).ravel()


_CRC_ROWS = MAX_FRAME + 64
_CRC_TABLE = _crc_table(_CRC_ROWS)
#: index base of each byte position: the last byte uses row 0
_CRC_BASE = (np.arange(_CRC_ROWS, dtype=np.intp)[::-1] * 256).copy()


def crc16(data: bytes | bytearray | memoryview) -> int:
    """The LMS2xx CRC16 (CRC16_GEN_POL 0x8005, no init, no final XOR, two-byte window).

    Parameters
    ----------
    data : bytes
        Everything from STX through the status byte (the CRC itself excluded).

    Returns
    -------
    int
        0 … 0xFFFF; on the wire as ``crc & 0xFF, crc >> 8``.

    Examples
    --------
    >>> hex(crc16(b"123456789"))
    '0xa656'
    """
    n = len(data)
    if n < 24 or n > _CRC_ROWS:
        return crc16_reference(data)
    d = np.frombuffer(data, dtype=np.uint8)
    return int(np.bitwise_xor.reduce(_CRC_TABLE[_CRC_BASE[-n:] + d]))


def crc16_frames(
    buf: bytes | bytearray | memoryview, starts: np.ndarray, lengths: np.ndarray
) -> np.ndarray:
    """`crc16` of many frames of one buffer in a few numpy passes (the parser's fast path).

    Parameters
    ----------
    buf : bytes
    starts, lengths : (k,) int — frame j is ``buf[starts[j] : starts[j] + lengths[j]]`` (STX
        through the status byte, the CRC excluded), 1 ≤ length ≤ MAX_FRAME.

    Returns
    -------
    (k,) uint16 — each frame's CRC, equal to ``crc16(frame)``. Frames of one length are done
    together: a (frames, length) gather of the position-and-byte table, XOR-reduced per row.
    """
    d = np.frombuffer(buf, dtype=np.uint8)
    starts = np.asarray(starts, dtype=np.intp)
    lengths = np.asarray(lengths, dtype=np.intp)
    if starts.size == 0:
        return np.empty(0, dtype=np.uint16)
    lo, hi = int(lengths.min()), int(lengths.max())
    if lo < 1 or hi > _CRC_ROWS:
        msg = f"crc16_frames: frame lengths must be 1 … {_CRC_ROWS}, got {lo} … {hi}"
        raise InputError(msg)
    if lo == hi:  # the stream's telegrams: one gather for all
        return _crc_rows(d, starts, lo)
    out = np.empty(starts.size, dtype=np.uint16)
    for n in np.unique(lengths):
        sel = np.flatnonzero(lengths == n)
        out[sel] = _crc_rows(d, starts[sel], int(n))
    return out


def _crc_rows(d: np.ndarray, starts: np.ndarray, n: int) -> np.ndarray:
    """CRCs of the frames of length n at `starts` of the byte array d."""
    table_index = _CRC_BASE[-n:] + d[starts[:, None] + _CRC_OFFSETS[:n]]
    return np.bitwise_xor.reduce(_CRC_TABLE[table_index], axis=1)


_CRC_OFFSETS = np.arange(_CRC_ROWS, dtype=np.intp)


# -- frames ---------------------------------------------------------------------------------


def frame(
    command: int, data: bytes = b"", *, address: int = HOST_ADDRESS, status: int | None = None
) -> bytes:
    """One telegram: STX, address, LEN, command, data, optional status, CRC.

    Requests (host → LMS) use address 0x00 and no status; replies use ``0x80 | address`` and a
    status byte (`reply`).

    Examples
    --------
    >>> frame(0x20, b"\\x24").hex(" ")
    '02 00 02 00 20 24 34 08'
    """
    if not 0 <= command <= 0xFF or not 0 <= address <= 0xFF:
        msg = f"command and address must be bytes, got command={command!r} address={address!r}"
        raise InputError(msg)
    body = bytes((command,)) + bytes(data) + (b"" if status is None else bytes((status,)))
    if len(body) > MAX_LEN:
        msg = f"telegram too long: LEN {len(body)} > {MAX_LEN}"
        raise InputError(msg)
    head = bytes((STX, address)) + struct.pack("<H", len(body)) + body
    return head + struct.pack("<H", crc16(head))


def reply(
    command: int, data: bytes = b"", *, status: int = STATUS_OK, address: int = REPLY_FLAG
) -> bytes:
    """A reply telegram as the LMS sends it (address 0x80, status byte)."""
    return frame(command, data, address=address, status=status)


@dataclass(frozen=True, slots=True)
class Telegram:
    """One framed telegram.

    address : int — 0x00 for requests, 0x80 | address for replies.
    command : int — request or reply code.
    data : bytes — the bytes between the command and the status (or the CRC, in requests).
    status : int or None — the status byte of a reply (`decode_status_byte`).
    raw : bytes — the exact wire bytes, STX through CRC.
    """

    address: int
    command: int
    data: bytes
    status: int | None
    raw: bytes

    @property
    def is_reply(self) -> bool:
        return bool(self.address & REPLY_FLAG)

    def __repr__(self) -> str:
        status = "" if self.status is None else f" status=0x{self.status:02X}"
        return f"Telegram(0x{self.command:02X}, {len(self.data)} data bytes{status})"


def parse_frame(raw: bytes) -> Telegram:
    """Check and split one complete telegram; raises `ProtocolError` / `ChecksumError`
    naming the byte offset and the value found."""
    raw = bytes(raw)
    if len(raw) < 7:
        msg = f"telegram too short: {len(raw)} bytes ({raw.hex(' ')}), a frame has at least 7"
        raise ProtocolError(msg)
    if raw[0] != STX:
        msg = f"byte 0: expected STX 0x02, got 0x{raw[0]:02X}"
        raise ProtocolError(msg)
    length = raw[2] | raw[3] << 8
    if length != len(raw) - 6:
        msg = f"bytes 2-3: LEN {length} does not match the {len(raw)}-byte frame (LEN should be {len(raw) - 6})"
        raise ProtocolError(msg)
    want = crc16(raw[:-2])
    got = raw[-2] | raw[-1] << 8
    if want != got:
        msg = f"byte {len(raw) - 2}: CRC 0x{got:04X} received, 0x{want:04X} computed over {raw[:8].hex(' ')}…"
        raise ChecksumError(msg)
    return _split(raw, has_status=bool(raw[1] & REPLY_FLAG))


def _split(raw: bytes, *, has_status: bool) -> Telegram:
    end = len(raw) - 2
    if has_status:
        return Telegram(raw[1], raw[4], raw[5 : end - 1], raw[end - 1], raw)
    return Telegram(raw[1], raw[4], raw[5:end], None, raw)
