"""Compiled kernels (numba) for the LMS2xx parser's hot path, each beside the reference it
replaces (tests/drivers/lms2xx/test_kernels.py holds them together, bit for bit):

================  ==============================================================
kernel            its reference (`drivers.lms2xx.protocol`)
================  ==============================================================
`frame_crcs`      `protocol.crc16_frames` (numpy, table-driven across frames) and
                  `protocol.crc16_reference` (the CRC16_GEN_POL 0x8005 loop): the
                  CRC of every complete frame back to back in a buffer
`decode_words`    `protocol.decode_words` (numpy tables): a B0 telegram's values
                  to ranges, masked values, special codes and flag bits
`screen_values`   `screen.PlausibilityScreen._values_reference` (numpy): the
                  readings a bit flip away from their surface
================  ==============================================================

The loop is the reference loop itself, branch-free; the frame walk is only a guess at where
the frames are (`TelegramParser._scan` decides, and computes any other CRC itself). Compiled
on first use and cached on disk (``cache=True``). ``WORKBENCH_LMS2XX_KERNELS=0`` makes the
parser use the numpy `crc16_frames`, the decoder its tables and the screen its numpy reference:
each call reads the switch (`workbench.switches`). A reply parser loads the kernels when it is
made (`warm`), so that a compile never falls inside a transaction's timeout.
"""

from __future__ import annotations

import time

import numpy as np
from numba import njit

from workbench import switches

__all__ = [
    "ENV",
    "compile_all",
    "decode_words",
    "enabled",
    "frame_crcs",
    "screen_values",
    "warm",
]

#: the environment variable; 0, false, no or off select the numpy path
ENV = switches.LMS2XX


def enabled() -> bool:
    """True unless ``WORKBENCH_LMS2XX_KERNELS`` is ``0`` (or ``false``/``no``/``off``)."""
    return switches.enabled(ENV)


@njit(cache=True, nogil=True)
def _crc(buf: np.ndarray, start: int, n: int) -> int:
    """`protocol.crc16_reference` of buf[start : start + n] (the branch as arithmetic)."""
    crc = 0
    prev = 0
    for k in range(start, start + n):
        cur = buf[k]
        crc = ((crc << 1) & 0xFFFF) ^ (((crc >> 15) & 1) * 0x8005)
        crc ^= (prev << 8) | cur
        prev = cur
    return crc


@njit(cache=True, nogil=True)
def frame_crcs(buf: np.ndarray, stx: int, max_len: int) -> tuple[np.ndarray, np.ndarray]:
    """The frames back to back from the first STX of `buf` (uint8): (starts, crcs), int64.

    A frame at i is STX, ADR, LEN (u16 LE ≤ `max_len`), LEN bytes, CRC (2 bytes); its CRC is
    computed over its first 4 + LEN bytes. The walk stops at the first frame that does not
    fit in the buffer; after a frame it goes on at the next STX.
    """
    n = buf.size
    starts = np.empty(n // 8 + 1, np.int64)
    crcs = np.empty(n // 8 + 1, np.int64)
    k = 0
    i = 0
    while i < n and buf[i] != stx:
        i += 1
    while i + 4 <= n:
        length = buf[i + 2] | (np.int64(buf[i + 3]) << 8)
        end = i + 6 + length
        if end > n or length > max_len:
            break
        starts[k] = i
        crcs[k] = _crc(buf, i, 4 + length)
        k += 1
        i = end
        while i < n and buf[i] != stx:
            i += 1
    return starts[:k], crcs[:k]


@njit(cache=True, nogil=True)
def decode_words(
    data: np.ndarray, n: int, mask: int, scale: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """`protocol.decode_words` of B0 data bytes (uint8: the count word, then n words LE):
    ranges = value / scale (NaN for a special code ≥ mask − 8), values, codes, flags."""
    ranges = np.empty(n)
    values = np.empty(n, np.uint16)
    codes = np.empty(n, np.uint16)
    flags = np.empty(n, np.uint16)
    shift = 0
    while shift < 16 and (mask >> shift) & 1:
        shift += 1
    for k in range(n):
        w = np.int64(data[2 + 2 * k]) | (np.int64(data[3 + 2 * k]) << 8)
        v = w & mask
        values[k] = v
        special = v >= mask - 8
        ranges[k] = np.nan if special else v / scale
        codes[k] = v if special else 0
        flags[k] = (w >> shift) if shift < 16 else 0
    return ranges, values, codes, flags


@njit(cache=True, nogil=True)
def screen_values(
    v: np.ndarray,
    prev: np.ndarray,
    code: int,
    masks: np.ndarray,
    par: np.ndarray,
    out: np.ndarray,
) -> bool:
    """`PlausibilityScreen._values_reference` in one pass over the beams: `out[i]` where beam i
    fits none of its references (neighbours, the lines through them, the previous scan) and one
    undone flip of `masks` fits both sides closely; False, `out` all False, when the scan is no
    scan of surfaces (fewer than half the beams fit their right neighbour). `prev`: the previous
    scan's values or an empty array; `par` = (abs_tol, rel_tol, lonely, fit_abs, fit_rel), the
    tolerances in the values' units. The reference's integer and float64 operations."""
    abs_tol, rel_tol, lonely, fit_abs, fit_rel = par[0], par[1], par[2], par[3], par[4]
    n = v.size
    k = 7 if prev.size == n and n > 0 else 6
    r = np.empty(k, np.int64)
    tol = np.empty(k, np.float64)
    right_fits = 0
    for i in range(n):
        out[i] = False
        r[0] = v[i - 1] if i >= 1 else -1
        r[1] = v[i - 2] if i >= 2 else -1
        r[3] = v[i + 1] if i + 1 < n else -1
        r[4] = v[i + 2] if i + 2 < n else -1
        r[2] = 2 * r[0] - r[1] if r[0] >= 0 and r[1] >= 0 else -1
        r[5] = 2 * r[3] - r[4] if r[3] >= 0 and r[4] >= 0 else -1
        if k == 7:
            r[6] = prev[i]
        for j in range(k):
            tol[j] = max(abs_tol, rel_tol * r[j]) if 0 <= r[j] < code else 0.0
        for line, a, b in ((2, 0, 1), (5, 3, 4)):
            if abs(r[a] - r[b]) > max(tol[a], tol[b]):
                r[line] = -1
                tol[line] = 0.0
        vi = v[i]
        any_fit = False
        all_valued = True
        for j in range(k):
            present = r[j] >= 0
            if not (present and r[j] < code):
                all_valued = False
            if present and abs(vi - r[j]) <= lonely * tol[j]:
                any_fit = True
                if j == 3 and i < n - 1:
                    right_fits += 1
        if not (r[0] >= 0 and r[3] >= 0) or any_fit or not (vi < code or all_valued):
            continue
        # lonely: does one flip undone fit closely on both sides?
        for f in range(masks.size):
            x = vi ^ masks[f]
            left = False
            right = False
            for j in range(6):
                if r[j] >= 0 and r[j] < code:  # valued: a code has no fit tolerance
                    fit_tol = max(fit_abs, fit_rel * r[j])
                elif r[j] >= 0:
                    fit_tol = 0.0
                else:
                    continue
                if abs(x - r[j]) <= fit_tol:
                    if j < 3:
                        left = True
                    else:
                        right = True
            if left and right:
                out[i] = True
                break
    if n > 1 and right_fits / (n - 1) < 0.5:
        for i in range(n):
            out[i] = False
        return False
    return True


def warm() -> None:
    """Load the parser's kernels from numba's cache (or compile them) now: a reply parser calls
    it when it is made, not when the first stream arrives."""
    frame_crcs(np.zeros(8, np.uint8), 0x02, 812)
    decode_words(np.zeros(4, np.uint8), 1, 0x1FFF, 100.0)


def compile_all() -> float:
    """Compile (or load from the cache) every kernel with the argument types the parser and the
    screen pass; returns the seconds it took (`workbench.app.kernels.prepare`: before the first
    telegram, so that no scan waits for a compile while the port fills)."""
    from drivers.lms2xx.telegram import MAX_LEN, STX, Reply, reply

    start = time.perf_counter()
    frames = np.frombuffer(reply(Reply.MODE, b"\x00") * 2, np.uint8)
    data = np.frombuffer(bytes(4), np.uint8)
    for writable in (False, True):  # numba specialises on it: bytes read-only, a buffer not
        frame_crcs(frames.copy() if writable else frames, STX, MAX_LEN)
        decode_words(data.copy() if writable else data, 1, 0x1FFF, 100.0)
    v = np.full(8, 100, np.int64)
    par = np.array([0.05, 0.03, 3.0, 0.02, 0.01])
    masks = np.array([1, 2, 4], np.int64)
    out = np.zeros(8, np.bool_)
    screen_values(v, np.empty(0, np.int64), 8183, masks, par, out)
    screen_values(v, v.copy(), 8183, masks, par, out)
    return time.perf_counter() - start
