"""The LMS2xx client: transactions (ACK/NAK, replies, retries for queries only, state changes
verified instead of resent), baud probing and switching, variant and units, continuous mode and
the stream of one-scan `ScanBlock`s, silence recovery and reconnect.

The bytes travel over `transport.SerialTransport` (pyserial); telegrams become scans in
`assembler.ScanAssembler`. The source schemes ``lms:///dev/ttyUSB0?baud=500000`` and
``lms+socket://host:port`` open it (`drivers.urlhandler.lms`, `drivers.urlhandler.lms_socket`).
"""

from __future__ import annotations

import contextlib
import logging
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import asdict, dataclass
from typing import Any

from drivers.lms2xx import protocol as P
from drivers.lms2xx.assembler import ClientCounters, ScanAssembler, scan_block
from drivers.lms2xx.errors import (
    ConnectionLost,
    DriverError,
    DriverTimeout,
    ProtocolError,
    RefusedError,
)
from drivers.lms2xx.transport import SerialTransport
from workbench.scan import ScanBlock

__all__ = ["PROBE_ORDER", "ClientCounters", "DeviceInfo", "LMS2xx", "ScanAssembler", "scan_block"]

log = logging.getLogger(__name__)

#: the LMS starts at 9600 unless a permanent rate is stored ([TK] probes in this order)
PROBE_ORDER = (9600, 38400, 19200, 500000)
_CHECK = (
    "check that the LMS is powered and connected, the baud rate (the LMS starts at 9600), "
    "the cable (the SICK cable already crosses pins 2/3: no extra null modem) and, at "
    "500000 baud, the RS-422 adapter"
)


@dataclass(frozen=True)
class DeviceInfo:
    """What `LMS2xx.info()` learned from the type (3A), status (31) and configuration (74)."""

    url: str
    type: str
    baud: int
    fov_deg: int
    resolution_deg: float
    units: str
    measuring_mode: int
    realtime_indices: bool
    operating_mode: int
    firmware: str
    status: P.StatusByte
    config: bytes

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["config"] = self.config.hex(" ")
        d["status"] = self.status._asdict() | {"severity": self.status.severity}
        return d


class _Nak(Exception):
    pass


class LMS2xx:
    """A SICK LMS2xx on a serial port (or anything `serial.serial_for_url` opens).

    Parameters
    ----------
    url : str
        '/dev/ttyUSB0', 'socket://host:port', 'rfc2217://host:port', 'loop://'; an
        'lms://' prefix is accepted and dropped.
    baud : {9600, 19200, 38400, 500000}, optional
        The link speed to work at; None keeps the speed the probe finds.
    probe : sequence of int
        Speeds to try, in order, to find the LMS (after `baud` and the last speed that worked).
    fov_deg, res_deg : optional
        A variant to set on connect (compared first: nothing is sent when it is in force).
    units : {'cm', 'mm'}, optional
        Units to set on connect (a configuration write, compared first to spare the EEPROM).
    realtime_indices : bool or None
        Make sure the B0 telegrams carry the scan and telegram indices (config C bit 1; one
        EEPROM write the first time); None leaves the configuration alone.
    timeout : float
        Seconds to wait for the answer to a query (ACK and reply); retried `retries` times.
    mode_timeout, config_timeout : float
        For mode, baud and variant changes (3 s) and configuration writes (15 s); never retried
        blindly: after a timeout the client queries the state to learn whether it took effect.
    reconnect : bool
        While streaming, reopen a port that disappeared (backoff up to `reconnect_timeout`) and
        resume without duplicated or reordered scans.
    scan_index_origin : int, optional
        See `ScanAssembler`.
    settle_s : float
        Pause after switching the port's speed ([TK] 250 ms, [MR] 500 ms).
    drop_suspect : bool
        Drop (NaN) the readings the plausibility screen (`screen.py`) finds one bit flip away
        from their surface; by default they are only counted (`counters.screened`). Scans the
        screen finds implausible (count word, status, indices, codes, flags) are always refused.
    """

    def __init__(
        self,
        url: str,
        *,
        baud: int | None = None,
        probe: Sequence[int] = PROBE_ORDER,
        fov_deg: float | None = None,
        res_deg: float | None = None,
        units: str | None = None,
        realtime_indices: bool | None = True,
        timeout: float = 0.25,
        mode_timeout: float = 3.0,
        config_timeout: float = 15.0,
        retries: int = 3,
        reconnect: bool = True,
        reconnect_timeout: float = 30.0,
        scan_index_origin: int | None = None,
        settle_s: float = 0.1,
        password: str | None = None,
        drop_suspect: bool = False,
    ) -> None:
        if url.startswith("lms://"):
            url = url[len("lms://") :]
        if baud is not None and baud not in P.BAUD_CODES:
            msg = f"baud must be one of 9600, 19200, 38400, 500000, got {baud!r}"
            raise ValueError(msg)
        if units not in (None, "cm", "mm"):
            msg = f"units must be 'cm' or 'mm', got {units!r}"
            raise ValueError(msg)
        if (fov_deg is None) != (res_deg is None):
            msg = f"give both fov_deg and res_deg, got fov_deg={fov_deg!r} res_deg={res_deg!r}"
            raise ValueError(msg)
        if fov_deg is not None:
            P.request_variant(fov_deg, res_deg)  # validates
        self.url = url
        self.wanted_baud = baud
        self.probe_order = tuple(probe)
        self.fov_deg, self.res_deg = fov_deg, res_deg
        self.units = units
        self.realtime_indices = realtime_indices
        self.timeout = timeout
        self.mode_timeout = mode_timeout
        self.config_timeout = config_timeout
        self.retries = max(1, retries)
        self.reconnect = reconnect
        self.reconnect_timeout = reconnect_timeout
        self.scan_index_origin = scan_index_origin
        self.settle_s = settle_s
        self.password = password
        self.drop_suspect = drop_suspect
        self._link = SerialTransport(url)
        self._parser = P.TelegramParser()
        self._counters = ClientCounters()
        self._baud: int | None = None
        self._streaming = False
        self._stash: list[tuple[P.Telegram | P.Control, float]] = []
        self._rx_bytes = 0
        self._last_rx = time.monotonic()
        self._type: str | None = None
        self._config: P.ConfigBlock | None = None
        self._assembler: ScanAssembler | None = None
        #: the settings the session runs with (after connect), restored after a reconnect
        self._session: DeviceInfo | None = None
        #: (raw bytes, host receive time) of the telegram of the last scan `stream` yielded
        self.last_telegram: tuple[bytes, float] | None = None
        #: called with (chunk, host time) for every chunk read from the port
        self.on_bytes: Callable[[bytes, float], None] | None = None

    # -- context ---------------------------------------------------------------------------
    def __enter__(self) -> LMS2xx:
        self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def __repr__(self) -> str:
        return f"LMS2xx({self.url!r}, baud={self._baud}, streaming={self._streaming})"

    @property
    def baud(self) -> int | None:
        """The link speed in use (None before connecting)."""
        return self._baud

    @property
    def streaming(self) -> bool:
        return self._streaming

    @property
    def counters(self) -> ClientCounters:
        """A snapshot: the parser's counts and the client's own."""
        c = ClientCounters(**self._counters.as_dict())
        for k, v in self._parser.counters.as_dict().items():
            setattr(c, k, v)
        return c

    @property
    def type_string(self) -> str:
        """The type string (3A) read on connect, without asking again ('' before)."""
        return self._type or ""

    @property
    def measuring_mode(self) -> int:
        return self._config.measuring_mode if self._config is not None else 0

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
            return items
        data = self._link.read()
        host = time.time()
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

    # -- queries -------------------------------------------------------------------------
    def status(self) -> P.DeviceStatus:
        """The B1 status telegram (31)."""
        return P.decode_status(
            self._transact(P.request_status(), P.Reply.STATUS, what="status (31)")
        )

    def errors(self) -> list[tuple[int, int]]:
        """The error list (32)."""
        return P.decode_errors(
            self._transact(P.request_errors(), P.Reply.ERRORS, what="error list (32)")
        )

    def type(self) -> str:
        """The type string (3A), e.g. 'LMS200;301063;V02.06 '."""
        self._type = P.decode_type(self._transact(P.request_type(), P.Reply.TYPE, what="type (3A)"))
        return self._type

    def read_config(self) -> P.ConfigBlock:
        """The configuration block (74)."""
        self._config = P.decode_config(
            self._transact(P.request_read_config(), P.Reply.CONFIG, what="read configuration (74)")
        )
        return self._config

    def info(self) -> DeviceInfo:
        """Type, status and configuration, fresh from the device."""
        self._require_connected()
        typ = self._type or self.type()
        st = self.status()
        cfg = self.read_config()
        return DeviceInfo(
            url=self.url,
            type=typ,
            baud=int(self._baud or 0),
            fov_deg=st.fov_deg,
            resolution_deg=st.resolution_deg,
            units=cfg.units,
            measuring_mode=cfg.measuring_mode,
            realtime_indices=cfg.realtime_indices,
            operating_mode=st.operating_mode,
            firmware=st.firmware,
            status=st.status,
            config=cfg.raw,
        )

    def scan(self) -> ScanBlock:
        """One scan on request (30 01), stamped with the host receive time."""
        self._require_connected()
        if self._streaming:
            msg = "scan(): the LMS is streaming; use stream() or stop_continuous() first"
            raise DriverError(msg)
        tel = self._transact(
            P.request_scan(),
            P.Reply.MEASUREMENT,
            what="one scan (30 01)",
            timeout=self.timeout + 2 * self._frame_s(),
        )
        asm = ScanAssembler(
            measuring_mode=self.measuring_mode, clock="host", counters=self._counters
        )
        block = asm.push(tel, time.time())
        if block is None:
            msg = f"one scan (30 01): the LMS sent a B0 the decoder refused: {tel!r}"
            raise ProtocolError(msg)
        return block

    # -- connection ------------------------------------------------------------------------
    def _require_connected(self) -> None:
        if not self._link.is_open:
            msg = f"{self.url}: not connected (use `with LMS2xx(url) as lms:` or connect())"
            raise DriverError(msg)

    def _frame_s(self, nbytes: int = P.MAX_FRAME) -> float:
        return nbytes * 10 / (self._baud or 9600)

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

    def _mode(
        self, mode: int, what: str, verify_mode: int | None, password: bytes | str = b""
    ) -> None:
        verify = (
            (lambda: self.status().operating_mode == verify_mode)
            if verify_mode is not None
            else None
        )
        tel = self._change(
            P.request_mode(mode, password),
            P.Reply.MODE,
            what=what,
            timeout=self.mode_timeout + (2 * self._frame_s() if self._streaming else 0.0),
            verify=verify,
        )
        if tel is not None:
            code = P.decode_mode_reply(tel)
            if code == 1:
                msg = f"{what}: the LMS refused the password {password!r} (A0 01)"
                raise RefusedError(msg)
            if code != 0:
                msg = (
                    f"{what}: the LMS refused (A0 {code:02X}: LMS fault); read its error list (32)"
                )
                raise RefusedError(msg)

    def start_continuous(self) -> None:
        """`20 24`: the LMS streams every complete scan."""
        self._require_connected()
        if self._streaming:
            return
        self._mode(P.Mode.CONTINUOUS, "start continuous output (20 24)", P.Mode.CONTINUOUS)
        self._streaming = True

    def stop_continuous(self) -> None:
        """`20 25`: back to values on request; scans still arriving are discarded."""
        self._require_connected()
        if not self._streaming:
            return
        self._mode(P.Mode.REQUEST, "stop continuous output (20 25)", P.Mode.REQUEST)
        self._streaming = False
        self._stash = [
            (t, h)
            for t, h in self._stash
            if not (isinstance(t, P.Telegram) and t.command == P.Reply.MEASUREMENT)
        ]

    def set_variant(self, fov_deg: float, res_deg: float) -> None:
        """`3B`: 180°/1°, 180°/0.5°, 100°/1°, 100°/0.5° or 100°/0.25° (180°/0.25° is refused)."""
        self._require_connected()
        request = P.request_variant(fov_deg, res_deg)
        st = self.status()
        if (st.fov_deg, st.resolution_deg) == (fov_deg, res_deg):
            return
        if self._streaming:  # the LMS stops sending data when the variant changes midstream
            self.stop_continuous()
        what = f"set variant {fov_deg:g} deg / {res_deg:g} deg (3B)"
        tel = self._change(
            request,
            P.Reply.VARIANT,
            what=what,
            timeout=self.mode_timeout,
            verify=lambda: (
                (self.status().fov_deg, self.status().resolution_deg) == (fov_deg, res_deg)
            ),
        )
        if tel is None:
            return
        ok, fov, res = P.decode_variant_reply(tel)
        if not ok:
            msg = (
                f"the LMS refused the variant {fov_deg:g} deg / {res_deg:g} deg (BB 00; it keeps "
                f"{fov} deg / {res:g} deg): 0.25 deg needs a 100 deg field of view, and an "
                "LMS291-S14 refuses 3B altogether"
            )
            raise RefusedError(msg)

    def write_config(self, config: P.ConfigBlock) -> None:
        """Read–compare–write the configuration (77, in installation mode) and verify it.

        Nothing is written when the device already holds `config` (each write wears the EEPROM).
        """
        self._require_connected()
        current = self.read_config()
        if current.raw == config.raw:
            return
        if self._streaming:
            self.stop_continuous()
        password = self.password or "SICK_" + (self._type or "LMS")[:3]
        self._mode(P.Mode.INSTALLATION, "installation mode (20 00)", None, password)
        try:
            tel = self._change(
                P.request_write_config(config),
                P.Reply.CONFIG_WRITTEN,
                what="write configuration (77)",
                timeout=self.config_timeout,
                verify=None,
            )
            assert tel is not None
            ok, echo = P.decode_config_written(tel)
            if not ok:
                msg = f"write configuration (77): the LMS rejected the block (F7 00): {config.raw.hex(' ')}"
                raise RefusedError(msg)
            if echo and echo != config.raw:
                msg = f"write configuration (77): the echo {echo.hex(' ')} differs from what was sent {config.raw.hex(' ')}"
                raise ProtocolError(msg)
        finally:
            self._mode(P.Mode.REQUEST, "leave installation mode (20 25)", P.Mode.REQUEST)
        check = self.read_config()
        if check.raw != config.raw:
            msg = f"write configuration (77): the LMS reports {check.raw.hex(' ')} after writing {config.raw.hex(' ')}"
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

    def set_units(self, units: str) -> None:
        """Range units 'cm' (to 81.82 m) or 'mm' (to 8.182 m in the 13-bit modes)."""
        self._require_connected()
        cfg = self.read_config()
        self.write_config(cfg.with_(units=units))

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
                    block = asm.push(item, host)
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
