"""The LMS2xx client's stream: continuous output as one-scan `ScanBlock`s (`ScanAssembler`),
a silence answered by asking the LMS what it is doing, a lost port reopened with backoff, and
the session's settings put back on a unit that came back without them.

A part of `client.LMS2xx` (a mixin: its state is set in `LMS2xx.__init__`).
"""

from __future__ import annotations

import contextlib
import logging
import time
from collections.abc import Iterator

from drivers.lms2xx import protocol as P
from drivers.lms2xx.assembler import ScanAssembler
from drivers.lms2xx.errors import ConnectionLost, DriverError, DriverTimeout
from workbench.scan import ScanBlock

__all__ = ["Streaming"]

#: the client's logger under the name it has always had (the CLI prints it, users filter on it)
log = logging.getLogger("drivers.lms2xx.client")


class Streaming:
    """The stream, silence recovery and reconnect of `client.LMS2xx`."""

    # -- streaming -------------------------------------------------------------------------
    def _stream_timeout(self) -> float:
        return max(1.0, 4 * self._frame_s(732))

    def stream(
        self, count: int | None = None, *, clock: str = "device", t0: float = 0.0
    ) -> Iterator[ScanBlock]:
        """Scans as one-scan `ScanBlock`s, starting continuous output if needed (and stopping
        it at the end if it was started here).

        Parameters
        ----------
        count : int, optional
            Stop after this many scans; None: until the consumer stops.
        clock : {'device', 'host'}
            'device': t = t0 + scan_index · scan_period (the first scan of the session at t0);
            'host': the host receive time (time.time()).
        t0 : float
            Offset of the device clock (s).

        Yields
        ------
        ScanBlock
            One scan: ``ranges (1, n_beams)`` m (NaN for special codes), ``codes (1, n_beams)``
            the masked raw values, ``angles`` and ``beam_time`` from `beam_layout` (the 0.5°
            interlace: odd beams one turn later), pan/tilt 0 (the LMS knows no turret).
        """
        self._require_connected()
        asm = self._assembler
        if asm is None or asm.clock != clock or asm.t0 != t0:
            asm = self._assembler = ScanAssembler(
                measuring_mode=self.measuring_mode,
                clock=clock,
                t0=t0,
                scan_index_origin=self.scan_index_origin,
                counters=self._counters,
                meta={"sensor": (self._type or "LMS2xx").split(";")[0], "source": self.url},
                drop_suspect=self.drop_suspect,
            )
        asm.measuring_mode = self.measuring_mode
        started = not self._streaming
        if started:
            self.start_continuous()
            asm.resume()
        delivered = 0
        last_scan = time.monotonic()
        try:
            while count is None or delivered < count:
                try:
                    items = self._read()
                except ConnectionLost:
                    if not self.reconnect:
                        raise
                    self._reconnect(asm)
                    last_scan = time.monotonic()
                    continue
                for k, (item, host) in enumerate(items):
                    if not isinstance(item, P.Telegram) or item.command != P.Reply.MEASUREMENT:
                        continue
                    block = asm.push(item, host, earliest=self.rx_earliest)
                    if block is None:
                        continue
                    self.last_telegram = (item.raw, host)
                    delivered += 1
                    last_scan = time.monotonic()
                    if count is not None and delivered >= count:
                        self._stash = items[k + 1 :] + self._stash
                        yield block
                        break
                    yield block
                if time.monotonic() - last_scan > self._stream_timeout():
                    self._recover(asm)
                    last_scan = time.monotonic()
        finally:
            if started and self._link.is_open and self._streaming:
                with contextlib.suppress(DriverError):
                    self.stop_continuous()

    def _recover(self, asm: ScanAssembler) -> None:
        """The stream went quiet: ask the LMS what it is doing; restart or reconnect."""
        self._counters.silences += 1
        log.warning("%s: no scan for %.1f s; querying the LMS", self.url, self._stream_timeout())
        try:
            st = self.status()
        except ConnectionLost:
            self._reconnect(asm)
            return
        except DriverTimeout:
            if not self.reconnect:
                raise
            self._reconnect(asm)
            return
        if st.operating_mode != P.Mode.CONTINUOUS:
            self._streaming = False
            asm.rebase()
            self._restore_settings(asm)  # it may have been re-powered at the same speed
            self.start_continuous()

    def _reconnect(self, asm: ScanAssembler) -> None:
        """Reopen the port with backoff, find the LMS again and resume the stream."""
        self._counters.reconnects += 1
        log.warning("%s: the port went away; reconnecting", self.url)
        self._close_port()
        deadline = time.monotonic() + self.reconnect_timeout
        delay = 0.05
        last: Exception | None = None
        while True:
            try:
                self._open_port(self._rates()[0])
                baud, streaming = self._probe(self._rates())
                break
            except DriverError as err:
                last = err
                self._close_port()
            if time.monotonic() + delay > deadline:
                msg = (
                    f"{self.url}: the port went away during streaming and did not come back within "
                    f"{self.reconnect_timeout:g} s (last: {last}); check the cable and the USB adapter"
                )
                raise ConnectionLost(msg)
            time.sleep(delay)
            delay = min(2 * delay, 1.0)
        self._streaming = streaming
        session_baud = self._session.baud if self._session is not None else None
        want_baud = self.wanted_baud if self.wanted_baud is not None else session_baud
        if want_baud is not None and baud != want_baud:
            if streaming:
                self.stop_continuous()
            self.set_baud(want_baud)
        if not self._streaming:
            asm.rebase()
            self._restore_settings(asm)
            self.start_continuous()

    def _restore_settings(self, asm: ScanAssembler) -> None:
        """The LMS found again after a reconnect or a stream that stopped: a re-powered unit
        comes back at 9600 baud in request mode (handled by the caller), a unit reset or
        swapped also with another configuration or variant. Put back what the session ran with
        (real-time indices, units, measuring mode, variant), compared first so that a unit that
        kept them is not written to."""
        want = self._session
        if want is None:
            return
        cfg = self.read_config()
        target = cfg.with_(
            realtime_indices=want.realtime_indices,
            units=want.units,
            measuring_mode=want.measuring_mode,
        )
        restored = False
        if target.raw != cfg.raw:
            log.warning(
                "%s: the LMS came back with another configuration (%s); writing the session's "
                "again (%s)",
                self.url,
                cfg.raw.hex(" "),
                target.raw.hex(" "),
            )
            self.write_config(target)
            restored = True
        st = self.status()
        if (st.fov_deg, st.resolution_deg) != (want.fov_deg, want.resolution_deg):
            log.warning(
                "%s: the LMS came back at %g deg / %g deg; setting %g deg / %g deg again",
                self.url,
                st.fov_deg,
                st.resolution_deg,
                want.fov_deg,
                want.resolution_deg,
            )
            self.set_variant(want.fov_deg, want.resolution_deg)
            restored = True
        if restored:
            self._counters.settings_restored += 1
        asm.measuring_mode = self.measuring_mode
