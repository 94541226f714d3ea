"""SICK LMS2xx telegrams: the CRC16, framing, request builders, reply decoders and an incremental
parser that resynchronises after garbage. Pure: bytes in, values out, no I/O.

Layout (reference `lms2xx-protocol.md` §1–3): ``STX ADR LEN_L LEN_H CMD DATA… [STATUS] CRC_L CRC_H``;
LEN counts CMD, DATA and (in replies) STATUS; the CRC runs from STX through STATUS. Ranges leave
the decoder in metres (``value / 100.0`` in cm units, ``value / 1000.0`` in mm), special codes
(≥ mask − 8) as NaN with the code kept.
"""

from __future__ import annotations

import os
import struct
from dataclasses import dataclass, field, replace
from enum import IntEnum
from types import ModuleType
from typing import NamedTuple

import numpy as np

from drivers.lms2xx.errors import ChecksumError, ProtocolError

__all__ = [
    "ACK",
    "BAUD_CODES",
    "BAUD_WORDS",
    "MAX_FRAME",
    "MAX_LEN",
    "NAK",
    "STX",
    "VARIANT_BY_COUNT",
    "Command",
    "ConfigBlock",
    "Control",
    "DeviceStatus",
    "MeasurementTelegram",
    "Mode",
    "ParserCounters",
    "Reply",
    "StatusByte",
    "Telegram",
    "TelegramParser",
    "crc16",
    "crc16_frames",
    "crc16_reference",
    "decode_config",
    "decode_config_written",
    "decode_errors",
    "decode_measurement",
    "decode_mode_reply",
    "decode_status",
    "decode_status_byte",
    "decode_type",
    "decode_variant_reply",
    "distance_mask",
    "encode_measurement",
    "encode_ranges",
    "frame",
    "parse_frame",
    "reply",
    "request_baud",
    "request_continuous",
    "request_errors",
    "request_installation_mode",
    "request_mode",
    "request_partial_continuous",
    "request_read_config",
    "request_reset",
    "request_scan",
    "request_status",
    "request_stop_continuous",
    "request_type",
    "request_variant",
    "request_write_config",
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
#: the baud word of the B1 status (offsets 116–117; TL p56 per [PM])
BAUD_WORDS = {9600: 0x8067, 19200: 0x8033, 38400: 0x8019, 500000: 0x8001}
_BAUD_BY_WORD = {w: b for b, w in BAUD_WORDS.items()}
#: the number of values of a complete scan identifies the variant (fov_deg, resolution_deg)
VARIANT_BY_COUNT = {
    181: (180, 1.0),
    361: (180, 0.5),
    101: (100, 1.0),
    201: (100, 0.5),
    401: (100, 0.25),
}
_UNITS_BY_BITS = {0: "cm", 1: "mm"}
_SCALE = {"cm": 100.0, "mm": 1000.0}
#: measuring mode (config byte D) → distance mask (TK `_extractSickMeasurementValues`, [RL])
_MASKS = {
    0x00: 0x1FFF,
    0x01: 0x1FFF,
    0x02: 0x1FFF,
    0x03: 0x3FFF,
    0x04: 0x3FFF,
    0x05: 0x7FFF,
    0x06: 0x7FFF,
    0x0F: 0xFFFF,
}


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
        raise ValueError(msg)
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
        raise ValueError(msg)
    body = bytes((command,)) + bytes(data) + (b"" if status is None else bytes((status,)))
    if len(body) > MAX_LEN:
        msg = f"telegram too long: LEN {len(body)} > {MAX_LEN}"
        raise ValueError(msg)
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


# -- requests -------------------------------------------------------------------------------


def request_reset() -> bytes:
    """`10`: reboot; the LMS answers 91, then 90 + its ID at 9600 baud."""
    return frame(Command.RESET)


def request_mode(mode: int, password: bytes | str = b"") -> bytes:
    """`20 mm [password]`: operating mode or baud rate (`Mode`)."""
    pw = password.encode("ascii") if isinstance(password, str) else bytes(password)
    return frame(Command.MODE, bytes((int(mode),)) + pw)


def request_installation_mode(password: str = "SICK_LMS") -> bytes:
    """`20 00 'SICK_LMS'`: installation mode, needed before writing the configuration."""
    if len(password) != 8:
        msg = f"the installation password has 8 characters ('SICK_' + 3 letters of the type), got {password!r}"
        raise ValueError(msg)
    return request_mode(Mode.INSTALLATION, password)


def request_continuous() -> bytes:
    """`20 24`: stream every complete scan."""
    return request_mode(Mode.CONTINUOUS)


def request_stop_continuous() -> bytes:
    """`20 25`: values only on request (the power-on mode)."""
    return request_mode(Mode.REQUEST)


def request_partial_continuous() -> bytes:
    """`20 2A`: stream every mirror turn as its own partial scan (count word bit 13)."""
    return request_mode(Mode.PARTIAL)


def request_baud(baud: int) -> bytes:
    """`20 40/41/42/48`: 38400, 19200, 9600 or 500000 baud (answered at the old rate)."""
    if baud not in BAUD_CODES:
        msg = f"the LMS2xx supports 9600, 19200, 38400 or 500000 baud, got {baud!r}"
        raise ValueError(msg)
    return request_mode(BAUD_CODES[baud])


def request_scan() -> bytes:
    """`30 01`: one complete scan (answered with ACK + B0)."""
    return frame(Command.SCAN, b"\x01")


def request_status() -> bytes:
    """`31`: status (B1 + 152 bytes)."""
    return frame(Command.STATUS)


def request_errors() -> bytes:
    """`32`: error list (B2 + (type, number) pairs)."""
    return frame(Command.ERRORS)


def request_type() -> bytes:
    """`3A`: type string (BA + 21 ASCII characters)."""
    return frame(Command.TYPE)


def _check_variant(fov_deg: float, res_deg: float) -> None:
    if fov_deg not in (100, 180) or res_deg not in (0.25, 0.5, 1.0):
        msg = f"variant must be 100 or 180 deg at 0.25, 0.5 or 1.0 deg, got {fov_deg!r} deg / {res_deg!r} deg"
        raise ValueError(msg)


def request_variant(fov_deg: float, res_deg: float) -> bytes:
    """`3B aa aa rr rr`: field of view in degrees and resolution in 1/100 degree."""
    _check_variant(fov_deg, res_deg)
    return frame(Command.VARIANT, struct.pack("<HH", int(fov_deg), round(res_deg * 100)))


def request_read_config() -> bytes:
    """`74`: read the configuration block (F4 + 32 or 34 bytes)."""
    return frame(Command.READ_CONFIG)


def request_write_config(config: bytes | ConfigBlock) -> bytes:
    """`77 + config`: write the configuration to EEPROM (installation mode only)."""
    raw = config.raw if isinstance(config, ConfigBlock) else bytes(config)
    if len(raw) not in (32, 34):
        msg = f"a configuration block has 32 or 34 bytes, got {len(raw)}"
        raise ValueError(msg)
    return frame(Command.WRITE_CONFIG, raw)


# -- reply decoders ------------------------------------------------------------------------


class StatusByte(NamedTuple):
    """The status byte closing every reply (TL §8)."""

    code: int  # 0 ok, 1 info, 2 warning, 3 error, 4 fatal
    device: int  # 0 LMS xx1–4, 1 LMI, 2 LMS xx6
    restart: bool
    implausible: bool
    pollution: bool

    @property
    def severity(self) -> str:
        return {0: "ok", 1: "info", 2: "warning", 3: "error", 4: "fatal"}.get(
            self.code, f"code {self.code}"
        )


def decode_status_byte(status: int) -> StatusByte:
    """Split the status byte into its named fields (0x10: ok, LMS xx6)."""
    return StatusByte(
        code=status & 0x07,
        device=(status >> 3) & 0x03,
        restart=bool(status & 0x20),
        implausible=bool(status & 0x40),
        pollution=bool(status & 0x80),
    )


def _expect(tel: Telegram, code: int, what: str, min_data: int = 0) -> None:
    if tel.command != code:
        msg = f"expected a 0x{code:02X} ({what}) reply, got 0x{tel.command:02X} ({len(tel.data)} data bytes)"
        raise ProtocolError(msg)
    if len(tel.data) < min_data:
        msg = f"0x{code:02X} ({what}) reply: {len(tel.data)} data bytes, expected at least {min_data}: {tel.data.hex(' ')}"
        raise ProtocolError(msg)


def decode_mode_reply(tel: Telegram) -> int:
    """A0: 0 accepted, 1 wrong password, 2 LMS fault."""
    _expect(tel, Reply.MODE, "operating mode", 1)
    return tel.data[0]


def decode_type(tel: Telegram) -> str:
    """BA (or the 90 power-on telegram): the type string, e.g. 'LMS200;301063;V02.06 '."""
    if tel.command not in (Reply.TYPE, Reply.POWER_ON):
        _expect(tel, Reply.TYPE, "type")
    return tel.data.decode("ascii", errors="replace")


def decode_errors(tel: Telegram) -> list[tuple[int, int]]:
    """B2: the (type, number) pairs of the error list."""
    _expect(tel, Reply.ERRORS, "errors")
    d = tel.data
    return [(d[i], d[i + 1]) for i in range(0, len(d) - 1, 2)]


def decode_variant_reply(tel: Telegram) -> tuple[bool, int, float]:
    """BB: (accepted, fov_deg, resolution_deg) — the variant now in force."""
    _expect(tel, Reply.VARIANT, "variant", 5)
    fov, res = struct.unpack_from("<HH", tel.data, 1)
    return bool(tel.data[0]), fov, res / 100.0


def decode_config_written(tel: Telegram) -> tuple[bool, bytes]:
    """F7: (accepted, the echoed configuration)."""
    _expect(tel, Reply.CONFIG_WRITTEN, "configuration written", 1)
    return bool(tel.data[0]), tel.data[1:]


@dataclass(frozen=True)
class ConfigBlock:
    """The configuration block of `74`/`77` (32 or 34 bytes; reference §3 table).

    Only the fields the workbench changes have names; everything else is kept byte for byte,
    so a read–modify–write never touches what it does not understand.
    """

    raw: bytes

    def __post_init__(self) -> None:
        if len(self.raw) not in (32, 34):
            msg = f"configuration block: expected 32 or 34 bytes, got {len(self.raw)}: {bytes(self.raw).hex(' ')}"
            raise ProtocolError(msg)
        object.__setattr__(self, "raw", bytes(self.raw))

    @property
    def blanking(self) -> int:
        return self.raw[0] | self.raw[1] << 8

    @property
    def sensitivity(self) -> int:
        return self.raw[3]

    @property
    def availability(self) -> int:
        return self.raw[4]

    @property
    def realtime_indices(self) -> bool:
        """Config C bit 1: scan and telegram indices follow the values of every B0."""
        return bool(self.raw[4] & 0x02)

    @property
    def measuring_mode(self) -> int:
        return self.raw[5]

    @property
    def units(self) -> str:
        return {0: "cm", 1: "mm"}.get(self.raw[6], f"code {self.raw[6]}")

    def with_(
        self,
        *,
        units: str | None = None,
        measuring_mode: int | None = None,
        realtime_indices: bool | None = None,
    ) -> ConfigBlock:
        """A copy with some fields changed (the rest byte for byte)."""
        b = bytearray(self.raw)
        if units is not None:
            if units not in ("cm", "mm"):
                msg = f"units must be 'cm' or 'mm', got {units!r}"
                raise ValueError(msg)
            b[6] = 0 if units == "cm" else 1
        if measuring_mode is not None:
            if measuring_mode not in _MASKS:
                msg = f"unsupported measuring mode 0x{measuring_mode:02X} (supported: {', '.join(f'0x{m:02X}' for m in _MASKS)})"
                raise ValueError(msg)
            b[5] = measuring_mode
        if realtime_indices is not None:
            b[4] = (b[4] | 0x02) if realtime_indices else (b[4] & ~0x02 & 0xFF)
        return replace(self, raw=bytes(b))


def decode_config(tel: Telegram) -> ConfigBlock:
    """F4: the configuration block."""
    _expect(tel, Reply.CONFIG, "configuration")
    return ConfigBlock(tel.data)


@dataclass(frozen=True)
class DeviceStatus:
    """The B1 status telegram (offsets per [TK] `_getSickStatus` and [RL])."""

    firmware: str
    operating_mode: int
    device_error: int
    variant_type: int
    motor_revolutions: int
    measuring_mode: int
    fov_deg: int
    resolution_deg: float
    baud: int | None
    permanent_baud: bool
    address: int
    units: str
    laser_on: bool
    boot_prom: str
    status: StatusByte
    raw: bytes = field(repr=False)


B1_DATA_BYTES = 152


def decode_status(tel: Telegram) -> DeviceStatus:
    """B1: the named fields of the status telegram (offsets count the B1 byte as 0)."""
    _expect(tel, Reply.STATUS, "status", 130)
    d = b"\xb1" + tel.data  # offsets as in the reference count the command byte

    def u16(off: int) -> int:
        return int(d[off] | d[off + 1] << 8)

    return DeviceStatus(
        firmware=d[1:8].decode("ascii", errors="replace"),
        operating_mode=d[8],
        device_error=d[9],
        variant_type=d[18],
        motor_revolutions=u16(67),
        measuring_mode=d[102],
        fov_deg=u16(107),
        resolution_deg=u16(109) / 100.0,
        baud=_BAUD_BY_WORD.get(u16(116)),
        permanent_baud=bool(d[119]),
        address=d[120],
        units={0: "cm", 1: "mm"}.get(d[122], f"code {d[122]}"),
        laser_on=bool(d[123]),
        boot_prom=d[124:131].decode("ascii", errors="replace"),
        status=decode_status_byte(tel.status if tel.status is not None else 0),
        raw=tel.raw,
    )


# -- measurements ---------------------------------------------------------------------------


def distance_mask(measuring_mode: int = 0) -> int:
    """The distance bits of a value word in a measuring mode (config byte D)."""
    try:
        return _MASKS[measuring_mode]
    except KeyError:
        hint = " (0x3F delivers reflectivity, not ranges)" if measuring_mode == 0x3F else ""
        msg = f"unsupported measuring mode 0x{measuring_mode:02X}{hint}; supported: {', '.join(f'0x{m:02X}' for m in _MASKS)}"
        raise ProtocolError(msg) from None


@dataclass(frozen=True, eq=False)
class MeasurementTelegram:
    """A decoded B0 telegram.

    ranges : (n,) float64 — metres (value / 100.0 in cm, / 1000.0 in mm); NaN for special codes.
    values : (n,) uint16 — the masked distance values in the device's units (codes included).
    codes : (n,) uint16 — the special code (≥ mask − 8) where `ranges` is NaN, 0 elsewhere.
    flags : (n,) uint16 — the bits above the mask (fields, reflector level, dazzle).
    """

    ranges: np.ndarray
    values: np.ndarray
    codes: np.ndarray
    flags: np.ndarray
    units: str
    partial: bool
    partial_index: int
    scan_index: int | None
    telegram_index: int | None
    status: int

    @property
    def n_values(self) -> int:
        return int(self.values.size)


_DECODE_TABLES: dict[tuple[int, str], tuple[np.ndarray, np.ndarray]] = {}


def _decode_tables(mask: int, units: str) -> tuple[np.ndarray, np.ndarray]:
    """For every 16-bit value word: its range in metres (NaN for a special code ≥ mask − 8)
    and its special code (0 elsewhere) — `decode_measurement` looks words up (one gather each
    instead of five passes; the same float64 division)."""
    key = (mask, units)
    tables = _DECODE_TABLES.get(key)
    if tables is None:
        values = (np.arange(0x10000, dtype=np.uint32) & mask).astype(np.uint16)
        special = values >= mask - 8
        ranges = values / _SCALE[units]
        ranges[special] = np.nan
        codes = np.where(special, values, 0).astype(np.uint16)
        ranges.flags.writeable = codes.flags.writeable = False
        tables = _DECODE_TABLES[key] = (ranges, codes)
    return tables


def decode_words(
    data: bytes, n: int, mask: int, units: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The n value words after a B0 count word: (ranges m, masked values, special codes, flag
    bits) — the reference of the compiled `_kernels.decode_words`."""
    words = np.frombuffer(data, dtype="<u2", count=n, offset=2)
    values = (words & mask).astype(np.uint16, copy=False)
    range_of, code_of = _decode_tables(mask, units)
    ranges = range_of.take(words)  # = values / scale, NaN for the special codes
    codes = code_of.take(words)  # the special code, 0 elsewhere
    shift = mask.bit_length()
    flags = (words >> shift).astype(np.uint16) if shift < 16 else np.zeros(n, np.uint16)
    return ranges, values, codes, flags


def decode_measurement(tel: Telegram, *, measuring_mode: int = 0) -> MeasurementTelegram:
    """B0: count word, values (masked by the measuring mode), optional real-time indices.

    Parameters
    ----------
    tel : Telegram
        A B0 reply.
    measuring_mode : int
        Config byte D (`ConfigBlock.measuring_mode`): 0–2 13 bits, 3–4 14, 5–6 15, 0x0F 16.

    Raises
    ------
    ProtocolError
        Not a B0, or LEN disagrees with the count word, or the unit bits are unknown.
    """
    if tel.command != Reply.MEASUREMENT:
        msg = f"expected a B0 measurement, got 0x{tel.command:02X}"
        raise ProtocolError(msg)
    data = tel.data
    if len(data) < 2:
        msg = f"B0 telegram without a count word ({len(data)} data bytes)"
        raise ProtocolError(msg)
    cw = data[0] | data[1] << 8
    n = cw & 0x3FF
    extra = len(data) - 2 - 2 * n
    if extra not in (0, 2):
        msg = (
            f"B0 telegram: count word 0x{cw:04X} says {n} values ({2 + 2 * n} data bytes"
            f" or {4 + 2 * n} with real-time indices), the telegram carries {len(data)}"
        )
        raise ProtocolError(msg)
    unit_bits = cw >> 14
    if unit_bits not in _UNITS_BY_BITS:
        msg = f"B0 count word 0x{cw:04X}: unit bits {unit_bits} (only cm = 0 and mm = 1 are known)"
        raise ProtocolError(msg)
    units = _UNITS_BY_BITS[unit_bits]
    mask = distance_mask(measuring_mode)
    if _WARM:  # the compiled decoder (`_kernels.decode_words`), else the tables
        ranges, values, codes, flags = _kernels_mod().decode_words(
            np.frombuffer(data, np.uint8), n, mask, _SCALE[units]
        )
    else:
        ranges, values, codes, flags = decode_words(data, n, mask, units)
    return MeasurementTelegram(
        ranges=ranges,
        values=values,
        codes=codes,
        flags=flags,
        units=units,
        partial=bool(cw & 0x2000),
        partial_index=(cw >> 11) & 0x3,
        scan_index=data[-2] if extra else None,
        telegram_index=data[-1] if extra else None,
        status=tel.status if tel.status is not None else 0,
    )


def encode_ranges(
    ranges: np.ndarray,
    codes: np.ndarray | None = None,
    *,
    units: str = "cm",
    measuring_mode: int = 0,
) -> np.ndarray:
    """Metres → value words as the device sends them: ``round(r * 100)`` (cm) or
    ``round(r * 1000)`` (mm); NaN → its code (8191 'no echo' when none is given); a range beyond
    the mask → 'above maximum' (mask − 8).

    ranges : (n,) float64 — metres; NaN where the beam has no valid echo.
    codes : (n,) uint16 or None — special codes for the NaN beams, in 13-bit numbering
        (8183 … 8191) or already in the mode's numbering.
    """
    mask = distance_mask(measuring_mode)
    r = np.asarray(ranges, dtype=np.float64)
    nan = ~np.isfinite(r)
    scaled = np.rint(np.where(nan, 0.0, r) * _SCALE[units])
    over = scaled > mask - 9
    words = np.clip(scaled, 0, mask - 9).astype(np.uint16)
    words[over] = mask - 8
    if nan.any():
        c = (
            np.full(r.shape, 0x1FFF, np.int64)
            if codes is None
            else np.asarray(codes, np.int64).copy()
        )
        c[c == 0] = 0x1FFF
        c = np.where((c >= 0x1FF7) & (c <= 0x1FFF), c - 0x1FFF + mask, c)
        c = np.clip(c, mask - 8, mask)
        words[nan] = c[nan].astype(np.uint16)
    return words


def encode_measurement(
    words: np.ndarray,
    *,
    units: str = "cm",
    partial_index: int | None = None,
    scan_index: int | None = None,
    telegram_index: int | None = None,
    status: int = STATUS_OK,
) -> bytes:
    """A B0 telegram from value words (`encode_ranges`); indices are sent mod 256 when given."""
    w = np.asarray(words, dtype="<u2")
    n = w.size
    if not 1 <= n <= 0x3FF:
        msg = f"a B0 telegram carries 1 … 1023 values, got {n}"
        raise ValueError(msg)
    cw = n | (0 if units == "cm" else 1) << 14
    if partial_index is not None:
        cw |= 0x2000 | (partial_index & 0x3) << 11
    data = struct.pack("<H", cw) + w.tobytes()
    if scan_index is not None or telegram_index is not None:
        data += bytes(((scan_index or 0) & 0xFF, (telegram_index or 0) & 0xFF))
    return reply(Reply.MEASUREMENT, data, status=status)


# -- the incremental parser ----------------------------------------------------------------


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


def _kernels_on() -> bool:
    """The compiled CRC unless ``WORKBENCH_LMS2XX_KERNELS=0`` (read without importing numba)."""
    return os.environ.get("WORKBENCH_LMS2XX_KERNELS", "1").strip().lower() not in (
        "0",
        "false",
        "no",
        "off",
    )


#: [True] once a reply parser loaded the kernels (with WORKBENCH_LMS2XX_KERNELS=0 at that time
#: never): then `decode_measurement` uses the compiled decoder
_WARM: list[bool] = []


def _warm_kernels() -> None:
    """Import numba and load the compiled CRC (from its cache, or compile it) once per process,
    when a parser for LMS replies is made — not when the first stream arrives."""
    if _WARM or not _kernels_on():
        return
    kernels = _kernels_mod()
    kernels.frame_crcs(np.frombuffer(reply(Reply.MODE, b"\x00") * 2, np.uint8), STX, MAX_LEN)
    kernels.decode_words(np.zeros(4, np.uint8), 1, 0x1FFF, 100.0)
    _WARM.append(True)


def _kernels_mod() -> ModuleType:
    """`drivers.lms2xx._kernels` (it imports numba: only once a reply parser exists)."""
    from drivers.lms2xx import _kernels

    return _kernels


#: every byte except ACK and NAK, for bytes.translate(None, delete)
_NOT_CONTROL = bytes(b for b in range(256) if b not in (ACK, NAK))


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
        if replies is not False:
            _warm_kernels()  # not in the middle of a transaction's timeout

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
        if _kernels_on():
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
