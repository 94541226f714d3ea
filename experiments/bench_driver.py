"""Benchmarks of the LMS2xx driver: decode + CRC throughput on one core, scans/s through a real
pseudo-terminal at 500 kbaud (paced by the virtual mirror, and unpaced), and the fate of 100,000
telegrams with the paper's 0.9 % garbling (injected, rejected, delivered, undetected).

Run alone: ``.venv/bin/python -m experiments.bench_driver [--quick]``.
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import numpy as np

from drivers.lms2xx import _kernels
from drivers.lms2xx import protocol as P
from drivers.lms2xx.client import ClientCounters, LMS2xx, ScanAssembler
from drivers.lms2xx.virtual import DEFAULT_CONFIG, VirtualLMS291

SENSOR_READINGS_PER_S = 361 * 37.5


def _median_rate(runs: list[float]) -> float:
    return float(statistics.median(runs))


def bench_decode(quick: bool) -> dict:
    """Parser (framing + CRC) and B0 decoder over a stream of 361-value telegrams."""
    gen = np.random.default_rng(0)
    n = 2000 if quick else 20000
    tels = [
        P.encode_measurement(
            gen.integers(0, 8182, 361).astype(np.uint16), scan_index=i, telegram_index=i
        )
        for i in range(256)
    ]
    stream = b"".join(tels[i % 256] for i in range(n))

    def run() -> tuple[float, float]:
        parser = P.TelegramParser(events=False)
        t0, c0 = time.perf_counter(), time.thread_time()
        decoded = 0
        for k in range(0, len(stream), 4096):
            for tel in parser.feed(stream[k : k + 4096]):
                P.decode_measurement(tel)
                decoded += 1
        assert decoded == n
        return decoded / (time.perf_counter() - t0), decoded / (time.thread_time() - c0)

    run()  # warm-up: the compiled CRC loads from numba's cache (or compiles) here
    runs, cpu = zip(*(run() for _ in range(5)), strict=True)
    rate = _median_rate(list(runs))
    # the same with the numpy CRC (`crc16_frames`) instead of the compiled one
    env = os.environ.get(_kernels.ENV)
    os.environ[_kernels.ENV] = "0"
    try:
        numpy_rate = _median_rate([run()[0] for _ in range(5)])
    finally:
        if env is None:
            del os.environ[_kernels.ENV]
        else:
            os.environ[_kernels.ENV] = env
    load = " ".join(f"{v:.1f}" for v in os.getloadavg()) if hasattr(os, "getloadavg") else "n/a"
    return {
        "name": "lms2xx decode+CRC (361 values, one core)",
        "value": rate,
        "unit": "telegrams/s",
        "readings_per_s": rate * 361,
        "repeats": len(runs),
        "note": f"{rate / 75:.0f}x the sensor's 75 Hz; parser fed 4 KiB chunks, every telegram "
        f"decoded to metres; {_median_rate(list(cpu)):,.0f}/s in CPU time; numpy CRC instead "
        f"of the compiled one: {numpy_rate:,.0f}/s; target >= 50,000/s; load {load}",
    }


def bench_pty(quick: bool, *, paced: bool) -> dict:
    """Scans/s the client delivers from the virtual LMS291 on a pty at 500 kbaud."""
    n = (12 if quick else 75) if paced else (100 if quick else 1000)
    runs = []
    with VirtualLMS291(paced=paced) as dev:
        path = dev.serve_pty()
        with LMS2xx(path, baud=500000) as lms:
            for _ in range(5):
                hosts = [b.meta["host_time"] for b in lms.stream(n)]
                runs.append((n - 1) / (hosts[-1] - hosts[0]))
            lost = lms.counters.lost
    rate = _median_rate(runs)
    mode = (
        "paced (75 Hz mirror, 0.5 deg = 2 turns, link at 500 kbaud)"
        if paced
        else "unpaced (as fast as the client reads)"
    )
    return {
        "name": f"lms2xx scans through a pty at 500 kbaud, {'paced' if paced else 'unpaced'}",
        "value": rate,
        "unit": "scans/s",
        "readings_per_s": rate * 361,
        "repeats": len(runs),
        "note": f"{mode}; {n} scans per repeat; {lost} lost",
    }


def bench_garbling(quick: bool, *, rate: float = 0.009) -> list[dict]:
    """Telegrams with injected garbling through parser + assembler: what gets through?"""
    n = 5000 if quick else 100_000
    cfg = P.ConfigBlock(DEFAULT_CONFIG).with_(realtime_indices=True).raw
    dev = VirtualLMS291(paced=False, seed=2005, garble_rate=rate, config=cfg)
    dev.handle(P.request_baud(500000))
    counters = ClientCounters()
    asm = ScanAssembler(counters=counters, scan_index_origin=0)
    parser = P.TelegramParser(events=False)
    garbled = set()
    delivered = undetected = 0
    t0 = time.perf_counter()
    for chunk in dev.stream_bytes(n):
        for tel in parser.feed(chunk):
            block = asm.push(tel, 0.0)
            if block is None:
                continue
            delivered += 1
            i = block.meta["scan_index"]
            garbled.update(dev.garbled_scans)
            dev.garbled_scans.clear()
            if i in garbled or not np.array_equal(block.codes[0], dev.sent_words(i)):
                undetected += 1
    for tel in parser.flush():
        if asm.push(tel, 0.0) is not None:
            delivered += 1
    elapsed = time.perf_counter() - t0
    injected = dev.counters.garbled
    pc = parser.counters
    note = (
        f"{n} telegrams (361 values), {100 * rate:.1f} % garbled (bit flip, dropped byte, stray byte "
        f"or 2-8 byte burst); rejected = telegram-index gaps; parser: {pc.crc_failures} CRC failures, "
        f"{pc.bad_headers} bad headers, {pc.bytes_skipped} bytes skipped; {elapsed:.1f} s"
    )
    rows = [
        ("injected", injected),
        ("rejected", counters.lost),
        ("delivered", delivered),
        ("undetected", undetected),
    ]
    return [
        {
            "name": f"lms2xx garbling {100 * rate:.1f} %: {what}",
            "value": float(value),
            "unit": "telegrams",
            "readings_per_s": None,
            "repeats": 1,
            "note": note + ("" if what != "undetected" else " (must be 0)"),
        }
        for what, value in rows
    ]


def bench(quick: bool = False) -> list[dict]:
    return [
        bench_decode(quick),
        bench_pty(quick, paced=True),
        bench_pty(quick, paced=False),
        *bench_garbling(quick),
    ]


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--quick", action="store_true")
    args = ap.parse_args()
    rows = bench(args.quick)
    width = max(len(r["name"]) for r in rows)
    for r in rows:
        ratio = (
            ""
            if r["readings_per_s"] is None
            else f"  ({r['readings_per_s'] / SENSOR_READINGS_PER_S:.1f}x sensor)"
        )
        print(f"{r['name']:<{width}}  {r['value']:>12.1f} {r['unit']}{ratio}")
        print(f"{'':<{width}}  {r['note']}")


if __name__ == "__main__":
    main()
