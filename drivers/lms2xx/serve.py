"""The virtual LMS291 served on a pseudo-terminal or a TCP socket, by a thread.

`VirtualLMS291` is the state machine of `device.LMS291Device` plus its transports: the serving
loop that reads the client's bytes, answers, paces the stream at the mirror and at the line
speed (10 bits per byte at the current baud) — or, unpaced, keeps a bounded queue of telegrams
ahead of the client and writes them as fast as the transport takes them while worker threads
measure the next scans — sees the client's line speed on a pty (a mismatch turns into garbage
or silence), and can pull the cable (`disconnect`) or go quiet (`silence`).
"""

from __future__ import annotations

import collections
import concurrent.futures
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
from pathlib import Path
from typing import Any

from drivers.lms2xx.device import BITS_PER_BYTE, LMS291Device
from drivers.rangesource import RangeSource
from workbench.atomic import symlink_atomic

__all__ = ["VirtualLMS291"]

log = logging.getLogger(__name__)

#: unpaced: the most bytes put into one write
_MAX_WRITE = 1 << 16

#: termios speed constant → baud
_SPEEDS = {
    getattr(termios, f"B{b}"): b
    for b in (9600, 19200, 38400, 57600, 115200, 230400, 500000)
    if hasattr(termios, f"B{b}")
}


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


class VirtualLMS291(LMS291Device):
    """A virtual SICK LMS291 (see the module docstring for its clock).

    Parameters
    ----------
    source : RangeSource, optional
        What the beams measure; default `RoomSource()`.
    paced : bool
        True: output follows the mirror (scan i leaves when complete, at device time
        (i + 1)·scan_period) and the link (10 bits per byte at the current baud), in wall time.
        False: as fast as the client reads (same scans, same bytes, same scan indices): the
        scans are measured `batch_scans` per source call on worker threads, up to two batches
        ahead, and up to ``2 * batch_scans`` telegrams wait for the client (no lock-step).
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
    batch_scans : int
        Unpaced: scans per source call for a source with ``many_turns`` (1: one call per
        mirror turn, as paced).
    """

    def __init__(self, source: RangeSource | None = None, **kwargs: Any) -> None:
        super().__init__(source, **kwargs)
        self._queue: collections.deque[list[Any]] = collections.deque()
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
        self._draining = False  # unpaced: the head of the queue is the rest of a partial write

    @property
    def serving(self) -> bool:
        return self._thread is not None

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
        # unpaced, the next batch of scans is measured here while the serving thread writes
        self.workers = min(2, os.cpu_count() or 1)
        self._executor = concurrent.futures.ThreadPoolExecutor(
            self.workers, "virtual-lms291-mirror"
        )
        with self._lock:
            # power-on: the ID telegram at the power-on baud
            self._queue.append([0.0, self._power_on_telegram()])
        self._thread = threading.Thread(target=self._run, name="virtual-lms291", daemon=True)
        self._thread.start()

    def _measured(self) -> None:
        self._wake()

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
        if self._executor is not None:
            self._executor.shutdown(wait=True, cancel_futures=True)
            self._executor = None
            self._pending.clear()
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
            self._draining = False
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
            # unpaced, the mirror only turns when somebody listens (no racing ahead while
            # silent) and stays at most `_ahead_limit` telegrams ahead of the client
            # and never measures while a telegram is half written: the client would see a pause
            # inside a frame (longer than the LMS's 14 ms byte gap) and give the frame up
            room = self._ahead_limit() - len(self._queue)
            listening = (
                self._link is not None
                and room > 0
                and not self._draining
                and now >= self._silent_until
            )
            if not down and (self.paced or listening):
                for done, tel in self._produce(now, limit=max(1, room)):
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

    def _ahead_limit(self) -> int:
        """Unpaced: how many telegrams may wait for the client (two batches of measured scans)."""
        return max(2, 2 * self.batch_scans)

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
        step = max(1, int(self.baud / BITS_PER_BYTE * 0.004))  # ≈ 4 ms of line time per write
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
            elif not self.paced and not self._queue and self._ready(self._next_scan):
                deadlines.append(now)  # (else the worker's batch wakes the loop: `_measured`)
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
                garbage = self.faults.mismatch_garbage(data, speed, self.baud)
                if garbage is not None:
                    self._write_all(garbage, drop_on_block=True)
                continue
            q.popleft()
            if not self.paced and not self.split_writes:
                # unpaced: what is queued behind goes out in the same write (fewer system calls)
                more = [data]
                size = len(data)
                while q and size < _MAX_WRITE and isinstance(q[0][1], bytes | bytearray):
                    size += len(q[0][1])
                    more.append(q.popleft()[1])
                data = b"".join(more) if len(more) > 1 else data
            pieces = self.faults.pieces(data)
            for k, piece in enumerate(pieces):
                rest = self._write_all(piece, drop_on_block=self.paced)
                if rest:
                    # unpaced back-pressure: keep the unwritten tail at the head of the queue
                    q.appendleft([0.0, rest + b"".join(pieces[k + 1 :])])
                    self._blocked = self._draining = True
                    return
                self._draining = False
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
