"""SICK LMS2xx requests (host → LMS): one builder per command, each returning the framed
telegram (`telegram.frame`). Pure: values in, bytes out.
"""

from __future__ import annotations

import struct

from drivers.lms2xx.replies import ConfigBlock
from drivers.lms2xx.telegram import BAUD_CODES, Command, Mode, frame
from workbench.errors import InputError

__all__ = [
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
        raise InputError(msg)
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
        raise InputError(msg)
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
        raise InputError(msg)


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
        raise InputError(msg)
    return frame(Command.WRITE_CONFIG, raw)
