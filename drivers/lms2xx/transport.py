"""The serial link to an LMS2xx: a pyserial port (`serial.serial_for_url`: a tty, socket://,
rfc2217://, loop://) opened at a baud rate, its timeouts, and its failures as driver errors.

Bytes only: framing and telegrams are `protocol`'s, transactions `client`'s. Reads never block
for long (the port timeout is 0; `read` waits up to 20 ms for the first byte).
"""

from __future__ import annotations

import contextlib
import select
import time

import serial

from drivers.lms2xx.errors import ConnectionLost, DriverError, DriverTimeout

__all__ = ["SerialTransport"]

#: bytes asked of the port per read
_READ_SIZE = 65536

#: [TK]: 55 µs between bytes for a picky RS-422 adapter (`slow_writes`)
_SLOW_BYTE_GAP_S = 55e-6


class SerialTransport:
    """One pyserial port for `url`; opened, re-speeded and closed by the client.

    `slow_writes` writes byte by byte with a 55 µs gap (after a NAK: some adapters lose bytes of
    a burst).
    """

    def __init__(self, url: str, *, write_timeout: float = 2.0) -> None:
        self.url = url
        self.write_timeout = write_timeout
        self.slow_writes = False
        self._port: serial.SerialBase | None = None
        self._fileno: int | None = None
        #: host time (time.time()) a `read` last found the port empty: what it reads later
        #: arrived after that (None: never yet)
        self.empty_at: float | None = None

    @property
    def is_open(self) -> bool:
        return self._port is not None

    def open(self, baud: int) -> None:
        try:
            port = serial.serial_for_url(self.url, do_not_open=True)
            port.baudrate = baud
            port.timeout = 0  # reads return what is there; `read` waits with select
            port.write_timeout = self.write_timeout
            port.open()
        except (serial.SerialException, OSError, ValueError) as err:
            msg = (
                f"cannot open {self.url}: {err}; check the port name, that no other program "
                "holds it, and the permissions (group dialout)"
            )
            raise DriverError(msg) from err
        self._port = port
        try:
            self._fileno = port.fileno()
        except Exception:  # rfc2217://, loop:// have no descriptor to wait on
            self._fileno = None

    def close(self) -> None:
        if self._port is not None:
            with contextlib.suppress(Exception):
                self._port.close()
        self._port = None

    def set_baud(self, baud: int) -> None:
        assert self._port is not None
        try:
            self._port.baudrate = baud
        except (serial.SerialException, OSError, ValueError) as err:
            msg = (
                f"the serial port {self.url} cannot be set to {baud} baud ({err}); 500000 baud "
                "needs an RS-422 adapter that supports it (FTDI with a custom divisor; some "
                "CP210x remap 230400)"
            )
            raise DriverError(msg) from err

    def reset_input(self) -> None:
        """Drop what the port has buffered (nothing when closed)."""
        if self._port is None:
            return
        try:
            self._port.reset_input_buffer()
        except (serial.SerialException, OSError) as err:
            raise ConnectionLost(f"{self.url}: the port went away ({err})") from err

    def write(self, data: bytes) -> None:
        if self._port is None:
            msg = f"{self.url}: not connected"
            raise DriverError(msg)
        try:
            if self.slow_writes:
                for b in data:
                    self._port.write(bytes((b,)))
                    time.sleep(_SLOW_BYTE_GAP_S)
            else:
                self._port.write(data)
        except serial.SerialTimeoutException as err:
            msg = f"writing {data.hex(' ')} to {self.url} timed out: is hardware flow control holding the line?"
            raise DriverTimeout(msg) from err
        except (serial.SerialException, OSError) as err:
            raise ConnectionLost(f"{self.url}: the port went away while writing ({err})") from err

    def read(self) -> bytes:
        """What the port holds; when empty, what arrives within ~20 ms (b"" if nothing)."""
        port = self._port
        if port is None:
            msg = f"{self.url}: not connected"
            raise DriverError(msg)
        try:
            data = port.read(_READ_SIZE)
            if not data:
                self.empty_at = time.time()
                if self._fileno is not None:
                    select.select([self._fileno], [], [], 0.02)
                else:
                    time.sleep(0.002)
                data = port.read(_READ_SIZE)
        except (serial.SerialException, OSError, ValueError) as err:
            raise ConnectionLost(f"{self.url}: the port went away ({err})") from err
        return data
