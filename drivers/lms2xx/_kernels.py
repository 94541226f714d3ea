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
================  ==============================================================

The loop is the reference loop itself, branch-free; the frame walk is only a guess at where
the frames are (`TelegramParser._scan` decides, and computes any other CRC itself). Compiled
on first use and cached on disk (``cache=True``). ``WORKBENCH_LMS2XX_KERNELS=0`` makes the
parser use the numpy `crc16_frames`, and — when set before the first reply parser of the
process loads the kernels (`_switch._warm_kernels`) — the decoder its tables.
"""

from __future__ import annotations

import os

import numpy as np
from numba import njit

__all__ = ["ENV", "decode_words", "enabled", "frame_crcs"]

#: the environment variable; 0, false, no or off select the numpy path
ENV = "WORKBENCH_LMS2XX_KERNELS"


def enabled() -> bool:
    """True unless ``WORKBENCH_LMS2XX_KERNELS`` is ``0`` (or ``false``/``no``/``off``)."""
    return os.environ.get(ENV, "1").strip().lower() not in ("0", "false", "no", "off")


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
