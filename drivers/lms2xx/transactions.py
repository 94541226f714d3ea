"""The LMS2xx client's exchanges on the port: bytes written and read (`transport`), parsed
into telegrams, and the transaction rules — ACK/NAK, the reply awaited, queries retried after a
timeout, state changes sent once and verified instead of resent.

A part of `client.LMS2xx` (a mixin: its state is set in `LMS2xx.__init__`).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable

from drivers.lms2xx import protocol as P
from drivers.lms2xx.errors import DriverError, DriverTimeout, RefusedError

__all__ = ["Transactions"]

#: the client's logger under the name it has always had (the CLI prints it, users filter on it)
log = logging.getLogger("drivers.lms2xx.client")

_CHECK = (
    "check that the LMS is powered and connected, the baud rate (the LMS starts at 9600), "
    "the cable (the SICK cable already crosses pins 2/3: no extra null modem) and, at "
    "500000 baud, the RS-422 adapter"
)


class _Nak(Exception):
    pass


class Transactions:
    """The port and the transactions of `client.LMS2xx`."""

    # -- port --------------------------------------------------------------------------
    def _open_port(self, baud: int) -> None:
        self._link.open(baud)
        self._parser.reset()
        self._stash.clear()

    def _close_port(self) -> None:
        self._link.close()

    def _set_port_baud(self, baud: int) -> None:
        self._link.set_baud(baud)
        self._baud = baud

    def _drain(self) -> None:
        if not self._link.is_open:
            return
        self._link.reset_input()
        self._parser.reset()
        self._stash.clear()

    def _write(self, data: bytes) -> None:
        self._link.write(data)

    def _read(self) -> list[tuple[P.Telegram | P.Control, float]]:
        """What arrived within the port timeout, parsed, each with its host receive time."""
        if self._stash:
            items, self._stash = self._stash, []
            self.rx_earliest = None
            return items
        data = self._link.read()
        host = time.time()
        self.rx_earliest = self._link.empty_at  # the data arrived after the port was empty
        if data:
            self._rx_bytes += len(data)
            self._last_rx = time.monotonic()
            if self.on_bytes is not None:
                self.on_bytes(data, host)
            items = self._parser.feed(data)
        elif self._parser.pending and time.monotonic() - self._last_rx > 0.1:
            # silent for longer than the LMS's 14 ms byte gap: the half frame is no frame
            items = self._parser.flush()
        else:
            return []
        return [(item, host) for item in items]

    # -- transactions ------------------------------------------------------------------------
    def _await(self, request: bytes, expect: int, timeout: float, what: str) -> P.Telegram:
        deadline = time.monotonic() + timeout
        acked = False
        others: dict[int, int] = {}
        rx0, crc0 = self._rx_bytes, self._parser.counters.crc_failures
        while time.monotonic() < deadline:
            items = self._read()
            for k, (item, _host) in enumerate(items):
                if item is P.Control.ACK:
                    acked = True
                elif item is P.Control.NAK:
                    if not acked:
                        self._stash = items[k + 1 :]
                        raise _Nak
                elif isinstance(item, P.Telegram):
                    if item.command == expect:
                        self._stash = items[k + 1 :] + self._stash
                        return item
                    if item.command == P.Reply.NOT_ACKNOWLEDGED:
                        msg = f"{what}: the LMS answered 92 (not acknowledged: unknown or malformed command) to {request.hex(' ')}"
                        raise RefusedError(msg)
                    others[item.command] = others.get(item.command, 0) + 1
                    self._counters.discarded += 1
        nbytes = self._rx_bytes - rx0
        if nbytes == 0:
            seen = "nothing: the line is silent"
        elif others:
            seen = (
                ", ".join(f"0x{c:02X} x{n}" for c, n in others.items())
                + f" ({nbytes} bytes) but no 0x{expect:02X}"
            )
        elif acked:
            seen = f"an ACK, then no 0x{expect:02X} reply ({nbytes} bytes)"
        else:
            crc = self._parser.counters.crc_failures - crc0
            seen = f"{nbytes} bytes but no valid telegram ({crc} CRC failures): a wrong baud rate or a noisy line"
        msg = (
            f"{what}: no 0x{expect:02X} reply within {timeout:.2f} s on {self.url} at {self._baud} baud "
            f"to {request.hex(' ')}; received {seen}; {_CHECK}"
        )
        raise DriverTimeout(msg)

    def _transact(
        self,
        request: bytes,
        expect: int,
        *,
        what: str,
        timeout: float | None = None,
        query: bool = True,
    ) -> P.Telegram:
        """Send and wait for the reply `expect`. Queries are retried after a timeout; state
        changes only after a NAK (the LMS said it did not act on the request)."""
        timeout = self.timeout if timeout is None else timeout
        tries = self.retries if query else 1
        attempt = naks = 0
        while True:
            attempt += 1
            if not self._streaming:
                self._drain()
            self._write(request)
            try:
                return self._await(request, expect, timeout, what)
            except _Nak:
                self._counters.naks += 1
                naks += 1
                if naks >= self.retries:
                    msg = (
                        f"{what}: the LMS answered NAK (0x15) {naks} times to {request.hex(' ')}: it "
                        f"receives our bytes with bad CRCs at {self._baud} baud; check the baud rate, the "
                        "cable and the RS-422 adapter"
                    )
                    raise RefusedError(msg) from None
                self._link.slow_writes = True  # the next try writes byte by byte
                time.sleep(0.03)  # ≥ 30 ms before resending after a NAK (TL §4.3)
                attempt -= 1
            except DriverTimeout:
                self._counters.timeouts += 1
                if attempt >= tries:
                    raise
                self._counters.retries += 1

    def _change(
        self,
        request: bytes,
        expect: int,
        *,
        what: str,
        timeout: float,
        verify: Callable[[], bool] | None,
    ) -> P.Telegram | None:
        """A state change: sent once; after a timeout the state is queried, never resent blindly.
        Returns the reply, or None when it was lost but the change is verified."""
        try:
            return self._transact(request, expect, what=what, timeout=timeout, query=False)
        except DriverTimeout as err:
            if verify is not None:
                try:
                    if verify():
                        log.warning("%s: the reply was lost, but the change is in force", what)
                        return None
                except DriverError:
                    pass
            msg = f"{err}; the LMS's state is now unknown: query its status before trying again"
            raise DriverTimeout(msg) from err

    # -- connection ------------------------------------------------------------------------
    def _require_connected(self) -> None:
        if not self._link.is_open:
            msg = f"{self.url}: not connected (use `with LMS2xx(url) as lms:` or connect())"
            raise DriverError(msg)

    def _frame_s(self, nbytes: int = P.MAX_FRAME) -> float:
        return nbytes * 10 / (self._baud or 9600)
