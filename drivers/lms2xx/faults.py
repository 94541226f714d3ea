"""Fault injection for the virtual LMS291: what a noisy RS-422 line and a tired device do.

Per streamed B0 telegram: corrupt it (a bit flip, a dropped byte, an inserted byte, a 2–8 byte
burst — what a UART sees), cut it short, or put line noise before it; per request: answer NAK
without acting; per write: split it in random pieces; at a line-speed mismatch: garbage.
Faults draw from one generator and line effects from another (both seeded), so the faults hit
the same scans whatever the wall clock does.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from drivers.lms2xx import protocol as P
from workbench.errors import InputError

__all__ = ["FaultInjector", "noise"]

_RATES = ("garble_rate", "truncate_rate", "noise_rate", "nak_rate")


class _Counts(Protocol):  # the device's counters that faults add to
    garbled: int
    truncated: int
    noise_bursts: int
    naks_sent: int
    injected_naks: int


def noise(n: int, rng: np.random.Generator) -> bytes:
    """`n` bytes of line noise: never an STX, so it cannot start a frame of its own."""
    junk = rng.integers(0, 256, n, dtype=np.uint8)
    junk[junk == P.STX] = 0xFF
    return junk.tobytes()


class FaultInjector:
    """The fault rates (each 0 … 1), `split_writes` and `mismatch` ('garbage' | 'silent': what
    the client receives while its line speed differs), seeded by `seed`; counts into `counters`.

    `garbled_scans` lists the scan indices whose telegram was corrupted or cut.
    """

    def __init__(
        self,
        counters: _Counts,
        *,
        seed: int = 0,
        garble_rate: float = 0.0,
        truncate_rate: float = 0.0,
        noise_rate: float = 0.0,
        nak_rate: float = 0.0,
        split_writes: bool = False,
        mismatch: str = "garbage",
    ) -> None:
        rates = dict(zip(_RATES, (garble_rate, truncate_rate, noise_rate, nak_rate), strict=True))
        for name, rate in rates.items():
            if not 0.0 <= rate <= 1.0:
                msg = f"VirtualLMS291: {name} must be within 0 … 1, got {rate!r}"
                raise InputError(msg)
        if mismatch not in ("garbage", "silent"):
            msg = f"VirtualLMS291: mismatch must be 'garbage' or 'silent', got {mismatch!r}"
            raise InputError(msg)
        self.garble_rate = garble_rate
        self.truncate_rate = truncate_rate
        self.noise_rate = noise_rate
        self.nak_rate = nak_rate
        self.split_writes = split_writes
        self.mismatch = mismatch
        self.counters = counters
        self.garbled_scans: list[int] = []
        self.rng = np.random.default_rng(seed)
        self.line_rng = np.random.default_rng([seed, 1])

    def corrupt(self, tel: bytes, scan_index: int) -> bytes:
        """A streamed telegram as it leaves: garbled, cut or after noise (at their rates)."""
        rng = self.rng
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
            out = noise(int(rng.integers(1, 40)), rng) + out
        return out

    def refuse(self) -> bool:
        """Whether to answer this valid request with a NAK (counted)."""
        if self.nak_rate and self.rng.random() < self.nak_rate:
            self.counters.naks_sent += 1
            self.counters.injected_naks += 1
            return True
        return False

    def pieces(self, data: bytes) -> list[bytes]:
        """One write as the transport gets it: random 1–64 byte pieces with `split_writes`."""
        if not (self.split_writes and len(data) > 1):
            return [data]
        cuts = np.sort(
            self.line_rng.integers(1, len(data), min(len(data) - 1, 1 + len(data) // 48))
        )
        return [data[a:b] for a, b in zip([0, *cuts], [*cuts, len(data)], strict=True) if b > a]

    def mismatch_garbage(self, data: bytes, speed: int, baud: int) -> bytes | None:
        """What a client at `speed` receives of `data` sent at `baud`: garbage of about the same
        line time ('garbage') or nothing (None, 'silent')."""
        if self.mismatch != "garbage":
            return None
        ratio = speed / baud if speed > 0 else 1.0
        n = int(np.clip(round(len(data) * ratio), 1, 4 * len(data)))
        return noise(n, self.line_rng)
