"""The LMS2xx client's link: find the speed the LMS talks at (a status request per rate),
connect (stop a stream left running, switch to the speed asked for, apply the settings), switch
the speed, reset (the LMS comes back at 9600 baud) and close.

A part of `client.LMS2xx` (a mixin: its state is set in `LMS2xx.__init__`).
"""

from __future__ import annotations

import contextlib
import time
from collections.abc import Sequence

from drivers.lms2xx import protocol as P
from drivers.lms2xx.errors import DriverError, DriverTimeout, ProtocolError, RefusedError
from drivers.lms2xx.settings import DeviceInfo
from drivers.lms2xx.transactions import _CHECK

__all__ = ["PROBE_ORDER", "Probing"]

#: the LMS starts at 9600 unless a permanent rate is stored ([TK] probes in this order)
PROBE_ORDER = (9600, 38400, 19200, 500000)


class Probing:
    """Probing, connecting, speed changes, reset and close of `client.LMS2xx`."""

    def _probe(self, rates: Sequence[int]) -> tuple[int, bool]:
        """Find the speed the LMS talks at: a status request at each rate until a B1 (or a
        stream of valid B0s) comes back. Returns (baud, streaming)."""
        request = P.request_status()
        tried = []
        for rate in rates:
            self._set_port_baud(rate)
            self._drain()
            self._write(request)
            start = time.monotonic()
            deadline = start + 0.3 + 2 * 161 * 10 / rate
            extended = False
            b0: list[tuple[P.Telegram | P.Control, float]] = []
            rx0 = self._rx_bytes
            naks = 0
            while True:
                now = time.monotonic()
                if now >= deadline:
                    if not extended and (self._parser.pending or b0):
                        deadline = now + 0.1 + 2 * P.MAX_FRAME * 10 / rate  # a frame is on its way
                        extended = True
                        continue
                    break
                for item, host in self._read():
                    if item is P.Control.NAK:
                        # someone is there at this rate, and got our request garbled: resend
                        naks += 1
                        self._counters.naks += 1
                        if naks >= self.retries:
                            msg = (
                                f"the LMS on {self.url} answered NAK (0x15) {naks} times to the status "
                                f"request at {rate} baud: it receives our bytes with bad CRCs; check "
                                "the cable and the RS-422 adapter"
                            )
                            raise RefusedError(msg)
                        time.sleep(0.03)
                        self._write(request)
                        deadline = time.monotonic() + 0.3 + 2 * 161 * 10 / rate
                        continue
                    if not isinstance(item, P.Telegram):
                        continue
                    if item.command == P.Reply.STATUS:
                        try:
                            st = P.decode_status(item)
                        except ProtocolError:
                            continue
                        if st.baud not in (None, rate):
                            continue  # a stale reply from another rate
                        streaming = st.operating_mode in (P.Mode.CONTINUOUS, P.Mode.PARTIAL)
                        self._stash = b0 if streaming else []
                        return rate, streaming
                    if item.command == P.Reply.MEASUREMENT:
                        b0.append((item, host))
                        if len(b0) >= 3:  # streaming, and not answering: proof enough
                            self._stash = b0
                            return rate, True
            got = self._rx_bytes - rx0
            tried.append(f"{rate}: " + (f"{got} bytes, no valid reply" if got else "silent"))
        msg = (
            f"no LMS answered on {self.url} at {', '.join(str(r) for r in rates)} baud to the status "
            f"request {request.hex(' ')} ({'; '.join(tried)}); {_CHECK}; after power-on the LMS "
            "may need up to 60 s before it answers"
        )
        raise DriverTimeout(msg)

    def _rates(self) -> list[int]:
        order: list[int] = []
        for r in (self._baud, self.wanted_baud, *self.probe_order):
            if r is not None and r not in order:
                order.append(r)
        return order

    def connect(self) -> DeviceInfo:
        """Open the port, find the LMS's speed, switch to `baud`, stop a stream left running,
        apply the settings asked for, and return what the device says about itself."""
        if self._link.is_open:
            return self.info()
        rates = self._rates()
        self._open_port(rates[0])
        try:
            baud, streaming = self._probe(rates)
            self._streaming = streaming
            self._stash.clear()
            if streaming:
                self.stop_continuous()
            if self.wanted_baud is not None and baud != self.wanted_baud:
                self.set_baud(self.wanted_baud)
            self.read_config()
            self.type()
            self._apply_settings()
            self._session = self.info()
            return self._session
        except BaseException:
            self._close_port()
            raise

    def _apply_settings(self) -> None:
        cfg = self._config or self.read_config()
        want = cfg
        if self.realtime_indices is not None and cfg.realtime_indices != self.realtime_indices:
            want = want.with_(realtime_indices=self.realtime_indices)
        if self.units is not None and cfg.units != self.units:
            want = want.with_(units=self.units)
        if want.raw != cfg.raw:
            self.write_config(want)
        if self.fov_deg is not None and self.res_deg is not None:
            self.set_variant(self.fov_deg, self.res_deg)

    def close(self) -> None:
        """Stop a stream this client left running (best effort) and close the port."""
        if self._link.is_open and self._streaming:
            with contextlib.suppress(DriverError):
                self.stop_continuous()
        self._close_port()
        self._streaming = False

    # -- state changes ------------------------------------------------------------------------
    def set_baud(self, baud: int) -> None:
        """Switch the link speed: the LMS answers at the old rate, then both sides switch."""
        self._require_connected()
        request = P.request_baud(baud)
        if baud == self._baud:
            return
        old = self._baud
        what = f"set {baud} baud (20 {P.BAUD_CODES[baud]:02X})"
        try:
            tel = self._transact(
                request, P.Reply.MODE, what=what, timeout=self.mode_timeout, query=False
            )
        except DriverTimeout as err:
            # never resend blindly: find out at which speed the LMS is now
            found, streaming = self._probe([baud, *(r for r in self._rates() if r != baud)])
            self._streaming = streaming
            if found != baud:
                msg = f"{err}; the LMS still talks at {found} baud"
                raise DriverTimeout(msg) from err
            return
        if P.decode_mode_reply(tel) != 0:
            msg = f"{what}: the LMS refused (A0 {tel.data.hex(' ')}) at {old} baud"
            raise RefusedError(msg)
        self._set_port_baud(baud)
        time.sleep(self.settle_s)
        try:
            st = self.status()
        except DriverTimeout as err:
            msg = (
                f"the LMS accepted {baud} baud (A0 00 at {old} baud) but does not answer at {baud}: "
                f"check that the serial adapter really runs at {baud} baud (500000 needs an RS-422 "
                f"adapter that supports it) and the cable ({err})"
            )
            raise DriverTimeout(msg) from err
        if st.baud not in (None, baud):
            msg = f"after switching to {baud} baud the LMS reports {st.baud} baud in its status"
            raise ProtocolError(msg)

    def reset(self, *, timeout: float = 60.0) -> None:
        """`10`: reboot the LMS. It answers 91, comes back at 9600 baud (sending its ID, 90)
        and is then switched back to `baud`; the configuration and variant survive."""
        self._require_connected()
        self._change(
            P.request_reset(),
            P.Reply.RESET,
            what="reset (10)",
            timeout=self.mode_timeout,
            verify=None,
        )
        self._streaming = False
        self._set_port_baud(9600)
        self._drain()
        deadline = time.monotonic() + timeout
        while True:
            try:
                baud, streaming = self._probe([9600])
                break
            except DriverTimeout:
                if time.monotonic() > deadline:
                    raise
        self._streaming = streaming
        if self.wanted_baud is not None and baud != self.wanted_baud:
            self.set_baud(self.wanted_baud)
        if self._assembler is not None:
            self._assembler.rebase()
