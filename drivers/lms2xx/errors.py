"""The exception family of the LMS2xx driver: every failure says what was sent, what came back
and what to check (baud, cable, RS-422 adapter).

`DriverError` derives from `OSError` (a device I/O failure), so the CLI reports it without a
traceback; `DriverTimeout` is also a `TimeoutError`. `SettingError`: a setting refused before
anything is sent.
"""

from __future__ import annotations

from workbench.errors import InputError, WorkbenchError

__all__ = [
    "ChecksumError",
    "ConnectionLost",
    "DriverError",
    "DriverTimeout",
    "ProtocolError",
    "RefusedError",
    "SettingError",
]


class SettingError(InputError):
    """A client setting the driver refuses (baud, units, variant, retries), before any byte is
    sent; the message names the setting and the value. A `WorkbenchError` (and a ValueError),
    not a `DriverError`: nothing went wrong on the line."""


class DriverError(WorkbenchError, OSError):
    """Base class of every LMS2xx driver failure."""

    def __init__(self, message: str) -> None:
        super().__init__(message)
        self.message = message

    def __str__(self) -> str:
        return self.message


class ChecksumError(DriverError):
    """A complete telegram whose CRC16 does not match its bytes."""


class ProtocolError(DriverError):
    """Bytes that do not form the telegram the protocol promises (length, count word, codes)."""


class RefusedError(DriverError):
    """The device answered, and the answer is no (wrong password, variant refused, 92, NAK)."""


class DriverTimeout(DriverError, TimeoutError):
    """No (complete, valid) answer within the protocol's time limit."""


class ConnectionLost(DriverError):
    """The port disappeared (cable, USB adapter) and could not be reopened in time."""
