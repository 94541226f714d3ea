"""The final dense analysis of the compiled map path: eq. (11) and (12) on a window, from the
tiles, in one pass over the rows.

==========================  ===============================================  =====================
kernel                      what it replaces (the numpy oracle)              agreement
==========================  ===============================================  =====================
`dense_terrain`             `analysis.analyse`'s dense part from the tiles:  bit for bit
                            `HeightMap.to_layers` (height, hits, unknown),
                            `smooth` (eq. 11, both smoothings in one pass
                            over the rows) and `gradient` (eq. 12)
`dense_field`               `TileGrid.dense` of one field                    bit for bit
`tile_extents`              `HeightMap.tile_extents`                         equal
==========================  ===============================================  =====================

Compiled on first use and cached on disk (``cache=True``); oracle tests in
tests/workbench/maps/test_kernels.py.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

__all__ = ["DenseParams", "dense_field", "dense_terrain", "tile_extents"]


class DenseParams(NamedTuple):
    """The parameters of `dense_terrain`, typed."""

    min_hits: int  #: points a cell needs to be seen by eq. (12)
    radius: int  #: eq. (11) radius R
    pad: int  #: ≥ 1, the margin `analyse` computes the gradient in
    weights: np.ndarray  #: ((2R+1)²,) float64 — eq. (11)'s kernel, row-major
    least: float  #: min_weight · total
    total: float  #: Σ weights
    mode: int  #: 0 metric, 1 paper
    quantum: float  #: eq. (7) height quantum (m)
    refill: bool  #: min_hits > 1 and metric: holes filled from the seen cells alone


# Constants written here, not imported (numba#1833: see `ticks`); held equal to the reference
# modules' by tests/workbench/maps/test_kernels.py.
_QUANTISE_EPS = 1e-9  # as heightmap.QUANTISE_EPS
_TILE_OFFSET = 1 << 20  # as tiles._TILE_OFFSET
_TILE_BITS_AXIS = 21  # as tiles._TILE_BITS_AXIS
_TILE_MASK_AXIS = (1 << _TILE_BITS_AXIS) - 1


@njit(cache=True, inline="always")
def _tile_key(tm, tn):
    return ((tm + _TILE_OFFSET) << _TILE_BITS_AXIS) | (tn + _TILE_OFFSET)


@njit(cache=True, inline="always")
def _find(keys, slots, key):
    """The slot of tile `key` in the sorted `keys` (TileGrid.directory), −1 if absent (as
    `ticks._find`)."""
    n = keys.size
    if n == 0:
        return -1
    base = 0
    while n > 1:
        half = n >> 1
        base = base + half if keys[base + half - 1] < key else base
        n -= half
    if keys[base] == key:
        return slots[base]
    return -1


@njit(cache=True)
def _tap_row(num, den, values, known, wt):
    """One tap of eq. (11) over a row: num += values·known·wt, den += known·wt (a loop of its
    own, so that it is vectorised)."""
    for j in range(num.size):
        q = known[j]
        num[j] += values[j] * q * wt
        den[j] += q * wt


@njit(cache=True)
def _taps3_row(num, den, v0, v1, v2, k0, k1, k2, w):
    """The 3 × 3 taps of eq. (11) (radius 1) over a row, each cell's sums in
    `scipy.ndimage.correlate`'s order (rows v0, v1, v2 start one column left of the first cell; vectorised over the row)."""
    w0, w1, w2, w3, w4, w5, w6, w7, w8 = w[0], w[1], w[2], w[3], w[4], w[5], w[6], w[7], w[8]
    for j in range(num.size):
        a = 0.0
        d = 0.0
        q = k0[j]
        a += v0[j] * q * w0
        d += q * w0
        q = k0[j + 1]
        a += v0[j + 1] * q * w1
        d += q * w1
        q = k0[j + 2]
        a += v0[j + 2] * q * w2
        d += q * w2
        q = k1[j]
        a += v1[j] * q * w3
        d += q * w3
        q = k1[j + 1]
        a += v1[j + 1] * q * w4
        d += q * w4
        q = k1[j + 2]
        a += v1[j + 2] * q * w5
        d += q * w5
        q = k2[j]
        a += v2[j] * q * w6
        d += q * w6
        q = k2[j + 1]
        a += v2[j + 1] * q * w7
        d += q * w7
        q = k2[j + 2]
        a += v2[j + 2] * q * w8
        d += q * w8
        num[j] = a
        den[j] = d


@njit(cache=True)
def _row_sums(vring, kring, weights, r, pi, p0, num, den):
    """Eq. (11)'s sums (Σ w·values, Σ w·known) of the cells (pi, p0 …) of a row into num, den;
    row k of the padded window is row k mod (2r + 1) of the rings."""
    fw = num.size
    span = 2 * r + 1
    if r == 1:
        a, b, c = (pi - 1) % 3, pi % 3, (pi + 1) % 3
        _taps3_row(
            num, den, vring[a, p0 - 1 : p0 + fw + 1], vring[b, p0 - 1 : p0 + fw + 1],
            vring[c, p0 - 1 : p0 + fw + 1], kring[a, p0 - 1 : p0 + fw + 1],
            kring[b, p0 - 1 : p0 + fw + 1], kring[c, p0 - 1 : p0 + fw + 1], weights,
        )  # fmt: skip
        return
    num.fill(0.0)
    den.fill(0.0)
    for ti in range(span):
        row = (pi + ti - r) % span
        for tj in range(span):
            c0 = p0 + tj - r
            _tap_row(
                num, den, vring[row, c0 : c0 + fw], kring[row, c0 : c0 + fw],
                weights[ti * span + tj],
            )  # fmt: skip


@njit(cache=True)
def _ring_sums(vring, sring, weights, r, pi, pj):
    """(Σ w·values·seen, Σ w·seen) over the (2r+1)² window around (pi, pj) from the rings, the
    taps in row-major order: `scipy.ndimage.correlate`'s sums in its order."""
    span = 2 * r + 1
    num = 0.0
    den = 0.0
    for ti in range(span):
        row = (pi + ti - r) % span
        for tj in range(span):
            wt = weights[ti * span + tj]
            q = sring[row, pj + tj - r]
            num += vring[row, pj + tj - r] * q * wt
            den += q * wt
    return num, den


@njit(cache=True)
def _prep_row(heights, hits, values, known, seen, mode, quantum, min_hits, inside, j0, j1):
    """One row of what eq. (11) and (12) read: `values` the heights (paper: quantised × quantum)
    and 0 where unknown, `known` a finite height, `seen` at least `min_hits` hits in the columns
    [j0, j1) of an `inside` row (False elsewhere)."""
    for j in range(values.size):
        h = heights[j]
        k = math.isfinite(h)
        known[j] = k
        if mode == 1:
            v = math.floor(h / quantum + _QUANTISE_EPS) * quantum
        else:
            v = h
        values[j] = v if k else 0.0
        seen[j] = inside and j0 <= j < j1 and hits[j] >= min_hits


@njit(cache=True, error_model="numpy")
def _smoothed_row(num, den, known, out, mode, least, total):
    """Eq. (11)'s smoothed heights of a row from its sums: normalised over the known weight
    (NaN without enough of it, unless the cell is known), or the paper's Σ w·A / Σ w."""
    for j in range(out.size):
        n_, d_ = num[j], den[j]
        if mode == 1:
            out[j] = n_ / total
        else:
            take = (known[j] or d_ >= least) and d_ > 0
            out[j] = n_ / d_ if take else np.nan


@njit(cache=True, error_model="numpy")
def _filled_row(num, den, heights, seen, hi, lo, ok, mode, least, quantum):
    """The heights eq. (12) sees along a row — the seen heights, the holes filled by eq. (11)
    from their sums (metric; paper: unknown) — as what its 3×3 max and min read: the heights
    with −inf / +inf for unknown (paper: the levels in quanta, 0 for unknown); `ok`: known."""
    for j in range(hi.size):
        n_, d_ = num[j], den[j]
        hole = n_ / d_ if mode != 1 and d_ >= least and d_ > 0 else np.nan
        v = heights[j] if seen[j] else hole
        fin = math.isfinite(v)
        ok[j] = fin
        if mode == 1:
            level = math.floor(v / quantum + _QUANTISE_EPS) if fin else 0.0
            hi[j] = level
            lo[j] = level
        else:
            hi[j] = v if fin else -np.inf
            lo[j] = v if fin else np.inf


@njit(cache=True)
def _step_row(a0, a1, a2, b0, b1, b2, ok, out, mode, quantum):
    """Eq. (12) along a row: the largest step from the centre to its 3×3 (rows a*/b* the max
    and min inputs above, at and below; the row's cells 1 … n), NaN where the centre is
    unknown; in metres (paper: whole quanta × quantum)."""
    for j in range(out.size):
        top = max(max(max(a0[j], a0[j + 1]), max(a0[j + 2], a1[j])),
                  max(max(a1[j + 1], a1[j + 2]), max(max(a2[j], a2[j + 1]), a2[j + 2])))  # fmt: skip
        low = min(min(min(b0[j], b0[j + 1]), min(b0[j + 2], b1[j])),
                  min(min(b1[j + 1], b1[j + 2]), min(min(b2[j], b2[j + 1]), b2[j + 2])))  # fmt: skip
        c = a1[j + 1]
        step = max(top - c, c - low)
        step = step * quantum if mode == 1 else step
        out[j] = step if ok[j + 1] else np.nan


@njit(cache=True)
def _row_slots(keys, slots, tm, tn0, out):
    """The slots of tiles (tm, tn0 …) of a tile row (−1: absent) into `out`."""
    for q in range(out.size):
        out[q] = _find(keys, slots, _tile_key(tm, tn0 + q))


@njit(cache=True)
def _pool_row(pool, fill, row_slots, bits, size, m, n0, out):
    """Cells (m, n0 …) of a pool field along a row into `out` (`fill` where the tile is absent;
    `row_slots` the slots of the tile row from tile n0 >> bits on)."""
    t = np.int64(1) << bits
    tmask = t - 1
    lm = (m & tmask) << bits
    tn0 = n0 >> bits
    j = 0
    w = out.size
    while j < w:
        n = n0 + j
        seg = min(w - j, t - (n & tmask))
        s = row_slots[(n >> bits) - tn0]
        if s < 0:
            for q in range(seg):
                out[j + q] = fill
        else:
            base = s * size + lm + (n & tmask)
            for q in range(seg):
                out[j + q] = pool[base + q]
        j += seg


@njit(cache=True)
def dense_field(pool, fill, keys, slots, bits, m0, n0, out):
    """`TileGrid.dense` of one field: cells [m0, m0 + H) × [n0, n0 + W) of `pool` (a TileGrid
    field, `keys`/`slots` its directory) into `out` (H, W), `fill` where there is no tile."""
    size = np.int64(1) << (2 * bits)
    h, w = out.shape
    tn0 = n0 >> bits
    row_slots = np.empty(((n0 + w - 1) >> bits) - tn0 + 1, np.int64)
    tm = np.int64(-1)
    for i in range(h):
        m = m0 + i
        if i == 0 or (m >> bits) != tm:
            tm = m >> bits
            _row_slots(keys, slots, tm, tn0, row_slots)
        _pool_row(pool, fill, row_slots, bits, size, m, n0, out[i])


@njit(cache=True, error_model="numpy")
def dense_terrain(
    height_pool, hits_pool, keys, slots, bits, m0, n0, params, height, hits, unknown, smoothed,
    gradient,
):  # fmt: skip
    """The dense layers `analysis.analyse` derives from the height map over the window of cells
    [m0, m0 + H) × [n0, n0 + W), in one pass over the rows, read straight from the tiles: the
    heights, hits and unknown cells (`HeightMap.to_layers`), the smoothed heights (eq. 11:
    `smooth` of the heights, normalised, or the paper's) and the gradient (eq. 12: `gradient` of
    `fill_gaps(seen heights, smooth(seen heights))`, or of the quantised seen heights, computed
    `pad` cells beyond the window as `analyse` does), the second smoothing only at the holes near
    a hit cell, where it is read. Each row's sums are taken tap by tap over the whole row
    (vectorised), and eq. (12) follows a row behind from three rows of what its 3×3 reads: no
    full-size temporaries.

    Parameters
    ----------
    height_pool, hits_pool : the height map's pools (`TileGrid.data`); keys, slots, bits : its
        directory and tile bits. params : DenseParams. What eq. (11) sums are the heights (paper: the quantised
        heights × quantum), 0 where unknown; a cell eq. (12) sees has at least `min_hits`
        points. With `refill` (min_hits > 1, metric) only the cells inside the window grown by
        `pad` are seen (the reference smooths the seen heights on that array, beyond it
        unknown), and the holes are filled from the seen cells alone; without, from the
        smoothed layer's sums.
    radius, weights (row-major (2R+1)²), least (= min_weight · total), total : eq. (11).
    pad : int ≥ 1 — the margin `analyse` computes the gradient in (2). mode : 0 metric, 1 paper.
    height, hits, unknown, smoothed, gradient : (H, W) float64, int32, bool, float64, float64 —
        written: the window's `height`, `hits`, `unknown`, `height_smoothed` and `gradient`
        layers; the same numbers as the reference, bit for bit (the sums taken in
        `scipy.ndimage.correlate`'s order, x·1 and x·0 exact).
    """
    min_hits, radius, pad, weights = params.min_hits, params.radius, params.pad, params.weights
    least, total, mode, quantum, refill = (
        params.least, params.total, params.mode, params.quantum, params.refill,
    )  # fmt: skip
    r = radius
    span = 2 * r + 1
    size = np.int64(1) << (2 * bits)
    hh, ww = height.shape
    off = r + pad  # the window's first row/column in the padded box the reference reads
    h_all, w_all = hh + 2 * off, ww + 2 * off
    ma, na = m0 - off, n0 - off  # the padded box's first cell
    fh, fw = hh + 2, ww + 2  # the window and the ring around it (eq. 12's 3×3 reads it)
    # rings of the 2r + 1 rows the sums read (row k of the box in ring row k mod span)
    hring = np.empty((span, w_all))
    vring = np.zeros((span, w_all))
    kring = np.zeros((span, w_all), np.bool_)
    sring = np.zeros((span, w_all), np.bool_)
    hit_row = np.empty(w_all, np.int32)
    tn0 = na >> bits
    row_slots = np.empty(((na + w_all - 1) >> bits) - tn0 + 1, np.int64)
    tm = np.int64(-1)
    # three rows of what eq. (12)'s 3×3 max and min read
    num = np.empty(fw)
    den = np.empty(fw)
    hi = np.empty((3, fw))
    lo = np.empty((3, fw))
    ok = np.empty((3, fw), np.bool_)
    # with `refill`, the reference's seen array ends `radius` short of the padded box
    j0, j1 = (r, w_all - r) if refill else (0, w_all)
    for k in range(off - 1 - r, off + fh - 1 + r):
        q = k % span
        m = ma + k
        if k == off - 1 - r or (m >> bits) != tm:
            tm = m >> bits
            _row_slots(keys, slots, tm, tn0, row_slots)
        _pool_row(height_pool, np.nan, row_slots, bits, size, m, na, hring[q])
        _pool_row(hits_pool, 0, row_slots, bits, size, m, na, hit_row)
        _prep_row(hring[q], hit_row, vring[q], kring[q], sring[q], mode, quantum, min_hits,
                  not refill or r <= k < h_all - r, j0, j1)  # fmt: skip
        if off <= k < off + hh:
            i = k - off
            for j in range(ww):
                height[i, j] = hring[q, off + j]
                c = hit_row[off + j]
                hits[i, j] = c
                unknown[i, j] = c == 0
        pi = k - r  # the row whose sums the ring now holds
        i = pi - (off - 1)
        if i < 0:
            continue
        _row_sums(vring, kring, weights, r, pi, off - 1, num, den)
        b = pi % span
        if 1 <= i <= hh:
            _smoothed_row(num[1 : ww + 1], den[1 : ww + 1], kring[b, off : off + ww],
                          smoothed[i - 1], mode, least, total)  # fmt: skip
        # the heights eq. (12) sees: the seen heights, the holes filled by smooth(seen heights)
        # (at min_hits = 1 the smoothed layer's sums themselves; paper: unfilled)
        sr = sring[b, off - 1 : off - 1 + fw]
        if refill:  # the holes' sums over the seen cells alone
            for j in range(fw):
                if not sr[j] and den[j] > 0:
                    num[j], den[j] = _ring_sums(vring, sring, weights, r, pi, off - 1 + j)
        c3 = i % 3
        _filled_row(num, den, hring[b, off - 1 : off - 1 + fw], sr, hi[c3], lo[c3], ok[c3],
                    mode, least, quantum)  # fmt: skip
        if i >= 2:  # eq. (12) on the row before
            _step_row(hi[(i - 2) % 3], hi[(i - 1) % 3], hi[c3], lo[(i - 2) % 3],
                      lo[(i - 1) % 3], lo[c3], ok[(i - 1) % 3], gradient[i - 2], mode, quantum)  # fmt: skip


@njit(cache=True)
def tile_extents(hits, keys, slots, bits):
    """`HeightMap.tile_extents` from the hits pool and the directory: (k, 6) int64 — for every
    tile holding a hit cell, (tm, tn, m0, m1, n0, n1), the tight cell range of its hit cells;
    rows in tile-creation (slot) order."""
    n_tiles = keys.size
    t = np.int64(1) << bits
    size = t * t
    key_of = np.empty(n_tiles, np.int64)
    for i in range(n_tiles):
        key_of[slots[i]] = keys[i]
    out = np.empty((n_tiles, 6), np.int64)
    k = 0
    for s in range(n_tiles):
        base = s * size
        r0, r1, c0, c1 = t, np.int64(-1), t, np.int64(-1)
        for i in range(t):
            row = base + i * t
            first = np.int64(-1)
            for j in range(t):
                if hits[row + j] > 0:
                    first = j
                    break
            if first < 0:
                continue
            last = first
            for j in range(t - 1, first, -1):
                if hits[row + j] > 0:
                    last = j
                    break
            r0 = min(r0, i)
            r1 = i
            c0 = min(c0, first)
            c1 = max(c1, last)
        if r1 < 0:
            continue
        key = key_of[s]
        tm = (key >> _TILE_BITS_AXIS) - _TILE_OFFSET
        tn = (key & _TILE_MASK_AXIS) - _TILE_OFFSET
        out[k, 0], out[k, 1] = tm, tn
        out[k, 2], out[k, 3] = tm * t + r0, tm * t + r1 + 1
        out[k, 4], out[k, 5] = tn * t + c0, tn * t + c1 + 1
        k += 1
    return out[:k].copy()
