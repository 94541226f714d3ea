"""The per-tick kernel of the compiled map path: eq. (7), (12), (13) one tick at a time.

`map_scans` maps the world points of whole ticks (from `deskew.deskew_points`) into the tiles
of the height map and the obstacle memory: the same updates as the numpy oracle of `MapPipeline`
(`HeightMap.add_points_ticked`, `TickHistory.replay`, `TileGrid.neighbour_index`,
`gradient_at`, `ObstacleMemory.observe_keys` / `advance`), one tick at a time in time order, so
any cut of a stream into calls gives the same map. Points farther than `grid.window` from the
robot and beyond the grids' reach are dropped and counted, as on the oracle path.

Eq. (12) decides most cells without computing g: where every known cell of the patch lies within
threshold − 1e-9 m of the centre (`_flat`), g cannot exceed the threshold (a gap-filled value
is a weighted mean of known cells of the patch), so the cell is free — the same decision as g's,
proven rather than computed; g is computed for the others.

Its parameters arrive as one typed record, `MapParams` (a named tuple numba passes by field),
its arrays as `HeightPools`, `MemoryPools` and `Scratch`. Compiled on first use and cached on
disk (``cache=True``); oracle tests in tests/workbench/maps/test_kernels.py.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

__all__ = [
    "AGGREGATES",
    "HeightPools",
    "MapParams",
    "MemoryPools",
    "Scratch",
    "map_scans",
    "params_of",
]

#: aggregate codes of `MapParams.aggregate`
AGGREGATES = {"max": 0, "mean": 1, "last": 2}


class MapParams(NamedTuple):
    """Every parameter of `map_scans`, typed (metres, seconds; the codes as int)."""

    ax: float  #: the height map's anchor (m)
    ay: float
    cell: float  #: eq. (7) cell side (m)
    quantum: float  #: eq. (7) height quantum (m)
    gap: float  #: a new visit after this many seconds (inf: never)
    threshold: float  #: eq. (12) obstacle threshold (m)
    least: float  #: eq. (11) least weight of a gap-filled value (min_weight × Σ weights)
    forget_period: float  #: eq. (13) forgetting period (s; inf: never)
    window: float  #: points farther than this from the robot are dropped (m; inf: none)
    bits: int  #: tiles of 2^bits × 2^bits cells
    aggregate: int  #: `AGGREGATES`
    min_hits: int  #: points a cell needs to be known
    mode: int  #: 1 for the paper's quantised g, 0 for the metric g
    increment: int  #: eq. (13) increment
    cap: int  #: eq. (13) cap
    radius: int  #: eq. (11) radius R
    forget_window: int  #: eq. (13) forgetting window (cells)
    weights: np.ndarray  #: ((2R+1)²,) float64 — eq. (11)'s kernel, row-major


class HeightPools(NamedTuple):
    """The height map's pools (`TileGrid.data`; zsum and vcount only for the mean, else (0,))
    and its directory (`TileGrid.directory()`)."""

    height: np.ndarray  #: float64
    hits: np.ndarray  #: int32
    last_hit: np.ndarray  #: float64
    zsum: np.ndarray  #: int64
    vcount: np.ndarray  #: int32
    keys: np.ndarray  #: int64
    slots: np.ndarray  #: int64


class MemoryPools(NamedTuple):
    """The obstacle memory's pool (int8) and directory."""

    memory: np.ndarray
    keys: np.ndarray
    slots: np.ndarray


class Scratch(NamedTuple):
    """In/out state and scratch of `map_scans`.

    clock : (3,) float64 — the memory's t0 (NaN before the first tick), its forgettings, the
        data time of the last tick mapped. touched : (≥ readings, 3) int64. mark : (≥ cells / 8,)
        uint8, all zero (a bit per cell). missing : (m,) int64 — missing tile keys (out).
    counts : (6,) int64 — added to: points, ticks, cells observed, obstacle observations, points
        beyond the grids' reach (±2²⁰ tiles: a broken pose), points outside the window.
    """

    clock: np.ndarray
    touched: np.ndarray
    mark: np.ndarray
    missing: np.ndarray
    counts: np.ndarray


# Constants the kernels read are written here, not imported: numba freezes a global into the
# cached machine code and sees changes only in this file (numba#1833), so a constant imported
# from tiles.py or heightmap.py could change under a stale cache. tests/workbench/maps/
# test_kernels.py holds each equal to the reference module's.
_MEAN_SCALE = 1e6  # as heightmap._MEAN_SCALE
_QUANTISE_EPS = 1e-9  # as heightmap.QUANTISE_EPS
_TILE_OFFSET = 1 << 20  # as tiles._TILE_OFFSET
_TILE_BITS_AXIS = 21  # as tiles._TILE_BITS_AXIS
_TILE_MASK_AXIS = (1 << _TILE_BITS_AXIS) - 1


# -- tiles --------------------------------------------------------------------------------------


@njit(cache=True, inline="always")
def _tile_key(tm, tn):
    return ((tm + _TILE_OFFSET) << _TILE_BITS_AXIS) | (tn + _TILE_OFFSET)


@njit(cache=True, inline="always")
def _find(keys, slots, key):
    """The slot of tile `key` in the sorted `keys` (TileGrid.directory), −1 if absent. A
    branch-free binary search (its steps depend on the size only: no mispredicted branches)."""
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
def _missing_tiles(pts, k, ax, ay, cell, bits, limit, hm_keys, mem_keys, missing):
    """Tile keys the points fall in that either grid lacks (into `missing`), and the points
    beyond the grids' reach (±`limit` cells: a broken pose), which are dropped (x set to NaN,
    as `MapPipeline`'s reference path drops and counts them). The x, y of every other point
    with a finite x, y, z become its cell (m, n) of eq. (7), as floats (exact: |m|, |n| <
    2²⁶). Returns (the number of missing tiles, −2 when `missing` is full; the points
    dropped)."""
    n_missing = 0
    n_beyond = 0
    last = -1
    for i in range(k):
        x, y = pts[i, 0], pts[i, 1]
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(pts[i, 2])):
            continue  # not mapped (as the reference drops rows with a NaN)
        fm = math.floor((x - ax) / cell)
        fn = math.floor((y - ay) / cell)
        if fm < -limit or fm >= limit or fn < -limit or fn >= limit:
            pts[i, 0] = np.nan
            n_beyond += 1
            continue
        pts[i, 0] = fm
        pts[i, 1] = fn
        key = _tile_key(np.int64(fm) >> bits, np.int64(fn) >> bits)
        if key == last:
            continue
        last = key
        if _find(hm_keys, hm_keys, key) == key and _find(mem_keys, mem_keys, key) == key:
            continue  # (a directory's keys as its own slots: the key when present)
        known = False
        for q in range(n_missing):
            if missing[q] == key:
                known = True
                break
        if not known:
            if n_missing == missing.size:
                return -2, n_beyond
            missing[n_missing] = key
            n_missing += 1
    return n_missing, n_beyond


# -- eq. (12) at one cell ------------------------------------------------------------------------
#
# The (P, P) patch around a cell (P = 2·radius + 3: eq. 12's 3 × 3 and the smoothing window of
# every hole in it) is read straight from the pools when it lies inside the cell's tile (most
# cells), else gathered into a small buffer (`_gather`); the same functions then decide on
# either, given the array, the centre's index and the row stride.


@njit(cache=True)
def _gather(height, hits, keys, slots, m, n, slot, bits, size, half, ph, pk):
    """The patch around cell (m, n) (P = 2·half + 1, row-major) into `ph` (heights) and `pk`
    (hits, 0 where the tile does not exist), for a patch that crosses tiles. The up to 2 × 2
    tiles it covers are looked up once (P ≤ tile side), cell by cell otherwise."""
    p = 2 * half + 1
    t = np.int64(1) << bits
    tmask = t - 1
    tmc, tnc = m >> bits, n >> bits
    if p <= t:
        tm0, tm1 = (m - half) >> bits, (m + half) >> bits
        tn0, tn1 = (n - half) >> bits, (n + half) >> bits
        s00 = slot if tm0 == tmc and tn0 == tnc else _find(keys, slots, _tile_key(tm0, tn0))
        s01 = slot if tm0 == tmc and tn1 == tnc else _find(keys, slots, _tile_key(tm0, tn1))
        s10 = slot if tm1 == tmc and tn0 == tnc else _find(keys, slots, _tile_key(tm1, tn0))
        s11 = slot if tm1 == tmc and tn1 == tnc else _find(keys, slots, _tile_key(tm1, tn1))
        for i in range(p):
            mm = m + i - half
            low = (mm >> bits) == tm0
            sa, sb = (s00, s01) if low else (s10, s11)
            row = (mm & tmask) << bits
            for j in range(p):
                nn = n + j - half
                sl = sa if (nn >> bits) == tn0 else sb
                q = i * p + j
                if sl >= 0:
                    f = sl * size + row + (nn & tmask)
                    ph[q] = height[f]
                    pk[q] = hits[f]
                else:
                    ph[q] = np.nan
                    pk[q] = 0
        return
    last_key, last_slot = _tile_key(tmc, tnc), slot
    for i in range(p):
        mm = m + i - half
        for j in range(p):
            nn = n + j - half
            key = _tile_key(mm >> bits, nn >> bits)
            if key != last_key:
                last_key = key
                last_slot = _find(keys, slots, key)
            q = i * p + j
            if last_slot >= 0:
                f = last_slot * size + ((mm & tmask) << bits) + (nn & tmask)
                ph[q] = height[f]
                pk[q] = hits[f]
            else:
                ph[q] = np.nan
                pk[q] = 0


#: `_flat`'s margin below the threshold (m): far above the rounding of a weighted mean of
#: heights (a few ulps: 1e-15 m at 1 km), far below any height step that matters
_FLAT_MARGIN = 1e-9


@njit(cache=True)
def _flat(height, hits, centre, stride, min_hits, half, threshold):
    """True when every cell of the patch (P = 2·half + 1) around index `centre` that holds at
    least `min_hits` points lies within threshold − `_FLAT_MARGIN` of the centre's height. Then
    eq. (12)'s metric step there is at most the threshold — not an obstacle — whatever the holes
    hold: a hole's value is a weighted mean of known cells of the patch (within their range up
    to a rounding far below the margin), and a hole without enough weight is skipped. Decides
    the flat cells (most of any map) without the gap-filling sums, branch-free; `_step_metric`
    decides the rest."""
    c = height[centre]
    bound = threshold - _FLAT_MARGIN
    p = 2 * half + 1
    top = centre - half * stride - half
    steep = False
    for i in range(p):
        row = top + i * stride
        for j in range(p):
            f = row + j
            steep |= (hits[f] >= min_hits) & (abs(height[f] - c) > bound)
    return not steep


@njit(cache=True, inline="always")
def _flat_row5(height, hits, f, c, min_hits, bound):
    """`_flat`'s test of the five cells f … f + 4 of a row (straight-line code: a loop here is
    vectorised with gathers, slow on some CPUs)."""
    s = (hits[f] >= min_hits) & (abs(height[f] - c) > bound)
    s |= (hits[f + 1] >= min_hits) & (abs(height[f + 1] - c) > bound)
    s |= (hits[f + 2] >= min_hits) & (abs(height[f + 2] - c) > bound)
    s |= (hits[f + 3] >= min_hits) & (abs(height[f + 3] - c) > bound)
    s |= (hits[f + 4] >= min_hits) & (abs(height[f + 4] - c) > bound)
    return s


@njit(cache=True, inline="always")
def _flat5(height, hits, centre, stride, min_hits, threshold):
    """`_flat` of the 5 × 5 patch (radius 1), unrolled."""
    c = height[centre]
    bound = threshold - _FLAT_MARGIN
    top = centre - 2 * stride - 2
    steep = _flat_row5(height, hits, top, c, min_hits, bound)
    steep |= _flat_row5(height, hits, top + stride, c, min_hits, bound)
    steep |= _flat_row5(height, hits, top + 2 * stride, c, min_hits, bound)
    steep |= _flat_row5(height, hits, top + 3 * stride, c, min_hits, bound)
    steep |= _flat_row5(height, hits, top + 4 * stride, c, min_hits, bound)
    return not steep


@njit(cache=True)
def _flat_across(height, hits, keys, slots, m, n, slot, bits, size, min_hits, half, threshold):
    """`_flat` of the patch around cell (m, n) when it crosses tiles (P = 2·half + 1 ≤ the tile
    side: at most 2 × 2 tiles, each looked up once), from the pools; a cell of an absent tile
    is unknown."""
    t = np.int64(1) << bits
    tmask = t - 1
    tmc, tnc = m >> bits, n >> bits
    tm0, tm1 = (m - half) >> bits, (m + half) >> bits
    tn0, tn1 = (n - half) >> bits, (n + half) >> bits
    s00 = slot if tm0 == tmc and tn0 == tnc else _find(keys, slots, _tile_key(tm0, tn0))
    s01 = slot if tm0 == tmc and tn1 == tnc else _find(keys, slots, _tile_key(tm0, tn1))
    s10 = slot if tm1 == tmc and tn0 == tnc else _find(keys, slots, _tile_key(tm1, tn0))
    s11 = slot if tm1 == tmc and tn1 == tnc else _find(keys, slots, _tile_key(tm1, tn1))
    c = height[slot * size + ((m & tmask) << bits) + (n & tmask)]
    bound = threshold - _FLAT_MARGIN
    for i in range(2 * half + 1):
        mm = m + i - half
        low = (mm >> bits) == tm0
        sa = s00 if low else s10
        sb = s01 if low else s11
        row = (mm & tmask) << bits
        for j in range(2 * half + 1):
            nn = n + j - half
            sl = sa if (nn >> bits) == tn0 else sb
            if sl >= 0:
                f = sl * size + row + (nn & tmask)
                if hits[f] >= min_hits and abs(height[f] - c) > bound:
                    return False
    return True


@njit(cache=True)
def _step_metric(height, hits, centre, stride, min_hits, radius, weights, least):
    """`gradient_at` (metric) at index `centre` (a known cell; rows `stride` apart): max |A −
    centre| over the 3 × 3, the holes filled by `fill_gaps_at` (eq. 11 normalised over the
    known cells, the known weight summed tap by tap as there, the weighted heights in tap order
    where the reference uses a matrix product). A hole's sums skip its unknown taps, which add
    +0.0 in the reference (x + 0.0 = x: the sums start at +0.0 and never become −0.0): the same
    numbers, bit for bit."""
    c = height[centre]
    g = 0.0
    span = 2 * radius + 1
    for qa in range(3):
        for qb in range(3):
            q = centre + (qa - 1) * stride + (qb - 1)
            if hits[q] >= min_hits:
                v = height[q]
            else:
                num = 0.0
                den = 0.0
                top = q - radius * stride - radius
                for ti in range(span):
                    row = top + ti * stride
                    for tj in range(span):
                        f = row + tj
                        if hits[f] >= min_hits:
                            wt = weights[ti * span + tj]
                            num += wt * height[f]
                            den += wt * 1.0
                if not (den >= least and den > 0):
                    continue
                v = num / den
            d = abs(v - c)
            if d > g:
                g = d
    return g


@njit(cache=True, inline="always")
def _step_paper(height, hits, centre, stride, min_hits, quantum):
    """`gradient_at` (paper) at index `centre`: quantised heights, unknown = 0, in metres."""
    ac = math.floor(height[centre] / quantum + _QUANTISE_EPS)
    g = 0.0
    for qa in range(3):
        for qb in range(3):
            q = centre + (qa - 1) * stride + (qb - 1)
            a = math.floor(height[q] / quantum + _QUANTISE_EPS) if hits[q] >= min_hits else 0.0
            d = abs(a - ac)
            if d > g:
                g = d
    return g * quantum


@njit(cache=True)
def _decide_at(height, hits, centre, stride, min_hits, radius, mode, weights, least, quantum,
               threshold):  # fmt: skip
    """`is_obstacle` of `gradient_at` at index `centre` of a patch (rows `stride` apart)."""
    if mode == 0:
        if radius == 1:
            easy = _flat5(height, hits, centre, stride, min_hits, threshold)
        else:
            easy = _flat(height, hits, centre, stride, min_hits, radius + 1, threshold)
        if easy:
            return False
        g = _step_metric(height, hits, centre, stride, min_hits, radius, weights, least)
        return g > threshold
    g = _step_paper(height, hits, centre, stride, min_hits, quantum)
    return np.rint(g / quantum) > threshold / quantum + 1e-9


@njit(cache=True)
def _decide(
    height, hits, keys, slots, m, n, slot, bits, size, min_hits, radius, ph, pk, mode,
    weights, least, quantum, threshold,
):  # fmt: skip
    """Eq. (12)'s obstacle test at cell (m, n) on the map as it stands (`is_obstacle` of
    `gradient_at`): from the pools when the patch lies inside the cell's tile, else from the
    patch gathered into `ph`, `pk` ((P²,) float64, int32: as the pools). For the cells the
    first pass (`_observe_first`) leaves: few, so a function of its own."""
    half = radius + 1
    t = np.int64(1) << bits
    lm, ln = m & (t - 1), n & (t - 1)
    if lm >= half and lm + half < t and ln >= half and ln + half < t:
        return _decide_at(
            height, hits, slot * size + lm * t + ln, t, min_hits, radius, mode, weights, least,
            quantum, threshold,
        )  # fmt: skip
    _gather(height, hits, keys, slots, m, n, slot, bits, size, half, ph, pk)
    p = 2 * half + 1
    return _decide_at(
        ph, pk, half * p + half, p, min_hits, radius, mode, weights, least, quantum, threshold
    )


# -- eq. (13): forgetting --------------------------------------------------------------------------


@njit(cache=True)
def _forget(mem, mem_keys, mem_slots, bits, size, m_c, n_c, window, steps):
    """ObstacleMemory.forget: obstacle cells of the window around (m_c, n_c) lose `steps`."""
    t = 1 << bits
    m0 = m_c - window // 2
    n0 = n_c - window // 2
    m1, n1 = m0 + window, n0 + window
    for i in range(mem_keys.size):
        key = mem_keys[i]
        tm = (key >> _TILE_BITS_AXIS) - _TILE_OFFSET
        tn = (key & _TILE_MASK_AXIS) - _TILE_OFFSET
        a0, a1 = max(m0, tm * t), min(m1, tm * t + t)
        b0, b1 = max(n0, tn * t), min(n1, tn * t + t)
        if a0 >= a1 or b0 >= b1:
            continue
        base = mem_slots[i] * size
        for mm in range(a0, a1):
            row = base + (mm - tm * t) * t - tn * t
            for nn in range(b0, b1):
                v = mem[row + nn]
                if v >= 1:
                    mem[row + nn] = max(v - steps, 0)


# -- the tick loop: eq. (7), (12), (13) ------------------------------------------------------------


@njit(cache=True)
def _add_tick(pts, p0, p1, perm, ordered, height, hits, last_hit, zsum, vcount, hm_keys,
              hm_slots, bits, aggregate, gap, mark, touched):  # fmt: skip
    """Eq. (7): the points p0 … p1 of one tick (cells from `_missing_tiles`) into the height
    map, in time order (`perm` unless `ordered`); every cell the tick touches once into
    `touched` (pool index, m, n; `mark` a bit per cell, set). Returns (points, cells)."""
    size = np.int64(1) << (2 * bits)
    tmask = (np.int64(1) << bits) - 1
    n_points = n_touched = 0
    last_key, last_slot = np.int64(-1), np.int64(-1)
    for ii in range(p1 - p0):
        i = p0 + ii if ordered else perm[ii]
        x, y, z, t = pts[i, 0], pts[i, 1], pts[i, 2], pts[i, 3]
        if not (math.isfinite(x) and math.isfinite(y) and math.isfinite(z) and math.isfinite(t)):
            continue
        m = np.int64(x)  # the cell, from `_missing_tiles`
        n = np.int64(y)
        key = _tile_key(m >> bits, n >> bits)
        if key != last_key:
            last_key = key
            last_slot = _find(hm_keys, hm_slots, key)
        flat = last_slot * size + ((m & tmask) << bits) + (n & tmask)
        h = hits[flat]
        if aggregate == 2:
            height[flat] = z
        else:
            new_visit = h == 0 or t - last_hit[flat] > gap
            if aggregate == 0:
                height[flat] = z if new_visit else max(height[flat], z)
            else:
                micro = np.int64(np.rint(z * _MEAN_SCALE))
                if new_visit:
                    zsum[flat] = micro
                    vcount[flat] = 1
                else:
                    zsum[flat] += micro
                    vcount[flat] += 1
                height[flat] = zsum[flat] / (vcount[flat] * _MEAN_SCALE)
        hits[flat] = h + 1
        if not t <= last_hit[flat]:  # fmax: NaN (never hit) or later
            last_hit[flat] = t
        bit = np.uint8(1) << np.uint8(flat & 7)
        if mark[flat >> 3] & bit == 0:
            mark[flat >> 3] |= bit
            touched[n_touched, 0] = flat
            touched[n_touched, 1] = m
            touched[n_touched, 2] = n
            n_touched += 1
        n_points += 1
    return n_points, n_touched


@njit(cache=True, inline="always")
def _mem_index(mem_keys, mem_slots, m, n, flat, bits):
    """The memory pool's index of cell (m, n) (pool index `flat` in the height map)."""
    size = np.int64(1) << (2 * bits)
    return _find(mem_keys, mem_slots, _tile_key(m >> bits, n >> bits)) * size + (flat & (size - 1))


@njit(cache=True)
def _observe_first(touched, n_touched, mark, height, hits, hm_keys, hm_slots, mem, mem_keys,
                   mem_slots, bits, min_hits, radius, mode, threshold, quantum, increment,
                   cap):  # fmt: skip
    """The first pass of eq. (12) and (13) over the cells a tick touched (`mark` cleared): the
    seen cells `_flat` decides are free (metric), and the paper's test at the seen cells inside
    their tiles; the other seen cells are moved to the front of `touched` (for `_decide`).
    Returns (those cells, cells observed, obstacle observations)."""
    size = np.int64(1) << (2 * bits)
    t = np.int64(1) << bits
    tmask = t - 1
    half = radius + 1
    last_mkey, last_mslot = np.int64(-1), np.int64(-1)
    n_hard = n_observed = n_obstacles = 0
    for q in range(n_touched):
        flat, m, n = touched[q, 0], touched[q, 1], touched[q, 2]
        mark[flat >> 3] = 0  # (every cell of the byte was touched this tick, or is clear)
        if hits[flat] < min_hits:
            continue
        lm, ln = m & tmask, n & tmask
        inside = lm >= half and lm + half <= tmask and ln >= half and ln + half <= tmask
        known = False  # decided here
        obstacle = False
        if mode == 1:
            if inside:
                g = _step_paper(height, hits, flat, t, min_hits, quantum)
                obstacle = np.rint(g / quantum) > threshold / quantum + 1e-9
                known = True
        elif inside:
            if radius == 1:  # the default, unrolled
                known = _flat5(height, hits, flat, t, min_hits, threshold)
            else:
                known = _flat(height, hits, flat, t, min_hits, half, threshold)
        elif 2 * half + 1 <= t:
            known = _flat_across(
                height, hits, hm_keys, hm_slots, m, n, flat >> (2 * bits), bits, size, min_hits,
                half, threshold,
            )  # fmt: skip
        if not known:
            touched[n_hard, 0], touched[n_hard, 1], touched[n_hard, 2] = flat, m, n
            n_hard += 1
            continue
        key = _tile_key(m >> bits, n >> bits)
        if key != last_mkey:
            last_mkey = key
            last_mslot = _find(mem_keys, mem_slots, key)
        mflat = last_mslot * size + (flat & (size - 1))
        if obstacle:
            mem[mflat] = min(max(mem[mflat], 0) + increment, cap)
            n_obstacles += 1
        else:
            mem[mflat] = 0
        n_observed += 1
    return n_hard, n_observed, n_obstacles


@njit(cache=True)
def map_scans(pts, row_ptr, k, kin, a, b, grid, memory, params, work):
    """Map scans [a, b) (whole ticks, ticks in order): per tick, its points into the height map
    (eq. 7) in time order, the data clock (forgetting, eq. 13), then every cell the tick touched
    observed once — g of eq. (12) on the map as it stands after the tick, +increment or 0.

    pts, row_ptr, k : `deskew.deskew_points`' output for scans [a, b) of `kin` (x, y, z, t per
        point; the first point of each scan; the number of points) — overwritten (the cells).
    kin : (C, 10) float64 — `deskew.KIN_FIELDS` per scan (`kin[:, 9]` is the tick).
    grid : HeightPools. memory : MemoryPools. params : MapParams. work : Scratch.

    Returns
    -------
    int — 0 when mapped; n > 0 when n tiles are missing (their keys in `work.missing[:n]`,
    nothing changed but `pts`: create them, deskew again and call again); −2 when `missing` is
    too small (likewise).
    """
    height, hits, last_hit, zsum, vcount = (
        grid.height, grid.hits, grid.last_hit, grid.zsum, grid.vcount,
    )  # fmt: skip
    hm_keys, hm_slots = grid.keys, grid.slots
    mem, mem_keys, mem_slots = memory.memory, memory.keys, memory.slots
    clock, touched, mark, missing, counts = (
        work.clock, work.touched, work.mark, work.missing, work.counts,
    )  # fmt: skip
    ax, ay, cell, quantum = params.ax, params.ay, params.cell, params.quantum
    gap, threshold, least = params.gap, params.threshold, params.least
    forget_period, window, weights = params.forget_period, params.window, params.weights
    bits, aggregate, min_hits, mode = params.bits, params.aggregate, params.min_hits, params.mode
    increment, cap, radius = params.increment, params.cap, params.radius
    forget_window = params.forget_window
    size = np.int64(1) << (2 * bits)
    limit = np.int64(_TILE_OFFSET) << bits
    n_window = 0
    if window < math.inf:  # before the reach, as the oracle: a point is counted once
        for r in range(a, b):
            rx, ry = kin[r, 3], kin[r, 4]
            for i in range(row_ptr[r - a], row_ptr[r - a + 1]):
                if math.hypot(pts[i, 0] - rx, pts[i, 1] - ry) > window:
                    pts[i, 0] = np.nan
                    n_window += 1
    n_missing, n_beyond = _missing_tiles(
        pts, k, ax, ay, cell, bits, limit, hm_keys, mem_keys, missing
    )
    if n_missing != 0:
        return n_missing
    p = 2 * radius + 3
    ph = np.empty(p * p)
    pk = np.empty(p * p, np.int32)
    n_points = n_ticks = n_observed = n_obstacles = 0
    r = a
    while r < b:
        tick = kin[r, 9]
        e = r + 1
        while e < b and kin[e, 9] == tick:
            e += 1
        p0, p1 = row_ptr[r - a], row_ptr[e - a]
        t_tick = kin[e - 1, 0]
        # the data clock: forgetting before this tick's observations
        if math.isnan(clock[0]):
            clock[0] = t_tick
        elif math.isfinite(forget_period):
            due = math.floor((t_tick - clock[0]) / forget_period)
            if due > clock[1]:
                m_c = np.int64(math.floor((kin[e - 1, 3] - ax) / cell))
                n_c = np.int64(math.floor((kin[e - 1, 4] - ay) / cell))
                steps = int(due - clock[1])
                _forget(mem, mem_keys, mem_slots, bits, size, m_c, n_c, forget_window, steps)
                clock[1] = due
        # eq. (7): the tick's points in time order (stable: ties keep scan, beam-time order)
        ordered = True
        for i in range(p0 + 1, p1):
            if pts[i, 3] < pts[i - 1, 3]:
                ordered = False
                break
        perm = (
            np.empty(0, np.int64) if ordered else p0 + np.argsort(pts[p0:p1, 3], kind="mergesort")
        )
        n_added, n_touched = _add_tick(
            pts, p0, p1, perm, ordered, height, hits, last_hit, zsum, vcount, hm_keys, hm_slots,
            bits, aggregate, gap, mark, touched,
        )  # fmt: skip
        n_points += n_added
        # eq. (12) and (13) at every cell the tick touched, on the map after the tick: first
        # the flat cells (`_flat`, most cells) and the paper's inside their tiles, then the
        # others (`_decide`); the decisions read only the height map: their order is free
        n_hard, n_first, n_obst = _observe_first(
            touched, n_touched, mark, height, hits, hm_keys, hm_slots, mem, mem_keys, mem_slots,
            bits, min_hits, radius, mode, threshold, quantum, increment, cap,
        )  # fmt: skip
        n_observed += n_first
        n_obstacles += n_obst
        for q in range(n_hard):
            flat, m, n = touched[q, 0], touched[q, 1], touched[q, 2]
            slot = flat >> (2 * bits)
            obstacle = _decide(
                height, hits, hm_keys, hm_slots, m, n, slot, bits, size, min_hits, radius, ph,
                pk, mode, weights, least, quantum, threshold,
            )  # fmt: skip
            mflat = _mem_index(mem_keys, mem_slots, m, n, flat, bits)
            if obstacle:
                mem[mflat] = min(max(mem[mflat], 0) + increment, cap)
                n_obstacles += 1
            else:
                mem[mflat] = 0
            n_observed += 1
        n_ticks += 1
        clock[2] = t_tick
        r = e
    counts[0] += n_points
    counts[1] += n_ticks
    counts[2] += n_observed
    counts[3] += n_obstacles
    counts[4] += n_beyond
    counts[5] += n_window
    return 0


def params_of(**fields) -> MapParams:
    """A MapParams with every field of its declared type (numba compiles once per type): the
    first nine fields float, the next eight int, the weights a float64 array."""
    names = MapParams._fields
    return MapParams(
        *(float(fields[n]) for n in names[:9]),
        *(int(fields[n]) for n in names[9:17]),
        np.ascontiguousarray(fields["weights"], np.float64),
    )


def _tile_key_py(tm: int, tn: int) -> int:
    return ((tm + _TILE_OFFSET) << _TILE_BITS_AXIS) | (tn + _TILE_OFFSET)
