"""The virtual LMS291's state machine, testable without threads: feed request bytes, get the
bytes it answers; ask for the stream, get telegrams.

The device's states (power-on at 9600 baud, installation mode with password, variants refusing
180°/0.25°, units, measuring modes, the config block, status, errors, type string) and the 75 Hz
mirror with the 0.5° interlace (the two turns measured 13.3 ms apart, so the scene moves between
them), fed by any `RangeSource` (the built-in room, a range log, the simulator). Faults:
`faults.FaultInjector`; the pty/TCP transports: `serve.VirtualLMS291`.

Device clock (deterministic, independent of wall time): mirror turn k happens at device time
k/75 s counted from the first request for continuous output; complete scan i of n turns uses
turns n·i … n·i + n − 1 and the source is asked for the times ``i * scan_period + beam_time``
(`beam_layout`), the same float expression as `ScanBlock.beam_times()` on the client's
``t = i * scan_period``. The real-time scan index (config C bit 1) carries i mod 256.

Unpaced, a source that declares ``many_turns = True`` (`drivers.rangesource.RangeSource`: the
simulator, the room, a range log) is asked for `batch_scans` scans per call: the scans the
stream will send next (the link-skip rule included), their turns in time order, each beam at
the same time as one call per turn would ask — so the same readings, the same telegrams, the
same bytes; only the number of calls changes. Paced output measures each scan when it is due,
one call per turn, as before.
"""

from __future__ import annotations

import collections
import concurrent.futures
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any

import numpy as np

from drivers.lms2xx import protocol as P
from drivers.lms2xx.faults import FaultInjector
from drivers.lms2xx.timing import BeamLayout, beam_layout
from drivers.rangesource import RangeSource
from workbench.errors import InputError

__all__ = ["BITS_PER_BYTE", "DEFAULT_CONFIG", "TYPE_STRING", "DeviceCounters", "LMS291Device"]

#: one scan measured ahead: ranges, codes, labels (or None)
_Scan = tuple[np.ndarray, np.ndarray, np.ndarray | None]
#: scans measured ahead for (source, layout): index → scan
_Rows = tuple[Any, BeamLayout, dict[int, _Scan]]

TYPE_STRING = "LMS291;S05;V03.10    "  # 21 characters, like 'LMS200;301063;V02.06 '
#: factory configuration (34 bytes): no blanking, standard sensitivity, real-time indices off,
#: measuring mode 00 (8 m / 80 m, 13 bits), cm
DEFAULT_CONFIG = bytes(34)
BITS_PER_BYTE = 10  # 8N1


def _fault_knob(name: str) -> Any:
    """A device attribute that reads and sets the fault injector's knob `name`."""
    return property(
        lambda self: getattr(self.faults, name),
        lambda self, value: setattr(self.faults, name, value),
    )


@dataclass
class DeviceCounters:
    """What the virtual device did (for tests and benches: the truth the client is checked against)."""

    requests: int = 0  # valid request telegrams received
    naks_sent: int = 0  # bad-CRC requests (and injected NAKs)
    injected_naks: int = 0
    unknown_commands: int = 0  # answered with 92
    config_writes: int = 0  # 77 telegrams accepted (EEPROM writes)
    scans_measured: int = 0
    scans_skipped: int = 0  # the link was still busy with the previous telegram
    telegrams_sent: int = 0  # B0 telegrams put on the link (garbled ones included)
    garbled: int = 0  # B0 telegrams corrupted on purpose (flip, drop, insert, burst)
    truncated: int = 0  # B0 telegrams cut short on purpose
    noise_bursts: int = 0  # runs of garbage bytes between telegrams
    rx_mismatched: int = 0  # bytes received while the client's line speed differs
    tx_mismatched: int = 0  # writes turned to garbage/silence by a line-speed mismatch
    overruns: int = 0  # paced output dropped because nobody read the port
    silenced: int = 0  # outputs swallowed by an injected silence
    disconnects: int = 0

    def as_dict(self) -> dict[str, int]:
        return dict(self.__dict__)


class LMS291Device:
    """The virtual LMS291's state machine (see the module docstring for its clock): request
    bytes in, reply bytes out (`handle`), stream telegrams out (`stream_bytes`, or `_produce`
    for a transport). No threads, no file descriptors: `serve.VirtualLMS291` adds those.

    Parameters: see `serve.VirtualLMS291` (the same, less the transports).
    """

    def __init__(
        self,
        source: RangeSource | None = None,
        *,
        paced: bool = True,
        seed: int = 0,
        garble_rate: float = 0.0,
        truncate_rate: float = 0.0,
        noise_rate: float = 0.0,
        nak_rate: float = 0.0,
        split_writes: bool = False,
        mismatch: str = "garbage",
        power_on_baud: int = 9600,
        variant: tuple[float, float] = (180, 0.5),
        config: bytes | None = None,
        type_string: str = TYPE_STRING,
        boot_s: float = 1.0,
        history: int = 4096,
        batch_scans: int = 32,
    ) -> None:
        if isinstance(batch_scans, bool) or not isinstance(batch_scans, int) or batch_scans < 1:
            msg = f"VirtualLMS291: batch_scans must be an integer >= 1, got {batch_scans!r}"
            raise InputError(msg)
        if power_on_baud not in P.BAUD_CODES:
            msg = f"VirtualLMS291: power_on_baud must be one of {sorted(P.BAUD_CODES)}, got {power_on_baud!r}"
            raise InputError(msg)
        if source is None:
            from drivers.lms2xx.feeds import RoomSource

            source = RoomSource()
        self.source: RangeSource = source
        self.paced = paced
        self.power_on_baud = power_on_baud
        self.type_string = type_string
        self.boot_s = boot_s
        self.counters = DeviceCounters()
        self.faults = FaultInjector(
            self.counters,
            seed=seed,
            garble_rate=garble_rate,
            truncate_rate=truncate_rate,
            noise_rate=noise_rate,
            nak_rate=nak_rate,
            split_writes=split_writes,
            mismatch=mismatch,
        )
        self._config = P.ConfigBlock(DEFAULT_CONFIG if config is None else config)
        self._variant = (int(variant[0]), float(variant[1]))
        self._layout = beam_layout(*self._variant)
        self.baud = power_on_baud
        self.mode = int(P.Mode.REQUEST)
        self._parser = P.TelegramParser(replies=False)
        self._history_len = history
        self.batch_scans = batch_scans
        #: scans measured ahead (unpaced, `batch_scans` at a time): index → ranges, codes, labels
        self._ahead: dict[int, _Scan] = {}
        self._ahead_for: tuple[Any, BeamLayout] | None = None  # (source, layout) measured for
        #: the worker measuring the next batch (`serve.VirtualLMS291` while serving) and its job
        self._executor: concurrent.futures.Executor | None = None
        self.workers = 0
        self._pending: collections.deque[tuple[frozenset[int], concurrent.futures.Future[_Rows]]]
        self._pending = collections.deque()
        self._sent: collections.OrderedDict[int, np.ndarray] = collections.OrderedDict()
        self._labels: collections.OrderedDict[int, np.ndarray] = collections.OrderedDict()
        # the mirror clock
        self._origin: float | None = None  # wall time of device time 0 (paced)
        self._next_scan = 0
        self._link_free = 0.0  # device time when the link is free again
        self._request_scan = 0  # next index for 30 01 outside continuous mode (unpaced)
        self._telegram_index = 0
        self._booting_until: float | None = None
        # the state is shared with a serving thread (`serve.VirtualLMS291`), if any
        self._lock = threading.RLock()

    @property
    def serving(self) -> bool:
        """Whether a transport thread is serving this device (never, without `serve`)."""
        return False

    # -- fault knobs (see `faults.FaultInjector`) ----------------------------------------
    garble_rate = _fault_knob("garble_rate")
    truncate_rate = _fault_knob("truncate_rate")
    noise_rate = _fault_knob("noise_rate")
    nak_rate = _fault_knob("nak_rate")
    split_writes = _fault_knob("split_writes")
    mismatch = _fault_knob("mismatch")

    @property
    def garbled_scans(self) -> list[int]:
        """Scan indices whose telegram was corrupted or cut on purpose."""
        return self.faults.garbled_scans

    # -- state ---------------------------------------------------------------------------
    @property
    def config(self) -> P.ConfigBlock:
        return self._config

    @property
    def variant(self) -> tuple[int, float]:
        return self._variant

    @property
    def layout(self) -> BeamLayout:
        return self._layout

    @property
    def units(self) -> str:
        return self._config.units

    @property
    def streaming(self) -> bool:
        return self.mode in (P.Mode.CONTINUOUS, P.Mode.PARTIAL)

    def sent_words(self, scan_index: int) -> np.ndarray | None:
        """(n_beams,) uint16 — the values scan `scan_index` carried (before any garbling)."""
        with self._lock:
            return self._sent.get(scan_index)

    def labels(self, scan_index: int) -> np.ndarray | None:
        """(n_beams,) uint8 — the source's ground truth for scan `scan_index`, when it has one."""
        with self._lock:
            return self._labels.get(scan_index)

    # -- the mirror --------------------------------------------------------------------------
    def _measure_scan(
        self, i: int, upcoming: Callable[[int], list[int]] | None = None
    ) -> np.ndarray:
        """The value words of scan `i`. Batching (unpaced, a `many_turns` source), `upcoming(n)`
        lists the next n scans the stream sends from `i` on: they are measured in one source
        call, the batch after them ahead of time (on a worker thread while serving). Otherwise
        one source call per turn."""
        batching = upcoming is not None and self._batching()
        got = self._take_ahead(i)
        if got is None and batching:
            assert upcoming is not None
            self._collect(i)
            got = self._take_ahead(i)
            if got is None:
                # with workers: a few scans now (the client waits for them), the rest ahead
                now = self.batch_scans if self._executor is None else max(1, self.batch_scans // 8)
                self._store(self._measure_rows(upcoming(now), self._layout))
                got = self._take_ahead(i)
        if batching and self._executor is not None and len(self._pending) < self.workers:
            assert upcoming is not None
            self._prefetch(i, upcoming)
        ranges, codes, labels = got if got is not None else self._measure_turns(i)
        self.counters.scans_measured += 1
        words = P.encode_ranges(
            ranges, codes, units=self.units, measuring_mode=self._config.measuring_mode
        )
        self._remember(self._sent, i, words)
        if labels is not None:
            self._remember(self._labels, i, labels)
        return words

    def _check_measurement(self, m: Any, n: int) -> None:
        if np.shape(m.ranges) != (n,) or np.shape(m.codes) != (n,):
            msg = f"range source returned ranges {np.shape(m.ranges)} / codes {np.shape(m.codes)} for {n} beams"
            raise InputError(msg)

    def _measure_turns(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
        """Scan `i`, one source call per mirror turn (the device's own clock)."""
        self._collect()
        lay = self._layout
        n = lay.n_beams
        ranges = np.empty(n)
        codes = np.zeros(n, np.uint16)
        labels: np.ndarray | None = None
        t_scan = i * lay.scan_period
        for turn in range(lay.n_turns):
            sel = np.flatnonzero(lay.turn == turn)
            m = self.source.measure(t_scan + lay.beam_time[sel], lay.angles[sel])
            self._check_measurement(m, sel.size)
            ranges[sel] = m.ranges
            codes[sel] = m.codes
            if m.labels is not None:
                if labels is None:
                    labels = np.zeros(n, np.uint8)
                labels[sel] = m.labels
        return ranges, codes, labels

    def _batching(self) -> bool:
        return (
            not self.paced
            and self.batch_scans > 1
            and bool(getattr(self.source, "many_turns", False))
        )

    def _take_ahead(self, i: int) -> _Scan | None:
        """Scan `i` if it was measured ahead (for this source and layout)."""
        if not self._ahead:
            return None
        source, layout = self._ahead_for or (None, None)
        if source is not self.source or layout is not self._layout:
            self._ahead.clear()
            return None
        got = self._ahead.pop(i, None)
        for k in [k for k in self._ahead if k < i]:  # passed by (skipped, or asked out of turn)
            del self._ahead[k]
        return got

    def _measure_rows(self, indices: list[int], lay: BeamLayout) -> _Rows:
        """Scans `indices` (increasing) of layout `lay` in one source call: each scan's turns
        in time order, each beam at ``i * scan_period + beam_time`` as `_measure_turns` asks.
        Touches no device state (it may run on the worker thread)."""
        source = self.source
        n = lay.n_beams
        order = np.argsort(lay.turn, kind="stable")  # turn 0's beams, then turn 1's, ...
        k = len(indices)
        t = np.asarray(indices, dtype=np.int64) * lay.scan_period
        times = (t[:, None] + lay.beam_time[order][None, :]).ravel()
        m = source.measure(times, np.tile(lay.angles[order], k))
        self._check_measurement(m, k * n)
        ranges = np.empty((k, n))
        codes = np.zeros((k, n), np.uint16)
        ranges[:, order] = np.reshape(m.ranges, (k, n))
        codes[:, order] = np.reshape(m.codes, (k, n))
        labels = None
        if m.labels is not None:
            labels = np.zeros((k, n), np.uint8)
            labels[:, order] = np.reshape(m.labels, (k, n))
        rows = {
            i: (ranges[r], codes[r], None if labels is None else labels[r])
            for r, i in enumerate(indices)
        }
        return source, lay, rows

    def _store(self, measured: _Rows) -> None:
        source, lay, rows = measured
        if source is not self.source or lay is not self._layout:
            return  # measured for a source or a variant the device no longer has
        held = self._ahead_for or (None, None)
        if held[0] is not source or held[1] is not lay:
            self._ahead.clear()
            self._ahead_for = (source, lay)
        self._ahead.update(rows)

    def _prefetch(self, i: int, upcoming: Callable[[int], list[int]]) -> None:
        """Keep `workers` batches of the scans after `i` being measured on the worker threads
        (only while serving: the state machine alone starts no threads)."""
        assert self._executor is not None
        while len(self._pending) < self.workers:
            planned = set(self._ahead).union(*(job[0] for job in self._pending))
            plan = upcoming(sum(k > i for k in planned) + self.batch_scans + 1)
            todo = [k for k in plan if k > i and k not in planned][: self.batch_scans]
            if not todo:
                return
            job = self._executor.submit(self._measure_rows, todo, self._layout)
            job.add_done_callback(lambda _: self._measured())
            self._pending.append((frozenset(todo), job))

    def _measured(self) -> None:
        """A worker finished a batch (a transport wakes its loop here)."""

    def _ready(self, i: int) -> bool:
        """Whether scan `i` can be measured without waiting for a worker."""
        return i in self._ahead or not self._pending or self._pending[0][1].done()

    def _collect(self, i: int | None = None) -> None:
        """Wait for the batches measured ahead, oldest first, until one has scan `i` (all of
        them for None: one source call at a time outside the workers)."""
        while self._pending and (i is None or i not in self._ahead):
            _, job = self._pending.popleft()
            self._store(job.result())  # a source error surfaces here, as if measured now

    def _scan_bytes(self) -> int:
        """Bytes on the link per streamed scan in the current mode and configuration."""
        lay = self._layout
        extra = 10 + (2 if self._config.realtime_indices else 0)  # framing, count word, status
        if self.mode == P.Mode.PARTIAL:
            return lay.n_turns * extra + 2 * lay.n_beams
        return extra + 2 * lay.n_beams

    def _upcoming(self, first: int, link_free: float, count: int) -> list[int]:
        """The next `count` scans the unpaced stream sends from scan `first` on (sent while
        the link was free from `link_free`): `_produce`'s skip rule, step by step."""
        period = self._layout.scan_period
        frame = self._frame_time(self._scan_bytes())
        out: list[int] = []
        i = first
        while len(out) < count:
            done = (i + 1) * period
            if not done < link_free - 1e-12:
                out.append(i)
                link_free = done + frame
            i += 1
        return out

    def _remember(
        self, store: collections.OrderedDict[int, np.ndarray], i: int, value: np.ndarray
    ) -> None:
        store[i] = value
        while len(store) > self._history_len:
            store.popitem(last=False)

    def _b0(self, words: np.ndarray, scan_index: int, *, partial_index: int | None = None) -> bytes:
        idx = self._config.realtime_indices
        tel = P.encode_measurement(
            words,
            units=self.units,
            partial_index=partial_index,
            scan_index=scan_index if idx else None,
            telegram_index=self._telegram_index if idx else None,
        )
        self._telegram_index = (self._telegram_index + 1) & 0xFF
        return tel

    def _frame_time(self, nbytes: int) -> float:
        return nbytes * BITS_PER_BYTE / self.baud

    def _device_now(self, wall: float) -> float:
        return 0.0 if self._origin is None else wall - self._origin

    def _start_streaming(self, mode: int, wall: float) -> None:
        period = self._layout.scan_period
        if self._origin is None:
            self._origin = wall
            self._next_scan = 0
        elif self.paced:  # the mirror kept turning while we were not streaming
            self._next_scan = max(
                self._next_scan, int(np.ceil(self._device_now(wall) / period - 1e-9))
            )
        self._link_free = min(self._link_free, self._next_scan * period)
        self.mode = mode

    def _produce(self, wall: float, limit: int = 1) -> list[tuple[float, bytes]]:
        """The stream telegrams due by `wall` (paced) or the next `limit` (unpaced): (device
        time, bytes)."""
        out: list[tuple[float, bytes]] = []
        if not self.streaming or self._booting_until is not None:
            return out
        lay = self._layout
        period = lay.scan_period
        while True:
            i = self._next_scan
            done = (i + 1) * period
            if self.paced and done > self._device_now(wall):
                break
            if not self.paced and not self._ready(i):
                break  # the worker is still measuring: send what there is first
            self._next_scan += 1
            if done < self._link_free - 1e-12:
                self.counters.scans_skipped += 1
                continue
            free = self._link_free
            upcoming = None if self.paced else (lambda n, i=i, f=free: self._upcoming(i, f, n))
            if self.mode == P.Mode.PARTIAL:
                words = self._measure_scan(i, upcoming)
                per = []
                for turn in range(lay.n_turns):
                    sel = lay.turn == turn
                    per.append(
                        self._b0(
                            words[sel], i, partial_index=round(turn * self._variant[1] / 0.25) & 3
                        )
                    )
                tel = b"".join(per)
            else:
                tel = self._b0(self._measure_scan(i, upcoming), i)
            self._link_free = done + self._frame_time(len(tel))
            out.append((done, self.faults.corrupt(tel, i)))
            self.counters.telegrams_sent += 1 if self.mode != P.Mode.PARTIAL else lay.n_turns
            if not self.paced and len(out) >= limit:
                break
        return out

    # -- requests --------------------------------------------------------------------------
    def handle(self, data: bytes, *, wall: float | None = None) -> bytes:
        """In-process: feed host bytes, get the bytes the device answers (state changes such as
        a new baud take effect after the reply, as on the wire; `stream_bytes` gives the stream)."""
        with self._lock:
            out = []
            for item in self._receive(data, time.monotonic() if wall is None else wall):
                if isinstance(item, bytes):
                    out.append(item)
                else:
                    item()
            if self._booting_until is not None and not self.paced:
                self._booting_until = None
                out.append(self._power_on_telegram())
            return b"".join(out)

    def _receive(self, data: bytes, wall: float) -> list[bytes | Callable[[], None]]:
        """Parse host bytes; returns what to send (bytes) and actions, in order."""
        before = self._parser.counters.crc_failures
        items = self._parser.feed(data)
        out: list[bytes | Callable[[], None]] = []
        for _ in range(self._parser.counters.crc_failures - before):
            self.counters.naks_sent += 1
            out.append(bytes((P.NAK,)))
        for item in items:
            if not isinstance(item, P.Telegram):
                continue
            if self._booting_until is not None:
                continue
            self.counters.requests += 1
            if self.faults.refuse():
                out.append(bytes((P.NAK,)))
                continue
            out.extend(self._execute(item, wall))
        return out

    def _status_payload(self) -> bytes:
        d = bytearray(1 + P.B1_DATA_BYTES)  # offsets count the B1 byte
        d[1:8] = self.type_string.split(";")[-1][:7].ljust(7).encode("ascii")
        d[8] = self.mode
        d[18] = 1
        d[67:69] = (75 * 60).to_bytes(2, "little")  # motor revolutions per minute
        d[102] = self._config.measuring_mode
        d[107:109] = self._variant[0].to_bytes(2, "little")
        d[109:111] = round(self._variant[1] * 100).to_bytes(2, "little")
        d[116:118] = P.BAUD_WORDS[self.baud].to_bytes(2, "little")
        d[119] = 0
        d[120] = 0
        d[122] = self._config.raw[6]
        d[123] = 1
        d[124:131] = b"BP01.00"
        return bytes(d[1:])

    def _execute(self, tel: P.Telegram, wall: float) -> list[bytes | Callable[[], None]]:
        ack = bytes((P.ACK,))
        cmd, data = tel.command, tel.data
        if cmd == P.Command.MODE and data:
            return self._mode_change(data[0], data[1:], wall)
        if cmd == P.Command.STATUS:
            return [ack + P.reply(P.Reply.STATUS, self._status_payload())]
        if cmd == P.Command.TYPE:
            return [ack + P.reply(P.Reply.TYPE, self.type_string.encode("ascii"))]
        if cmd == P.Command.ERRORS:
            return [ack + P.reply(P.Reply.ERRORS, b"")]
        if cmd == P.Command.READ_CONFIG:
            return [ack + P.reply(P.Reply.CONFIG, self._config.raw)]
        if cmd == P.Command.WRITE_CONFIG:
            ok = self.mode == P.Mode.INSTALLATION and len(data) in (32, 34)
            if ok:
                try:
                    new = P.ConfigBlock(data)
                    P.distance_mask(new.measuring_mode)
                    ok = new.raw[6] in (0, 1)
                except P.ProtocolError:
                    ok = False
            if ok:
                self._config = P.ConfigBlock(data)
                self.counters.config_writes += 1
                return [ack + P.reply(P.Reply.CONFIG_WRITTEN, b"\x01" + self._config.raw)]
            return [ack + P.reply(P.Reply.CONFIG_WRITTEN, b"\x00" + self._config.raw)]
        if cmd == P.Command.VARIANT and len(data) == 4:
            fov = data[0] | data[1] << 8
            res = (data[2] | data[3] << 8) / 100.0
            ok = (fov, res) in ((180, 1.0), (180, 0.5), (100, 1.0), (100, 0.5), (100, 0.25))
            if ok:
                self._variant = (fov, res)
                self._layout = beam_layout(fov, res)
                if self.streaming:  # the LMS stops sending data when the variant changes midstream
                    self.mode = int(P.Mode.REQUEST)
            body = (
                bytes((1 if ok else 0,))
                + self._variant[0].to_bytes(2, "little")
                + round(self._variant[1] * 100).to_bytes(2, "little")
            )
            return [ack + P.reply(P.Reply.VARIANT, body)]
        if cmd == P.Command.SCAN and data[:1] == b"\x01":
            if self.paced and self._origin is not None:
                i = max(self._request_scan, int(self._device_now(wall) / self._layout.scan_period))
            else:
                i = self._request_scan
            self._request_scan = i + 1
            return [ack + self._b0(self._measure_scan(i), i)]
        if cmd == P.Command.RESET:
            return [ack + P.reply(P.Reply.RESET), self._reboot]
        self.counters.unknown_commands += 1
        return [ack + P.reply(P.Reply.NOT_ACKNOWLEDGED)]

    def _mode_change(self, mode: int, rest: bytes, wall: float) -> list[bytes | Callable[[], None]]:
        ack = bytes((P.ACK,))
        ok = ack + P.reply(P.Reply.MODE, b"\x00")
        if mode == P.Mode.INSTALLATION:
            if rest != b"SICK_" + self.type_string[:3].encode("ascii"):
                return [ack + P.reply(P.Reply.MODE, b"\x01")]
            self.mode = int(P.Mode.INSTALLATION)
            return [ok]
        if mode == P.Mode.REQUEST:
            self.mode = int(P.Mode.REQUEST)
            return [ok]
        if mode in (P.Mode.CONTINUOUS, P.Mode.PARTIAL):
            # the A0 goes out first, then the stream starts
            return [
                ok,
                lambda: self._start_streaming(mode, time.monotonic() if wall is None else wall),
            ]
        baud = {v: k for k, v in P.BAUD_CODES.items()}.get(mode)
        if baud is not None:
            return [ok, lambda: setattr(self, "baud", baud)]  # the reply leaves at the old rate
        return [ack + P.reply(P.Reply.MODE, b"\x02")]

    def power_cycle(
        self, *, config: bytes | None = None, variant: tuple[float, float] | None = None
    ) -> None:
        """Switch the power off and on, mid-stream or not: back at the power-on baud, values on
        request, the `90` telegram after booting. The configuration (EEPROM) and variant stay
        unless given (a unit reset to factory settings, or swapped: `DEFAULT_CONFIG`)."""
        with self._lock:
            if config is not None:
                self._config = P.ConfigBlock(config)
            if variant is not None:
                self._variant = (int(variant[0]), float(variant[1]))
                self._layout = beam_layout(*self._variant)
            self._reboot()

    def _reboot(self) -> None:
        # volatile state back to power-on; the configuration (EEPROM) and variant stay
        self.mode = int(P.Mode.REQUEST)
        self.baud = self.power_on_baud
        self._parser.reset()
        self._origin = None
        self._next_scan = 0
        self._link_free = 0.0
        self._request_scan = 0
        self._telegram_index = 0
        self._collect()
        self._ahead.clear()
        boot = self.boot_s if self.paced else 0.0
        self._booting_until = time.monotonic() + boot

    def _power_on_telegram(self) -> bytes:
        return P.reply(P.Reply.POWER_ON, self.type_string.encode("ascii"))

    # -- in-process streaming (benches, tests) ---------------------------------------------
    def stream_bytes(self, count: int) -> Iterator[bytes]:
        """The bytes of `count` streamed telegrams (faults injected), without any transport.

        Starts continuous output if needed; unpaced whatever `paced` says.
        Not while the device is serving a transport.
        """
        if self.serving:
            msg = "stream_bytes: the device is serving a transport; read from that instead"
            raise RuntimeError(msg)
        paced, self.paced = self.paced, False
        try:
            if not self.streaming:
                self._start_streaming(int(P.Mode.CONTINUOUS), 0.0)
            sent = 0
            while sent < count:
                for _, tel in self._produce(0.0):
                    sent += 1
                    yield tel
        finally:
            self.paced = paced
