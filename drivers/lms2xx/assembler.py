"""B0 measurement telegrams (with their host receive time) → one-scan `ScanBlock`s.

Shared by the live client (`client.LMS2xx`) and the replay of a recording
(`drivers.recording`), so both give the same blocks; needs no pyserial. Scan times
(``clock="device"``) come from the LMS's real-time scan index: t = i · scan_period, so a scan lost
on the link leaves a gap instead of shifting the scans after it; the 0.5° interlace is in the
beam times of `timing.beam_layout`.
"""

from __future__ import annotations

import logging
import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from drivers.lms2xx import protocol as P
from drivers.lms2xx.errors import ProtocolError
from drivers.lms2xx.screen import PlausibilityScreen
from drivers.lms2xx.timing import BeamLayout, beam_layout
from workbench.errors import InputError
from workbench.scan import ScanBlock

__all__ = ["ClientCounters", "ScanAssembler", "scan_block"]

log = logging.getLogger(__name__)

#: seconds a telegram's send time may seem to precede the moment the port was last found empty
#: (device clock drift, the link time of the telegram itself): far below one turn of the 8-bit
#: scan index (256 scans ≥ 3.4 s)
_SEND_SLACK_S = 0.5
#: host seconds (and 5 scans) of the stream before its indices are judged to follow wall time
_WALL_SPAN_S = 0.1
#: how far the scan rate over the stream so far may differ from the mirror's for the device to
#: count as scanning at wall speed (an unpaced virtual one does not), and how fast the device
#: clock's anchor may creep (s per host s, at most _CREEP_MAX_S per scan: a stall of any length
#: moves it less than one turn of the index, 3.4 s, less the slack)
_WALL_RATE = 0.1
_CREEP_MAX_S = 1.0
#: a read this long after the port was last found drained may be a backlog (the reader was away)
_PROMPT_S = 0.25
#: the largest scan-index step inside a backlog (1: consecutive scans, 2: a scan the device
#: skipped for a busy link, or one telegram lost): a larger one ends the backlog
_BACKLOG_GAP = 2


@dataclass
class ClientCounters:
    """What the client saw on the link since it was made."""

    good: int = 0  # telegrams with a valid CRC
    crc_failures: int = 0
    bad_headers: int = 0
    incomplete: int = 0
    bytes_skipped: int = 0
    resyncs: int = 0
    acks: int = 0
    naks: int = 0
    rejected: int = 0  # valid CRC, but not a usable scan (the decoder refused it)
    implausible: int = 0  # valid CRC, refused by the plausibility screen (`screen.py`)
    screened: int = 0  # readings the screen finds a bit flip away from their surface
    lost: int = 0  # streamed telegrams that never arrived intact (telegram-index gaps)
    scans: int = 0  # scans delivered
    skipped_by_device: int = 0  # scan-index gaps the link did not lose: the LMS skipped them
    duplicates: int = 0
    discarded: int = 0  # scans that arrived while stopping, unsolicited replies
    timeouts: int = 0
    retries: int = 0
    reconnects: int = 0
    silences: int = 0  # streams that went quiet and were re-established
    settings_restored: int = 0  # reconnects that found the LMS re-powered and set it up again

    def as_dict(self) -> dict[str, int]:
        return dict(self.__dict__)


class ScanAssembler:
    """B0 telegrams (with their host receive time) → one-scan `ScanBlock`s.

    Shared by the live client and the replay of a recording, so both give the same blocks.

    Parameters
    ----------
    measuring_mode : int
        Config byte D (distance mask).
    clock : {'device', 'host'}
        'device': ``t = t0 + i * scan_period`` with i the unwrapped real-time scan index (the
        first scan is i = 0 unless `scan_index_origin` says where 0 is); 'host': the host
        receive time (made strictly increasing).
    t0 : float
        Offset added to device-clock times (s).
    scan_index_origin : int, optional
        The raw index (mod 256) of device scan 0, when known (the virtual LMS291 counts from
        0 at the first continuous request); default: the first scan received is scan 0.
    """

    def __init__(
        self,
        *,
        measuring_mode: int = 0,
        clock: str = "device",
        t0: float = 0.0,
        scan_index_origin: int | None = None,
        counters: ClientCounters | None = None,
        meta: dict[str, Any] | None = None,
        screen: bool = True,
        drop_suspect: bool = False,
    ) -> None:
        if clock not in ("device", "host"):
            msg = f"clock must be 'device' or 'host', got {clock!r}"
            raise InputError(msg)
        self.measuring_mode = measuring_mode
        self.clock = clock
        self.t0 = float(t0)
        self.scan_index_origin = scan_index_origin
        self.counters = counters if counters is not None else ClientCounters()
        self.meta = dict(meta or {})
        self._layouts: dict[int, BeamLayout] = {}
        self._n: int | None = None
        self._last_raw: int | None = None
        self._last_tidx: int | None = None
        self._last_idx: int | None = None
        self._last_host: float | None = None
        self._last_t: float | None = None
        self._rebase = False
        self._quiet = False
        self._warned = False
        self._span_host: tuple[float, int] | None = None  # (host time, index) where the span starts
        self._span_end: tuple[float, int] | None = None  # the last scan read promptly
        self._stale: float | None = None  # the `earliest` of the backlog being read
        self._resumed = 0.0  # host time of the first read of that backlog
        #: host time of scan index 0 by the least-delayed telegram (min of host − index·period)
        self._anchor: float | None = None
        #: the plausibility screen behind the CRC (None: off)
        self.screen = PlausibilityScreen(measuring_mode=measuring_mode) if screen else None
        #: drop (NaN) the readings the screen finds a bit flip away from their surface; off,
        #: they are only counted: a false echo can look the same, and filters judge those
        self.drop_suspect = drop_suspect

    @property
    def last_index(self) -> int | None:
        """The unwrapped scan index of the last scan delivered."""
        return self._last_idx

    def resume(self) -> None:
        """Continuous output was restarted: the scans sent while it was being stopped and
        started again were discarded on purpose, so the next gap is not counted as lost."""
        self._quiet = True
        if self.screen is not None:
            self.screen.reset_indices()

    def rebase(self) -> None:
        """The device may have restarted its counter (power cycle): the next scan continues
        after the last by the host time elapsed, instead of by its index."""
        self._rebase = True
        if self.screen is not None:
            self.screen.reset()

    def layout(self, n_values: int) -> BeamLayout:
        lay = self._layouts.get(n_values)
        if lay is None:
            variant = P.VARIANT_BY_COUNT.get(n_values)
            if variant is None:
                msg = f"a complete scan has 101, 181, 201, 361 or 401 values, got {n_values}"
                raise ProtocolError(msg)
            lay = self._layouts[n_values] = beam_layout(*variant)
        return lay

    def _index(
        self, m: P.MeasurementTelegram, host: float, period: float, earliest: float | None
    ) -> int | None:
        c = self.counters
        last = self._last_idx
        if m.scan_index is None:
            if not self._warned:
                log.warning(
                    "the LMS sends no real-time indices (config C bit 1): scan times are "
                    "estimated from host receive times and lost scans cannot be counted"
                )
                self._warned = True
            if last is None:
                return 0
            return last + max(1, round((host - (self._last_host or host)) / period))
        raw = m.scan_index
        if last is None:
            idx = 0 if self.scan_index_origin is None else (raw - self.scan_index_origin) % 256
        elif self._rebase or self._last_raw is None:
            idx = last + max(1, round((host - (self._last_host or host)) / period))
        else:
            delta = (raw - self._last_raw) % 256
            # a long gap (a pulled cable, a stalled reader) may hide whole turns of the 8-bit
            # counter: host time says how many, from the first scans on
            k = self._turns(last + delta, host, earliest, period)
            if delta == 0 and k == 0:
                c.duplicates += 1
                return None
            idx = last + delta + 256 * k
        lost_here = 0
        counting = not (self._rebase or self._quiet)
        if m.telegram_index is not None and self._last_tidx is not None and counting:
            lost_here = (m.telegram_index - self._last_tidx - 1) % 256
            c.lost += lost_here
        if last is not None and counting:
            c.skipped_by_device += max(0, idx - last - 1 - lost_here)
        self._rebase = self._quiet = False
        self._last_raw = raw
        self._last_tidx = m.telegram_index
        return idx

    def _turns(self, first: int, host: float, earliest: float | None, period: float) -> int:
        """How many whole turns of the 8-bit scan index lie between the last scan and this one,
        whose smallest candidate index is `first` (0 unless host time says otherwise).

        With `earliest` (the host time the port was last found empty before this telegram was
        read) the telegram was sent after it: the fewest turns that put its send time at or
        after `earliest`, its send time on the device clock anchored at the least-delayed
        telegram (`_anchor`). A stalled reader's backlog (sent long before it was read: no
        turn) and a pulled cable (sent just before it was read) are told apart that way.
        Without it (a replayed recording) the candidate nearest the host time elapsed. Either
        only once the device is seen to scan at wall speed.
        """
        last_host = self._last_host
        if last_host is None or self._last_idx is None or self._anchor is None:
            return 0
        if not self._device_runs_at_wall_speed(period):
            return 0
        if earliest is not None and host - earliest > _PROMPT_S:  # the reader was away: a backlog
            if self._stale != earliest:
                self._stale, self._resumed = earliest, host  # the first read after it
            if first - self._last_idx > _BACKLOG_GAP:
                # a backlog is the stream from the stall on, gapless (the port drops the newest
                # bytes when full): a gap ends it, and what follows was sent after the reader
                # came back
                earliest = self._resumed
        if earliest is not None:
            need = (earliest - _SEND_SLACK_S - self._anchor) / period
            return max(0, math.ceil((need - first) / 256))
        expected = self._last_idx + (host - last_host) / period
        return max(0, round((expected - first) / 256))

    def _device_runs_at_wall_speed(self, period: float) -> bool:
        """Whether scan indices have advanced with the host clock so far (a real LMS, a paced
        virtual one): only then can host time tell how often the 8-bit index wrapped. An
        unpaced virtual device only scans while it is read, so host time says nothing. Judged
        from the first scans on (5 scans, 0.1 s), not after a second, over the telegrams read
        promptly (a backlog read after a stall says nothing about the device's rate)."""
        if self._span_host is None or self._span_end is None:
            return False
        host0, idx0 = self._span_host
        host1, idx1 = self._span_end
        elapsed = host1 - host0
        if elapsed < _WALL_SPAN_S or idx1 - idx0 < 5:
            return False
        ratio = (idx1 - idx0) * period / elapsed
        return 1.0 - _WALL_RATE < ratio < 1.0 + _WALL_RATE

    def push(
        self, tel: P.Telegram, host_time: float, *, earliest: float | None = None
    ) -> ScanBlock | None:
        """The scan in `tel`, or None when it is no usable scan (counted). `earliest`: the host
        time the port was last found empty before `tel` was read (unknown: None), which tells a
        backlog from a gap when the 8-bit scan index may have wrapped."""
        c = self.counters
        try:
            m = P.decode_measurement(tel, measuring_mode=self.measuring_mode)
            if m.partial:
                msg = "partial scan (count word bit 13): the client assembles complete scans (20 24) only"
                raise ProtocolError(msg)
            lay = self.layout(m.n_values)
        except ProtocolError as err:
            c.rejected += 1
            log.debug("rejected a B0 telegram: %s", err)
            return None
        if self.screen is not None:
            self.screen.measuring_mode = self.measuring_mode
            why = self.screen.check(tel, m, host_time)
            if why is not None:
                c.implausible += 1
                log.debug("an implausible B0 telegram (its CRC matched): %s", why)
                return None
            drop = self.screen.suspect
            if drop.any():
                c.screened += int(drop.sum())
                if self.drop_suspect:
                    m = replace(m, ranges=np.where(drop, np.nan, m.ranges))
        if self._n is not None and self._n != m.n_values:
            self._rebase = True  # new variant: a new scan period
            self._span_host = self._span_end = None
            self._anchor = None
        self._n = m.n_values
        period = lay.scan_period
        idx = self._index(m, host_time, period, earliest)
        if idx is None:
            return None
        if self._last_idx is not None and idx <= self._last_idx:
            c.duplicates += 1
            return None
        if self.clock == "device":
            t = self.t0 + idx * period
        else:
            t = host_time if self._last_t is None else max(host_time, self._last_t + 1e-6)
        sent = host_time - idx * period  # host time of scan 0 by this telegram's delay
        if self._anchor is None or self._last_host is None:
            self._anchor = sent
        else:  # the least-delayed telegram, creeping to follow a device clock a little slow
            creep = min(_WALL_RATE * max(0.0, host_time - self._last_host), _CREEP_MAX_S)
            self._anchor = min(self._anchor + creep, sent)
        self._last_idx, self._last_host, self._last_t = idx, host_time, t
        if self._span_host is None:
            self._span_host = (host_time, idx)
        if earliest is None or host_time - earliest <= _PROMPT_S:
            self._span_end = (host_time, idx)
        c.scans += 1
        meta = {
            **self.meta,
            "units": m.units,
            "scan_index": idx,
            "host_time": host_time,
            "status": m.status,
            "clock": self.clock,
        }
        return scan_block(m, lay, t, meta)


def scan_block(
    m: P.MeasurementTelegram, lay: BeamLayout, t: float, meta: dict[str, Any]
) -> ScanBlock:
    """One decoded B0 as a one-scan block: ranges (NaN for codes), the masked raw values as
    `codes`, angles and per-beam times of the variant, pan/tilt 0 (the LMS knows no turret)."""
    return ScanBlock(
        t=np.array([t]),
        ranges=m.ranges[None, :],
        angles=lay.angles,
        pan=np.zeros(1),
        tilt=np.zeros(1),
        beam_time=lay.beam_time,
        codes=m.values[None, :],
        meta=meta,
    )
