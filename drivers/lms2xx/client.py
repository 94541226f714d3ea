"""The LMS2xx client: transactions (ACK/NAK, replies, retries for queries only, state changes
verified instead of resent), baud probing and switching, variant and units, continuous mode and
the stream of one-scan `ScanBlock`s, silence recovery and reconnect.

The bytes travel over `transport.SerialTransport` (pyserial); telegrams become scans in
`assembler.ScanAssembler`. One part per module, each a base of `LMS2xx`: `transactions` (the
port, ACK/NAK, replies, retries), `settings` (queries, modes, variant, configuration), `probe`
(speed probing, connect, speed changes, reset, close) and `stream` (continuous output, silence
recovery, reconnect). The source schemes ``lms:///dev/ttyUSB0?baud=500000`` and
``lms+socket://host:port`` open it (`drivers.urlhandler.lms`, `drivers.urlhandler.lms_socket`).
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence

from drivers.lms2xx import protocol as P
from drivers.lms2xx.assembler import ClientCounters, ScanAssembler, scan_block
from drivers.lms2xx.errors import SettingError
from drivers.lms2xx.probe import PROBE_ORDER, Probing
from drivers.lms2xx.settings import DeviceInfo, Settings
from drivers.lms2xx.stream import Streaming
from drivers.lms2xx.transactions import Transactions
from drivers.lms2xx.transport import SerialTransport

__all__ = ["PROBE_ORDER", "ClientCounters", "DeviceInfo", "LMS2xx", "ScanAssembler", "scan_block"]


class LMS2xx(Streaming, Probing, Settings, Transactions):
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
        Seconds to wait for the answer to a query (ACK and reply).
    retries : int
        Tries of a query (>= 1; a smaller value raises `SettingError`).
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
            raise SettingError(msg)
        if units not in (None, "cm", "mm"):
            msg = f"units must be 'cm' or 'mm', got {units!r}"
            raise SettingError(msg)
        if (fov_deg is None) != (res_deg is None):
            msg = f"give both fov_deg and res_deg, got fov_deg={fov_deg!r} res_deg={res_deg!r}"
            raise SettingError(msg)
        if isinstance(retries, bool) or not isinstance(retries, int) or retries < 1:
            msg = f"retries must be an integer >= 1 (the tries of a query), got {retries!r}"
            raise SettingError(msg)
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
        self.retries = retries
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
        #: host time (time.time()) the port was last found empty before the last read's data
        #: arrived (None: unknown, e.g. stashed items)
        self.rx_earliest: float | None = None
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
