"""Compiled kernels (numba) for the map pipeline's hot paths, each beside the numpy reference it
replaces (DESIGN §1): the references stay the definitions, oracle tests hold the two together
(tests/maps/test_kernels.py).

==========================  ===============================================  =====================
kernel                      what it replaces (the reference)                 agreement
==========================  ===============================================  =====================
`deskew_points`             `maps.deskew.deskewed_points` (eq. 1–6, per      points within 1e-12 m
                            beam); the trigonometry once per scan where
                            pan, tilt and heading are constant in a scan
`map_scans`                 the pipeline's tick loop: `HeightMap.            same cells, hits,
                            add_points_ticked` (the lexsort), `TickHistory.  memory, obstacle
                            replay`, `TileGrid.neighbour_index`,             decisions; heights
                            `gradient_at` and `ObstacleMemory.observe_keys`  within 1e-12 m
                            / `advance` (eq. 7, 12, 13), one tick at a time
                            in time order; points beyond the grid's reach
                            dropped and counted as `MapPipeline` does
`dense_terrain`             `analysis.analyse`'s dense part from the tiles:  bit for bit
                            `HeightMap.to_layers` (height, hits, unknown),
                            `smooth` (eq. 11, both smoothings in one pass
                            over the rows) and `gradient` (eq. 12)
`dense_field`               `TileGrid.dense` of one field                    bit for bit
`tile_extents`              `HeightMap.tile_extents`                         equal
==========================  ===============================================  =====================

Eq. (12) in `map_scans` decides most cells without computing g: where every known cell of the
patch lies within threshold − 1e-9 m of the centre (`_flat`), g cannot exceed the threshold
(a gap-filled value is a weighted mean of known cells of the patch), so the cell is free — the
same decision as g's, proven rather than computed; g is computed for the others.

The tolerances come from the trigonometry (numba's libm and numpy's SIMD loops may differ in
the last bit, and a constant pan interpolated between two equal values is not always the value
itself) and from the order of the gap-filling sums (BLAS in the reference); none changes a cell
or a decision on the test drives.

Every kernel is compiled on first use and cached on disk (``cache=True``); `compile_all` compiles
them up front (the benchmark reports its time). ``WORKBENCH_MAPS_KERNELS=0`` in the environment
makes the map pipeline and `analyse` take the numpy reference path (`enabled`).
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import njit

from workbench.maps._switch import kernels_enabled as enabled

__all__ = [
    "AGGREGATES",
    "KIN_FIELDS",
    "compile_all",
    "dense_field",
    "dense_terrain",
    "deskew_points",
    "enabled",
    "map_scans",
    "tile_extents",
]

#: the per-scan kinematics row of the pipeline's ring buffer: (C, 10) float64
KIN_FIELDS = ("t", "pan", "tilt", "x", "y", "z", "heading", "pitch", "roll", "tick")
#: aggregate codes of `map_scans`
AGGREGATES = {"max": 0, "mean": 1, "last": 2}

# the float parameters of `map_scans` (fp) and the integer ones (ip), by position
FP_AX, FP_AY, FP_CELL, FP_QUANTUM, FP_GAP, FP_THRESHOLD, FP_LEAST = range(7)
FP_D0, FP_D1, FP_D2, FP_FORGET_PERIOD = range(7, 11)
FP_SIZE = 11
IP_BITS, IP_AGGREGATE, IP_MIN_HITS, IP_MODE, IP_INCREMENT, IP_CAP = range(6)
IP_RADIUS, IP_FORGET_WINDOW, IP_DESKEW = range(6, 9)
IP_SIZE = 9

# Constants the kernels read are written here, not imported: numba freezes a global into the
# cached machine code and sees changes only in this file (numba#1833), so a constant imported
# from tiles.py or heightmap.py could change under a stale cache. tests/workbench/maps/
# test_kernels.py holds each equal to the reference module's.
_MEAN_SCALE = 1e6  # as heightmap._MEAN_SCALE
_QUANTISE_EPS = 1e-9  # as heightmap.QUANTISE_EPS
_TILE_OFFSET = 1 << 20  # as tiles._TILE_OFFSET
_TILE_BITS_AXIS = 21  # as tiles._TILE_BITS_AXIS
_TILE_MASK_AXIS = (1 << _TILE_BITS_AXIS) - 1


# -- geometry (eq. 1–6 with per-beam deskew) ---------------------------------------------------


@njit(cache=True, inline="always")
def _wrap(angle):
    return (angle + math.pi) % (2 * math.pi) - math.pi


@njit(cache=True, inline="always")
def _rotation(heading, pitch, roll, r):
    """geometry._rotation (eq. 5–6) into r[0:9]."""
    ratio = math.sin(roll) / math.cos(pitch)
    ph = math.asin(min(max(ratio, -1.0), 1.0))
    ct, st = math.cos(heading), math.sin(heading)
    ca, sa, cf, sf = math.cos(pitch), math.sin(pitch), math.cos(ph), math.sin(ph)
    r[0] = ct * ca
    r[1] = -ct * sa * sf - st * cf
    r[2] = -ct * sa * cf + st * sf
    r[3] = st * ca
    r[4] = -st * sa * sf + ct * cf
    r[5] = -st * sa * cf - ct * sf
    r[6] = sa
    r[7] = ca * sf
    r[8] = ca * cf


@njit(cache=True)
def deskew_points(
    ranges, kin, a, b, n_rows, deskew, cos_l, sin_l, beam_time, order, mount, out, row_ptr
):
    """World points of the finite readings of scans [a, b), each at its own beam time.

    The fast form of `maps.deskew.deskewed_points` (eq. 1–6): pan, tilt and pose interpolated per
    beam between scan i and i + 1 (i − 1 and i for the last row of the buffer, held for a lone
    scan), but the sines and cosines taken once per scan when pan and tilt (and heading, pitch,
    roll) are equal in both scans, per beam otherwise.

    Parameters
    ----------
    ranges : (C, n_beams) float64 — metres; NaN = not mapped (no echo, filtered, beyond range).
    kin : (C, 10) float64 — per scan `KIN_FIELDS` (s, rad, m, rad).
    a, b : rows to map. n_rows : rows with kinematics (a scan's successor must be below it).
    deskew : bool — interpolate per beam (False: each scan at its own pose, beam times 0 or
        none). cos_l, sin_l : (n_beams,) — of the beam angles. beam_time : (n_beams,) s.
    order : (n_beams,) int64 — beams by beam time (stable), the order of the output.
    mount : (3,) float64 — d0, d1, d2 (m).
    out : (≥ k, 4) float64 — written: x, y, z (m, world), t (s) per reading, scan by scan,
        each scan's readings in time order. row_ptr : (≥ b − a + 1,) int64 — written: the
        first output row of each scan.

    Returns
    -------
    int — k, the number of points written.
    """
    d0, d1, d2 = mount[0], mount[1], mount[2]
    rot = np.empty(9)
    k = 0
    for r in range(a, b):
        row_ptr[r - a] = k
        if deskew:
            if r + 1 < n_rows:
                lo, hi = r, r + 1
            elif r >= 1:
                lo, hi = r - 1, r
            else:
                lo, hi = r, r
        else:
            lo, hi = r, r
        hold = lo == hi
        t_r = kin[r, 0]
        t1 = kin[lo, 0]
        span = 1.0 if hold else kin[hi, 0] - t1
        pan1, pan2 = kin[lo, 1], kin[hi, 1]
        tilt1, tilt2 = kin[lo, 2], kin[hi, 2]
        x1, x2 = kin[lo, 3], kin[hi, 3]
        y1, y2 = kin[lo, 4], kin[hi, 4]
        z1, z2 = kin[lo, 5], kin[hi, 5]
        h1 = kin[lo, 6]
        h2 = h1 + _wrap(kin[hi, 6] - h1)
        p1, p2 = kin[lo, 7], kin[hi, 7]
        f1, f2 = kin[lo, 8], kin[hi, 8]
        turret_fixed = hold or (pan1 == pan2 and tilt1 == tilt2)
        heading_fixed = hold or h1 == h2
        level = p1 == 0.0 and p2 == 0.0 and f1 == 0.0 and f2 == 0.0
        attitude_fixed = hold or (p1 == p2 and f1 == f2 and heading_fixed)
        cp = sp = ch = sh = ct = st = 0.0
        if turret_fixed:
            cp, sp = math.cos(-tilt1), math.sin(-tilt1)
            ch, sh = math.cos(pan1), math.sin(pan1)
        if level and heading_fixed:
            ct, st = math.cos(h1), math.sin(h1)
        if not level and attitude_fixed:
            _rotation(h1, p1, f1, rot)
        for jj in range(order.size):
            j = order[jj]
            rho = ranges[r, j]
            if not math.isfinite(rho):
                continue
            tb = t_r + beam_time[j]
            w = 0.0 if hold else (tb - t1) / span
            v = 1.0 - w
            if not turret_fixed:
                gh = pan1 * (1 - w) + pan2 * w
                gp = -(tilt1 * (1 - w) + tilt2 * w)
                cp, sp = math.cos(gp), math.sin(gp)
                ch, sh = math.cos(gh), math.sin(gh)
            cl, sl = cos_l[j], sin_l[j]
            xr = rho * (cl * cp * ch - sl * sh) + d2 * cp * ch + d1 * sp * ch
            yr = rho * (cl * cp * sh + sl * ch) + d2 * cp * sh + d1 * sp * sh
            zr = -rho * cl * sp - d2 * sp + d1 * cp + d0
            px = x1 * v + x2 * w
            py = y1 * v + y2 * w
            pz = z1 * v + z2 * w
            if level:
                if not heading_fixed:
                    hb = h1 * v + h2 * w
                    ct, st = math.cos(hb), math.sin(hb)
                out[k, 0] = ct * xr + (-st) * yr + px
                out[k, 1] = st * xr + ct * yr + py
                out[k, 2] = zr + pz
            else:
                if not attitude_fixed:
                    _rotation(h1 * v + h2 * w, p1 * v + p2 * w, f1 * v + f2 * w, rot)
                out[k, 0] = rot[0] * xr + rot[2] * zr + rot[1] * yr + px
                out[k, 1] = rot[3] * xr + rot[5] * zr + rot[4] * yr + py
                out[k, 2] = rot[6] * xr + rot[8] * zr + rot[7] * yr + pz
            out[k, 3] = tb
            k += 1
    row_ptr[b - a] = k
    return k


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
def map_scans(
    ranges,
    kin,
    a,
    b,
    n_rows,
    cos_l,
    sin_l,
    beam_time,
    order,
    height,
    hits,
    last_hit,
    zsum,
    vcount,
    hm_keys,
    hm_slots,
    mem,
    mem_keys,
    mem_slots,
    fp,
    ip,
    weights,
    clock,
    pts,
    row_ptr,
    touched,
    mark,
    missing,
    counts,
):
    """Map scans [a, b) (whole ticks, ticks in order): per tick, its points into the height map
    (eq. 7) in time order, the data clock (forgetting, eq. 13), then every cell the tick touched
    observed once — g of eq. (12) on the map as it stands after the tick, +increment or 0.

    The same updates as the numpy path of `MapPipeline` (`HeightMap.add_points_ticked`,
    `TickHistory.replay`, `gradient_at`, `ObstacleMemory.observe_keys` and `advance`), one tick at
    a time, so any cut of a stream into calls gives the same map.

    ranges, kin, a, b, n_rows, cos_l, sin_l, beam_time, order : as for `deskew_points`
        (`kin[:, 9]` is the tick of each scan).
    height, hits, last_hit, zsum, vcount : the height map's pools (`TileGrid.data`; zsum and
        vcount only for the mean). hm_keys, hm_slots : its `TileGrid.directory()`.
    mem, mem_keys, mem_slots : the obstacle memory's pool and directory.
    fp, ip : (FP_SIZE,) float64 / (IP_SIZE,) int64 parameters (the FP_* / IP_* positions).
    weights : ((2R+1)²,) float64 — eq. (11)'s kernel, row-major.
    clock : (3,) float64 — in/out: the memory's t0 (NaN before the first tick), its
        forgettings, and the data time of the last tick mapped.
    pts, row_ptr, touched, mark, missing : scratch — (≥ readings, 4), (≥ b − a + 1,),
        (≥ readings, 3) int64, (≥ height.size / 8,) uint8 all zero (a bit per cell), (m,)
        int64.
    counts : (4,) or (5,) int64 — out, added to: points, ticks, cells observed, obstacle
        observations (and points dropped beyond the grids' reach, ±2²⁰ tiles: a broken pose;
        such points are never mapped, as on the reference path).

    Returns
    -------
    int — 0 when mapped; n > 0 when n tiles are missing (their keys in `missing[:n]`, nothing
    changed: create them and call again); −2 when `missing` is too small (nothing changed).
    """
    ax, ay, cell = fp[FP_AX], fp[FP_AY], fp[FP_CELL]
    quantum, gap, threshold, least = fp[FP_QUANTUM], fp[FP_GAP], fp[FP_THRESHOLD], fp[FP_LEAST]
    forget_period = fp[FP_FORGET_PERIOD]
    bits, aggregate, min_hits, mode = ip[IP_BITS], ip[IP_AGGREGATE], ip[IP_MIN_HITS], ip[IP_MODE]
    increment, cap, radius = ip[IP_INCREMENT], ip[IP_CAP], ip[IP_RADIUS]
    window = ip[IP_FORGET_WINDOW]
    size = np.int64(1) << (2 * bits)
    limit = np.int64(_TILE_OFFSET) << bits
    k = deskew_points(
        ranges, kin, a, b, n_rows, ip[IP_DESKEW] != 0, cos_l, sin_l, beam_time, order,
        fp[FP_D0 : FP_D2 + 1], pts, row_ptr,
    )  # fmt: skip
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
                _forget(mem, mem_keys, mem_slots, bits, size, m_c, n_c, window, int(due - clock[1]))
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
    if counts.size > 4:
        counts[4] += n_beyond
    return 0


# -- the final dense analysis: eq. (11) and (12) on a window ------------------------------------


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
    height_pool, hits_pool, keys, slots, bits, m0, n0, min_hits, radius, pad, weights, least,
    total, mode, quantum, refill, height, hits, unknown, smoothed, gradient,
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
        directory and tile bits. What eq. (11) sums are the heights (paper: the quantised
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


def compile_all() -> float:
    """Compile (or load from the on-disk cache) every kernel on tiny inputs; returns seconds."""
    start = time.perf_counter()
    beams = 3
    ranges = np.array([[1.0, 2.0, np.nan], [1.5, 2.5, 3.0]])
    kin = np.zeros((2, len(KIN_FIELDS)))
    kin[1, 0] = 0.04
    kin[:, 2] = -0.5
    angles = np.array([-0.5, 0.0, 0.5])
    cos_l, sin_l = np.cos(angles), np.sin(angles)
    beam_time = np.array([0.0, 0.01, 0.005])
    order = np.argsort(beam_time, kind="stable")
    fp = np.zeros(FP_SIZE)
    fp[[FP_CELL, FP_QUANTUM, FP_GAP, FP_THRESHOLD, FP_LEAST]] = (0.03, 0.02, 1.0, 0.04, 1.2)
    fp[[FP_D0, FP_D1, FP_D2, FP_FORGET_PERIOD]] = (0.8, 0.025, 0.075, 10.0)
    ip = np.zeros(IP_SIZE, np.int64)
    ip[[IP_BITS, IP_MIN_HITS, IP_INCREMENT, IP_CAP, IP_RADIUS, IP_FORGET_WINDOW, IP_DESKEW]] = (
        2, 1, 2, 9, 1, 10, 1,
    )  # fmt: skip
    size = 16
    hm_keys = np.array([_tile_key_py(0, 0)], np.int64)
    slots = np.zeros(1, np.int64)
    weights = np.ones(9)
    for aggregate in AGGREGATES.values():
        ip[IP_AGGREGATE] = aggregate
        map_scans(
            ranges, kin, 0, 2, 2, cos_l, sin_l, beam_time, order,
            np.full(size, np.nan), np.zeros(size, np.int32), np.full(size, np.nan),
            np.zeros(size, np.int64), np.zeros(size, np.int32), hm_keys, slots,
            np.full(size, -1, np.int8), hm_keys.copy(), slots.copy(), fp, ip, weights,
            np.array([np.nan, 0.0, np.nan]), np.empty((2 * beams, 4)), np.empty(3, np.int64),
            np.empty((2 * beams, 3), np.int64), np.zeros(size, np.uint8), np.empty(4, np.int64),
            np.zeros(4, np.int64),
        )  # fmt: skip
    pool_h, pool_k = np.zeros(size), np.ones(size, np.int32)
    outs = (np.empty((2, 2)), np.empty((2, 2), np.int32), np.empty((2, 2), np.bool_),
            np.empty((2, 2)), np.empty((2, 2)))  # fmt: skip
    for mode, min_hits in ((0, 1), (1, 1), (0, 2)):
        dense_terrain(
            pool_h, pool_k, hm_keys, slots, 2, 0, 0, min_hits, 1, 2, weights, 1.2, 9.0, mode,
            0.02, min_hits > 1, *outs,
        )  # fmt: skip
    dense_field(pool_h, np.nan, hm_keys, slots, 2, 0, 0, outs[0])
    tile_extents(pool_k, hm_keys, slots, 2)
    dense_field(np.zeros(size, np.int8), -1, hm_keys, slots, 2, 0, 0, np.empty((2, 2), np.int8))
    return time.perf_counter() - start


def _tile_key_py(tm: int, tn: int) -> int:
    return ((tm + _TILE_OFFSET) << _TILE_BITS_AXIS) | (tn + _TILE_OFFSET)
