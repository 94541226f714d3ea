"""A virtual LMS291 that speaks the real binary protocol on a pseudo-terminal or a TCP socket.

The device's state machine (power-on at 9600 baud, installation mode with password, variants
refusing 180°/0.25°, units, measuring modes, the config block, status, errors, type string), the
75 Hz mirror with the 0.5° interlace (the two turns measured 13.3 ms apart, so the scene moves
between them) and fault injection. Fed by any `RangeSource` (a range log, the simulator).

Device clock (deterministic, independent of wall time): mirror turn k happens at device time
k/75 s counted from the first request for continuous output; complete scan i of n turns uses
turns n·i … n·i + n − 1 and the source is asked for the times ``i * scan_period + beam_time``
(`beam_layout`), the same float expression as `ScanBlock.beam_times()` on the client's
``t = i * scan_period``. The real-time scan index (config C bit 1) carries i mod 256.
"""

from __future__ import annotations

import collections
import contextlib
import errno
import logging
import os
import select
import socket
import termios
import threading
import time
import tty
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from drivers.lms2xx import protocol as P
from drivers.lms2xx.timing import BeamLayout, beam_layout
from drivers.source import Measurement, RangeSource
from workbench.scan import Label, ScanBlock

__all__ = [
    "DEFAULT_CONFIG",
    "DeviceCounters",
    "LogRangeSource",
    "RoomSource",
    "VirtualLMS291",
]

log = logging.getLogger(__name__)

TYPE_STRING = "LMS291;S05;V03.10    "  # 21 characters, like 'LMS200;301063;V02.06 '
#: factory configuration (34 bytes): no blanking, standard sensitivity, real-time indices off,
#: measuring mode 00 (8 m / 80 m, 13 bits), cm
DEFAULT_CONFIG = bytes(34)
#: termios speed constant → baud
_SPEEDS = {
    getattr(termios, f"B{b}"): b
    for b in (9600, 19200, 38400, 57600, 115200, 230400, 500000)
    if hasattr(termios, f"B{b}")
}
_BITS_PER_BYTE = 10  # 8N1


# -- range sources ---------------------------------------------------------------------------


class RoomSource:
    """The built-in scene: a 12 × 6 m room seen from its middle, an open doorway in the far
    wall (no echo), a pillar, and a person walking across at 1 m/s. Deterministic, no noise.

    Scanner at the origin looking along +x; walls at x = 6 m and y = ±3 m; the doorway
    (|y| < 0.5 m) opens onto nothing within range; pillar r = 0.3 m at (3.0, 1.5); the person
    (r = 0.25 m) at x = 2 m, y sweeping −2 … 2 m and back (period 8 s).
    """

    def __init__(self, *, depth: float = 6.0, half_width: float = 3.0) -> None:
        self.depth = depth
        self.half_width = half_width

    @staticmethod
    def _circle(
        ux: np.ndarray, uy: np.ndarray, cx: np.ndarray | float, cy: np.ndarray | float, r: float
    ) -> np.ndarray:
        b = ux * cx + uy * cy
        disc = b * b - (cx * cx + cy * cy - r * r)
        hit = (disc >= 0) & (b > 0)
        d = b - np.sqrt(np.where(hit, disc, 0.0))
        return np.where(hit & (d > 0), d, np.inf)

    def person_y(self, times: np.ndarray) -> np.ndarray:
        phase = np.mod(times, 8.0) / 8.0
        return -2.0 + 4.0 * (1.0 - np.abs(2.0 * phase - 1.0))

    def measure(self, times: np.ndarray, angles: np.ndarray) -> Measurement:
        ux, uy = np.cos(angles), np.sin(angles)
        with np.errstate(divide="ignore", invalid="ignore"):
            d_front = np.where(ux > 1e-12, self.depth / ux, np.inf)
            y_front = d_front * uy
            d_front = np.where(np.abs(y_front) < 0.5, np.inf, d_front)  # the doorway
            d_side = np.where(np.abs(uy) > 1e-12, self.half_width / np.abs(uy), np.inf)
            d_side = np.where(
                d_side * ux <= self.depth, d_side, np.inf
            )  # the walls end at the far wall
        d = np.minimum(d_front, d_side)
        d = np.minimum(d, self._circle(ux, uy, 3.0, 1.5, 0.3))
        d = np.minimum(d, self._circle(ux, uy, 2.0, self.person_y(np.asarray(times)), 0.25))
        ranges = np.where(np.isfinite(d), d, np.nan)
        codes = np.where(np.isfinite(d), 0, 8191).astype(np.uint16)
        labels = np.where(np.isfinite(d), Label.VALID, Label.DROPOUT).astype(np.uint8)
        return Measurement(ranges=ranges, codes=codes, labels=labels)


class LogRangeSource:
    """A `RangeSource` replaying a range log: device time τ reads the scan whose
    ``t − t[0] ≤ τ`` (the latest started), at the nearest logged beam angle.

    Parameters
    ----------
    block : ScanBlock
        The log. Scans at the device's scan period replay exactly (scan i → log scan i).
    loop : bool
        Start again from the first scan after the last one (for a device that runs until stopped).
    max_angle_error : float
        Beams further than this (rad) from any logged beam read 'no echo'.
    """

    def __init__(
        self, block: ScanBlock, *, loop: bool = True, max_angle_error: float = np.deg2rad(0.3)
    ) -> None:
        if block.n_scans < 1:
            msg = "LogRangeSource: the range log has no scans"
            raise ValueError(msg)
        self.block = block
        self.loop = loop
        self.max_angle_error = max_angle_error
        self._t = block.t - block.t[0]
        step = float(np.median(np.diff(self._t))) if block.n_scans > 1 else 1.0
        self._duration = float(self._t[-1]) + step
        self._order = np.argsort(block.angles)
        self._sorted = block.angles[self._order]

    def measure(self, times: np.ndarray, angles: np.ndarray) -> Measurement:
        times = np.asarray(times, dtype=np.float64)
        tau = np.mod(times, self._duration) if self.loop else times
        scan = np.clip(
            np.searchsorted(self._t, tau + 1e-9, side="right") - 1, 0, self.block.n_scans - 1
        )
        k = np.clip(np.searchsorted(self._sorted, angles), 1, max(1, self._sorted.size - 1))
        k0 = np.clip(k - 1, 0, self._sorted.size - 1)
        k1 = np.clip(k, 0, self._sorted.size - 1)
        nearer = np.where(
            np.abs(self._sorted[k1] - angles) < np.abs(self._sorted[k0] - angles), k1, k0
        )
        beam = self._order[nearer]
        ranges = self.block.ranges[scan, beam].copy()
        far = np.abs(self.block.angles[beam] - angles) > self.max_angle_error
        if not self.loop:
            far |= times > self._duration
        ranges[far] = np.nan
        nan = np.isnan(ranges)
        if self.block.codes is not None:
            codes = np.where(nan, self.block.codes[scan, beam], 0).astype(np.uint16)
            codes[nan & (codes < 8183)] = 8191
        else:
            codes = np.where(nan, 8191, 0).astype(np.uint16)
        labels = self.block.labels[scan, beam].copy() if self.block.labels is not None else None
        return Measurement(ranges=ranges, codes=codes, labels=labels)


# -- the device ----------------------------------------------------------------------------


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


class _Link:
    """One transport end: a pty master or a connected socket."""

    def __init__(self, fd: int, *, kind: str, sock: socket.socket | None = None) -> None:
        self.fd = fd
        self.kind = kind
        self.sock = sock

    def speed(self) -> int | None:
        """The client's line speed (pty: the slave's termios, read on the master); None: no line."""
        if self.kind != "pty":
            return None
        try:
            attrs = termios.tcgetattr(self.fd)
        except termios.error:
            return -1
        return _SPEEDS.get(attrs[4], -1)

    def read(self) -> bytes:
        if self.sock is not None:
            return self.sock.recv(4096)
        return os.read(self.fd, 4096)

    def write(self, data: bytes) -> int:
        if self.sock is not None:
            return self.sock.send(data)
        return os.write(self.fd, data)


class VirtualLMS291:
    """A virtual SICK LMS291 (see the module docstring for its clock).

    Parameters
    ----------
    source : RangeSource, optional
        What the beams measure; default `RoomSource()`.
    paced : bool
        True: output follows the mirror (scan i leaves when complete, at device time
        (i + 1)·scan_period) and the link (10 bits per byte at the current baud), in wall time.
        False: as fast as the client reads (same scans, same bytes, same scan indices).
    seed : int
        Seeds the fault injection and the mismatch garbage.
    garble_rate, truncate_rate, noise_rate : float
        Per streamed B0 telegram: probability of corrupting it (one of: a bit flip, a dropped
        byte, an inserted byte, a 2–8 byte burst — what a UART sees), of cutting it short, of
        garbage bytes before it.
    nak_rate : float
        Per valid request: probability of answering NAK without acting on it.
    split_writes : bool
        Write every output in random 1–64 byte pieces (exercises reassembly).
    mismatch : {'garbage', 'silent'}
        What the client receives while its line speed differs from the device's (pty only).
    power_on_baud : int
        The speed after power-on and reset (9600 unless a permanent baud is stored).
    variant : (fov_deg, resolution_deg)
    config : bytes, optional
        The 34-byte (or 32-byte) configuration block; default `DEFAULT_CONFIG`.
    boot_s : float
        Seconds from a reset to the power-on telegram (paced mode only).
    history : int
        How many recent scans to keep (`sent_words`, `labels`) for checking a client.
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
    ) -> None:
        for name, rate in (
            ("garble_rate", garble_rate),
            ("truncate_rate", truncate_rate),
            ("noise_rate", noise_rate),
            ("nak_rate", nak_rate),
        ):
            if not 0.0 <= rate <= 1.0:
                msg = f"VirtualLMS291: {name} must be within 0 … 1, got {rate!r}"
                raise ValueError(msg)
        if mismatch not in ("garbage", "silent"):
            msg = f"VirtualLMS291: mismatch must be 'garbage' or 'silent', got {mismatch!r}"
            raise ValueError(msg)
        if power_on_baud not in P.BAUD_CODES:
            msg = f"VirtualLMS291: power_on_baud must be one of {sorted(P.BAUD_CODES)}, got {power_on_baud!r}"
            raise ValueError(msg)
        self.source: RangeSource = source if source is not None else RoomSource()
        self.paced = paced
        self.garble_rate = garble_rate
        self.truncate_rate = truncate_rate
        self.noise_rate = noise_rate
        self.nak_rate = nak_rate
        self.split_writes = split_writes
        self.mismatch = mismatch
        self.power_on_baud = power_on_baud
        self.type_string = type_string
        self.boot_s = boot_s
        self.counters = DeviceCounters()
        # faults from one generator, timing-dependent line effects from another, so the faults
        # hit the same scans whatever the wall clock does
        self._rng = np.random.default_rng(seed)
        self._line_rng = np.random.default_rng([seed, 1])
        self._config = P.ConfigBlock(DEFAULT_CONFIG if config is None else config)
        self._variant = (int(variant[0]), float(variant[1]))
        self._layout = beam_layout(*self._variant)
        self.baud = power_on_baud
        self.mode = int(P.Mode.REQUEST)
        self._parser = P.TelegramParser(replies=False)
        self._history_len = history
        self._sent: collections.OrderedDict[int, np.ndarray] = collections.OrderedDict()
        self._labels: collections.OrderedDict[int, np.ndarray] = collections.OrderedDict()
        self.garbled_scans: list[int] = []
        # the mirror clock
        self._origin: float | None = None  # wall time of device time 0 (paced)
        self._next_scan = 0
        self._link_free = 0.0  # device time when the link is free again
        self._request_scan = 0  # next index for 30 01 outside continuous mode (unpaced)
        self._telegram_index = 0
        self._booting_until: float | None = None
        # transport
        self._queue: collections.deque[list[Any]] = collections.deque()
        self._lock = threading.RLock()
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()
        self._wake_r, self._wake_w = -1, -1
        self._link: _Link | None = None
        self._kind: str | None = None
        self._slave_keep: int = -1
        self._slave_path: str | None = None
        self._link_path: Path | None = None
        self._listener: socket.socket | None = None
        self._down_until: float | None = None
        self._silent_until = 0.0
        self._blocked = False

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
    def _measure_scan(self, i: int) -> np.ndarray:
        lay = self._layout
        n = lay.n_beams
        ranges = np.empty(n)
        codes = np.zeros(n, np.uint16)
        labels: np.ndarray | None = None
        t_scan = i * lay.scan_period
        for turn in range(lay.n_turns):
            sel = np.flatnonzero(lay.turn == turn)
            m = self.source.measure(t_scan + lay.beam_time[sel], lay.angles[sel])
            if np.shape(m.ranges) != sel.shape or np.shape(m.codes) != sel.shape:
                msg = f"range source returned ranges {np.shape(m.ranges)} / codes {np.shape(m.codes)} for {sel.size} beams"
                raise ValueError(msg)
            ranges[sel] = m.ranges
            codes[sel] = m.codes
            if m.labels is not None:
                if labels is None:
                    labels = np.zeros(n, np.uint8)
                labels[sel] = m.labels
        self.counters.scans_measured += 1
        words = P.encode_ranges(
            ranges, codes, units=self.units, measuring_mode=self._config.measuring_mode
        )
        self._remember(self._sent, i, words)
        if labels is not None:
            self._remember(self._labels, i, labels)
        return words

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
        return nbytes * _BITS_PER_BYTE / self.baud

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

    def _produce(self, wall: float) -> list[tuple[float, bytes]]:
        """The stream telegrams due by `wall` (paced) or the next one (unpaced): (device time, bytes)."""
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
            self._next_scan += 1
            if done < self._link_free - 1e-12:
                self.counters.scans_skipped += 1
                continue
            if self.mode == P.Mode.PARTIAL:
                words = self._measure_scan(i)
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
                tel = self._b0(self._measure_scan(i), i)
            self._link_free = done + self._frame_time(len(tel))
            out.append((done, self._inject(tel, i)))
            self.counters.telegrams_sent += 1 if self.mode != P.Mode.PARTIAL else lay.n_turns
            if not self.paced:
                break
        return out

    # -- faults --------------------------------------------------------------------------
    def _inject(self, tel: bytes, scan_index: int) -> bytes:
        rng = self._rng
        out = tel
        if self.garble_rate and rng.random() < self.garble_rate:
            b = bytearray(tel)
            kind = int(rng.integers(4))
            pos = int(rng.integers(len(b)))
            if kind == 0:  # a bit flipped by a noise spike
                b[pos] ^= 1 << int(rng.integers(8))
            elif kind == 1:  # a byte lost (receiver overrun)
                del b[pos]
            elif kind == 2:  # a stray byte
                b.insert(pos, int(rng.integers(256)))
            else:  # a burst of noise over 2–8 bytes
                k = int(rng.integers(2, 9))
                burst = rng.integers(0, 256, k, dtype=np.uint8).tobytes()
                b[pos : pos + k] = burst
            if bytes(b) != tel:
                self.counters.garbled += 1
                self.garbled_scans.append(scan_index)
                out = bytes(b)
        elif self.truncate_rate and rng.random() < self.truncate_rate:
            self.counters.truncated += 1
            self.garbled_scans.append(scan_index)
            out = tel[: int(rng.integers(1, len(tel)))]
        if self.noise_rate and rng.random() < self.noise_rate:
            self.counters.noise_bursts += 1
            out = self._noise(int(rng.integers(1, 40)), rng) + out
        return out

    @staticmethod
    def _noise(n: int, rng: np.random.Generator) -> bytes:
        # line noise: never an STX, so it cannot start a frame of its own
        junk = rng.integers(0, 256, n, dtype=np.uint8)
        junk[junk == P.STX] = 0xFF
        return junk.tobytes()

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
            if self.nak_rate and self._rng.random() < self.nak_rate:
                self.counters.naks_sent += 1
                self.counters.injected_naks += 1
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
        if self._thread is not None:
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

    # -- transports ----------------------------------------------------------------------
    def __enter__(self) -> VirtualLMS291:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def serve_pty(self, link: str | Path | None = None) -> str:
        """Serve on a new pseudo-terminal; returns the path the client opens (as /dev/ttyUSB0).

        With `link`, a symlink at that path points to the slave and moves to the new pty after
        a `disconnect` (as udev's /dev/serial/by-id links do), so a client can reconnect.
        """
        self._check_not_serving()
        self._kind = "pty"
        self._link_path = Path(link) if link is not None else None
        self._open_pty()
        self._start_thread()
        return str(self._link_path) if self._link_path is not None else str(self._slave_path)

    def serve_tcp(self, host: str = "127.0.0.1", port: int = 0) -> tuple[str, int]:
        """Serve on TCP (one client at a time, as a serial-to-Ethernet converter); returns the
        bound (host, port). The line speed follows the device."""
        self._check_not_serving()
        self._kind = "tcp"
        srv = socket.create_server((host, port), reuse_port=False)
        srv.setblocking(False)
        self._listener = srv
        self._start_thread()
        addr = srv.getsockname()
        return str(addr[0]), int(addr[1])

    @property
    def path(self) -> str | None:
        """The path a client opens (the link, else the pty slave)."""
        if self._link_path is not None:
            return str(self._link_path)
        return self._slave_path

    def _check_not_serving(self) -> None:
        if self._thread is not None:
            msg = "VirtualLMS291 is already serving; make another device for another port"
            raise RuntimeError(msg)

    def _open_pty(self) -> None:
        master, slave = os.openpty()
        tty.setraw(slave)
        os.set_blocking(master, False)
        self._slave_keep = slave  # held open: the master never sees a hang-up between clients
        self._slave_path = os.ttyname(slave)
        self._link = _Link(master, kind="pty")
        if self._link_path is not None:
            from workbench.atomic import symlink_atomic

            symlink_atomic(self._slave_path, self._link_path)

    def _close_pty(self) -> None:
        if self._link is not None:
            with contextlib.suppress(OSError):
                os.close(self._link.fd)
        if self._slave_keep >= 0:
            with contextlib.suppress(OSError):
                os.close(self._slave_keep)
        self._link = None
        self._slave_keep = -1
        if self._link_path is not None:
            with contextlib.suppress(FileNotFoundError):
                self._link_path.unlink()

    def _start_thread(self) -> None:
        self._wake_r, self._wake_w = os.pipe()
        os.set_blocking(self._wake_r, False)
        self._stop.clear()
        with self._lock:
            # power-on: the ID telegram at the power-on baud
            self._queue.append([0.0, self._power_on_telegram()])
        self._thread = threading.Thread(target=self._run, name="virtual-lms291", daemon=True)
        self._thread.start()

    def _wake(self) -> None:
        if self._wake_w >= 0:
            with contextlib.suppress(OSError):
                os.write(self._wake_w, b"x")

    def close(self) -> None:
        """Stop serving and release the pty or socket."""
        if self._thread is None:
            return
        self._stop.set()
        self._wake()
        self._thread.join(timeout=5.0)
        self._thread = None
        self._close_pty() if self._kind == "pty" else self._close_tcp()
        for fd in (self._wake_r, self._wake_w):
            with contextlib.suppress(OSError):
                os.close(fd)
        self._wake_r = self._wake_w = -1

    def _close_tcp(self) -> None:
        if self._link is not None and self._link.sock is not None:
            with contextlib.suppress(OSError):
                self._link.sock.close()
        self._link = None
        if self._listener is not None:
            self._listener.close()
            self._listener = None

    def disconnect(self, duration_s: float = 0.5) -> None:
        """Pull the cable for `duration_s`: the pty (or the TCP connection) goes away; a pty
        comes back as a new pseudo-terminal behind the same `link`. The device keeps running."""
        with self._lock:
            self._down_until = time.monotonic() + duration_s
            self.counters.disconnects += 1
        self._wake()

    def silence(self, duration_s: float) -> None:
        """Send nothing at all for `duration_s` (replies and scans are swallowed)."""
        with self._lock:
            self._silent_until = time.monotonic() + duration_s
        self._wake()

    # -- the serving loop ---------------------------------------------------------------
    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                self._cycle()
        except Exception:  # a crash here must be visible in the test log, not a silent hang
            log.exception("virtual LMS291 stopped")
            raise

    def _link_down(self, now: float) -> bool:
        if self._down_until is None:
            return False
        if self._link is not None:  # take it down now
            if self._kind == "pty":
                self._close_pty()
            else:
                self._close_tcp_client()
            self._queue.clear()
            self._parser.reset()
        if now < self._down_until:
            return True
        self._down_until = None
        if self._kind == "pty":
            self._open_pty()
        return False

    def _close_tcp_client(self) -> None:
        if self._link is not None and self._link.sock is not None:
            with contextlib.suppress(OSError):
                self._link.sock.close()
        self._link = None

    def _cycle(self) -> None:
        now = time.monotonic()
        with self._lock:
            down = self._link_down(now)
            if self._booting_until is not None and now >= self._booting_until:
                self._booting_until = None
                self._queue.append([now, self._power_on_telegram()])
            # unpaced, the mirror only turns when somebody listens (no racing ahead while silent)
            listening = (
                self._link is not None and len(self._queue) < 2 and now >= self._silent_until
            )
            if not down and (self.paced or listening):
                for done, tel in self._produce(now):
                    self._enqueue(
                        tel, self._origin + done if self.paced and self._origin is not None else now
                    )
            elif self.paced:
                for _ in self._produce(now):  # the mirror turns on; the bytes go nowhere
                    pass
            self._flush_due(now)
            timeout = self._timeout(now)
        rlist = [self._wake_r]
        wlist: list[int] = []
        if self._link is not None:
            rlist.append(self._link.fd)
            if self._blocked:
                wlist.append(self._link.fd)
        if self._listener is not None and self._link is None and not down:
            rlist.append(self._listener.fileno())
        try:
            readable, _, _ = select.select(rlist, wlist, [], timeout)
        except (OSError, ValueError):
            return
        if self._wake_r in readable:
            with contextlib.suppress(OSError):
                os.read(self._wake_r, 4096)
        if self._listener is not None and self._listener.fileno() in readable:
            self._accept()
        if self._link is not None and self._link.fd in readable:
            self._read_link()
        self._blocked = False

    def _accept(self) -> None:
        assert self._listener is not None
        try:
            conn, _ = self._listener.accept()
        except OSError:
            return
        conn.setblocking(False)
        conn.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._link = _Link(conn.fileno(), kind="tcp", sock=conn)
        self._parser.reset()

    def _read_link(self) -> None:
        link = self._link
        assert link is not None
        try:
            data = link.read()
        except BlockingIOError:
            return
        except OSError as err:
            if err.errno == errno.EIO:  # pty without a client
                time.sleep(0.01)
                return
            data = b""
        if not data:
            if link.kind == "tcp":
                self._close_tcp_client()
            return
        with self._lock:
            speed = link.speed()
            if speed is not None and speed != self.baud:
                self.counters.rx_mismatched += len(data)
                return
            now = time.monotonic()
            for item in self._receive(data, now):
                if isinstance(item, bytes):
                    self._enqueue(item, now)
                else:  # an action (new baud, start streaming) right after what precedes it
                    self._queue.append([max(now, self._queue[-1][0]) if self._queue else now, item])

    def _enqueue(self, data: bytes, start: float) -> None:
        """Queue bytes to leave from wall time `start` on, paced at the current baud."""
        if not self.paced:
            self._queue.append([0.0, data])
            return
        last = self._queue[-1][0] if self._queue else 0.0
        t = max(start, last)
        step = max(1, int(self.baud / _BITS_PER_BYTE * 0.004))  # ≈ 4 ms of line time per write
        for k in range(0, len(data), step):
            piece = data[k : k + step]
            t += self._frame_time(len(piece))
            self._queue.append([t, piece])

    def _timeout(self, now: float) -> float:
        deadlines = [now + 0.05]
        if self._down_until is not None:
            deadlines.append(self._down_until)
        if self._booting_until is not None:
            deadlines.append(self._booting_until)
        if self._queue:
            deadlines.append(self._queue[0][0] if self.paced else now)
        if self.streaming and self._link is not None:
            if self.paced and self._origin is not None:
                deadlines.append(self._origin + (self._next_scan + 1) * self._layout.scan_period)
            elif not self.paced and not self._queue:
                deadlines.append(now)
        return max(0.0, min(deadlines) - now) if not self._blocked else 0.05

    def _flush_due(self, now: float) -> None:
        q = self._queue
        while q and (not self.paced or q[0][0] <= now):
            item = q[0][1]
            if callable(item):
                q.popleft()
                item()
                continue
            if self._link is None:
                q.popleft()
                continue
            if now < self._silent_until:
                self.counters.silenced += 1
                q.popleft()
                continue
            data = item
            speed = self._link.speed()
            if speed is not None and speed != self.baud:
                self.counters.tx_mismatched += 1
                q.popleft()
                if self.mismatch == "garbage":
                    ratio = speed / self.baud if speed > 0 else 1.0
                    n = int(np.clip(round(len(data) * ratio), 1, 4 * len(data)))
                    self._write_all(self._noise(n, self._line_rng), drop_on_block=True)
                continue
            if self.split_writes and len(data) > 1:
                cuts = np.sort(
                    self._line_rng.integers(1, len(data), min(len(data) - 1, 1 + len(data) // 48))
                )
                pieces = [
                    data[a:b] for a, b in zip([0, *cuts], [*cuts, len(data)], strict=True) if b > a
                ]
            else:
                pieces = [data]
            q.popleft()
            for k, piece in enumerate(pieces):
                rest = self._write_all(piece, drop_on_block=self.paced)
                if rest:
                    # unpaced back-pressure: keep the unwritten tail at the head of the queue
                    q.appendleft([0.0, rest + b"".join(pieces[k + 1 :])])
                    self._blocked = True
                    return
                if self.split_writes and len(pieces) > 1:
                    time.sleep(0.0002)

    def _write_all(self, data: bytes, *, drop_on_block: bool) -> bytes:
        """Write what the transport takes; returns the rest (dropped when `drop_on_block`)."""
        link = self._link
        assert link is not None
        view = memoryview(data)
        while view:
            try:
                n = link.write(bytes(view))
            except BlockingIOError:
                n = 0
            except OSError:
                self._queue.clear()
                return b""
            if n == 0:
                if drop_on_block:
                    self.counters.overruns += 1
                    return b""
                return bytes(view)
            view = view[n:]
        return b""
