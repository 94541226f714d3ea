"""SICK LMS2xx replies (LMS → host) other than the measurements: the status byte closing
every reply, the mode, type, error, variant and configuration replies, and the B1 status
telegram. Pure: a `telegram.Telegram` in, named fields out; a reply that is not the one expected
raises `ProtocolError` naming the code and the data.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass, field, replace
from typing import NamedTuple

from drivers.lms2xx.errors import ProtocolError
from drivers.lms2xx.measurement import _MASKS
from drivers.lms2xx.telegram import Reply, Telegram
from workbench.errors import InputError

__all__ = [
    "B1_DATA_BYTES",
    "BAUD_WORDS",
    "ConfigBlock",
    "DeviceStatus",
    "StatusByte",
    "decode_config",
    "decode_config_written",
    "decode_errors",
    "decode_mode_reply",
    "decode_status",
    "decode_status_byte",
    "decode_type",
    "decode_variant_reply",
]

#: the baud word of the B1 status (offsets 116–117; TL p56 per [PM])
BAUD_WORDS = {9600: 0x8067, 19200: 0x8033, 38400: 0x8019, 500000: 0x8001}
_BAUD_BY_WORD = {w: b for b, w in BAUD_WORDS.items()}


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
                raise InputError(msg)
            b[6] = 0 if units == "cm" else 1
        if measuring_mode is not None:
            if measuring_mode not in _MASKS:
                msg = f"unsupported measuring mode 0x{measuring_mode:02X} (supported: {', '.join(f'0x{m:02X}' for m in _MASKS)})"
                raise InputError(msg)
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
