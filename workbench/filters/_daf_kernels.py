"""The DAF's compiled kernels (numba): eq. (9)–(10) batch and streaming, each held to the numpy
reference of `workbench.filters.daf` by oracle tests (tests/workbench/filters/test_kernels.py,
test_stream_kernels.py).

=================  ============================================================  ============
kernel             what it replaces (the reference)                              agreement
=================  ============================================================  ============
`neighbour_dmin`   `daf.neighbour_dmin_reference`: eq. (9), the smallest |Δρ|    bit for bit
                   over the valid direct neighbours (NaN: none)
`daf_keep`         `daf.daf_reference`: eq. (9)–(10) in one pass, a σ number or   the same
                   a σ(ρ) band table, one motion term per scan                   decisions
`daf_push`         `_daf_stream.ReferenceWindow.push`: each scan decided on the   the same
                   window of its direct neighbours once scan i + 1 has arrived   decisions
=================  ============================================================  ============

One scan's Δρ_min is computed in one place, `_dmin_row` (the scan and the scans before and after
it, either may be absent), and decided in one place, `_decide_row` (the σ bands and the tie
bounds of `Rule`); the three kernels are loops over scans around these two. Every difference,
minimum, subtraction and comparison is the reference's own float64 operation (a minimum is exact,
``|a − b| = |b − a|``), so the results are identical, not close, ties included
(`workbench.filters.exact`).

The parameters reach the kernels as one record, `Rule` (a named tuple numba types field by
field), made by `workbench.filters.daf.kernel_rule` from the parameters and the `SigmaTable`.
Every kernel and every function it calls share this file: numba's on-disk cache notices a change
only in the file of the cached function (numba#1833), and a constant of another file would be
frozen into the cache, so the kernels read none (the tolerances come in the `Rule`).

Compiled on first use and cached on disk (``cache=True``); `compile_all` compiles them up front
(the benchmark reports its time). ``WORKBENCH_FILTERS_KERNELS=0`` in the environment makes the
DAF take the numpy reference path (`enabled`).
"""

from __future__ import annotations

import math
import time
from typing import NamedTuple

import numpy as np
from numba import njit

from workbench import switches

__all__ = [
    "ENV",
    "RING",
    "S_T",
    "S_UNITS",
    "Rule",
    "compile_all",
    "daf_keep",
    "daf_push",
    "enabled",
    "neighbour_dmin",
]

#: the environment variable; 0, false, no or off select the numpy reference path
ENV = switches.FILTERS


def enabled() -> bool:
    """True unless ``WORKBENCH_FILTERS_KERNELS`` is ``0`` (or ``false``/``no``/``off``)."""
    return switches.enabled(ENV)


class Rule(NamedTuple):
    """Eq. (9)–(10) as the kernels read them. Index ``u`` of the per-scale fields is the scale
    of `workbench.filters.exact.SCALES` (0: metres, then the codes' units)."""

    #: the 3×3 window of eq. (8), else the 4 direct neighbours of eq. (9)
    eight: bool
    #: v_robot from the poses (the streaming push computes it per scan, as `daf.robot_speed`)
    pose: bool
    #: m/s, |v_target|; s, the period T of eq. (10)
    v_target: float
    period: float
    #: (n_scales,) — codes per metre of each scale (1.0 for metres)
    per_metre: np.ndarray
    #: (n_scales,) — (|v_target| + |v_robot|)·T of a constant v_robot in each scale
    motion: np.ndarray
    #: (n_scales, n_bands) — the bound of each σ band in each scale (`RangeScale.bound`)
    bounds: np.ndarray
    #: (n_bands − 1,) — metres, the inner band edges (band = how many are ≤ ρ)
    inner: np.ndarray
    #: codes — `exact.CODE_TOLERANCE`: codes are the readings when ``|ρ·per − code|`` ≤ it
    code_tolerance: float


@njit(cache=True, nogil=True)
def _dmin_at(up, cur, down, has_up: bool, has_down: bool, j: int, eight: bool) -> float:
    """Δρ_min at beam j of `cur` with bounds tests (NaN: no valid neighbour). A |Δρ| of NaN (a
    NaN reading on either side) is no neighbour; the minimum is exact, so the order is free."""
    m = cur.size
    c = cur[j]
    best = np.inf
    found = False
    for dj in (-1, 1):
        if 0 <= j + dj < m:
            d = abs(cur[j + dj] - c)
            if d == d:
                found = True
                best = d if d < best else best
    for row, present in ((up, has_up), (down, has_down)):
        if not present:
            continue
        for dj in (-1, 0, 1):
            if (dj == 0 or eight) and 0 <= j + dj < m:
                d = abs(row[j + dj] - c)
                if d == d:
                    found = True
                    best = d if d < best else best
    return best if found else np.nan


@njit(cache=True, nogil=True)
def _dmin_row(up, cur, down, has_up: bool, has_down: bool, eight: bool, out) -> None:
    """Eq. (9): Δρ_min of every beam of scan `cur` into `out` (NaN: no valid neighbour), with
    `up` / `down` the scans before and after it where `has_up` / `has_down` (else ignored)."""
    m = cur.size
    if not (has_up and has_down and m > 2):
        for j in range(m):
            out[j] = _dmin_at(up, cur, down, has_up, has_down, j, eight)
        return
    # an inner scan: every neighbour of beams 1 … m − 2 exists
    if eight:
        for j in range(1, m - 1):
            c = cur[j]
            d1, d2 = abs(up[j] - c), abs(down[j] - c)
            d3, d4 = abs(cur[j - 1] - c), abs(cur[j + 1] - c)
            d5, d6 = abs(up[j - 1] - c), abs(up[j + 1] - c)
            d7, d8 = abs(down[j - 1] - c), abs(down[j + 1] - c)
            best = np.inf
            best = d1 if d1 < best else best
            best = d2 if d2 < best else best
            best = d3 if d3 < best else best
            best = d4 if d4 < best else best
            best = d5 if d5 < best else best
            best = d6 if d6 < best else best
            best = d7 if d7 < best else best
            best = d8 if d8 < best else best
            found = (d1 == d1) | (d2 == d2) | (d3 == d3) | (d4 == d4)
            found = found | (d5 == d5) | (d6 == d6) | (d7 == d7) | (d8 == d8)
            out[j] = best if found else np.nan
    else:
        for j in range(1, m - 1):
            c = cur[j]
            d1, d2 = abs(up[j] - c), abs(down[j] - c)
            d3, d4 = abs(cur[j - 1] - c), abs(cur[j + 1] - c)
            best = np.inf
            best = d1 if d1 < best else best
            best = d2 if d2 < best else best
            best = d3 if d3 < best else best
            best = d4 if d4 < best else best
            found = (d1 == d1) | (d2 == d2) | (d3 == d3) | (d4 == d4)
            out[j] = best if found else np.nan
    out[0] = _dmin_at(up, cur, down, True, True, 0, eight)
    out[m - 1] = _dmin_at(up, cur, down, True, True, m - 1, eight)


@njit(cache=True, nogil=True)
def _decide_row(dmin, motion: float, bounds, inner, metres, out) -> None:
    """Eq. (10): ``out[j] = (Δρ_min − motion) ≤ σ(ρ_j)`` with the tie rule (`bounds`: each band's
    σ in the image's scale, as `RangeScale.bound`); NaN (no valid neighbour) is False.

    With several bands the band is looked up only between the smallest and the largest bound
    (as `daf._decide`): band = the number of `inner` edges ≤ ρ (`metres`), as `SigmaTable`."""
    m = dmin.size
    nb = bounds.size
    if nb == 1:
        limit = bounds[0]
        for j in range(m):
            out[j] = (dmin[j] - motion) <= limit
        return
    lo = hi = bounds[0]
    for b in range(1, nb):
        lo = min(lo, bounds[b])
        hi = max(hi, bounds[b])
    # a branch-free pass on the smallest bound (as fast as one σ), then the band lookup only
    # where a row has readings between the smallest and the largest bound
    unsure = False
    for j in range(m):
        e = dmin[j] - motion
        out[j] = e <= lo  # NaN: False
        unsure |= (e > lo) & (e <= hi)
    if not unsure:
        return
    for j in range(m):
        e = dmin[j] - motion
        if e > lo and e <= hi:
            r = metres[j]
            band = 0
            while band < nb - 1 and inner[band] <= r:
                band += 1
            out[j] = e <= bounds[band]


@njit(cache=True, nogil=True)
def neighbour_dmin(r: np.ndarray, eight: bool) -> np.ndarray:
    """(n_scans, n_beams) float64 Δρ_min of a C-contiguous float64 image (NaN: no valid
    neighbour, or a NaN reading); `eight`: the 3×3 window, else the 4 direct neighbours."""
    n, m = r.shape
    out = np.empty((n, m))
    for i in range(n):
        up = r[i - 1] if i > 0 else r[i]
        down = r[i + 1] if i < n - 1 else r[i]
        _dmin_row(up, r[i], down, i > 0, i < n - 1, eight, out[i])
    return out


@njit(cache=True, nogil=True)
def daf_keep(r: np.ndarray, metres: np.ndarray, motion: np.ndarray, u: int, rule: Rule):
    """(n_scans, n_beams) bool — the DAF's decisions on image `r` in scale `u` of the rule.

    r : C-contiguous float64 image (metres or integer codes); metres : the same readings in
    metres (the σ band lookup; `r` itself when `r` is in metres); motion : (n_scans,) or (1,)
    (one for every scan) float64 — the motion term of eq. (10) in the image's units. One scan's
    Δρ_min at a time (a row buffer), so the image is read once and only the decisions written.
    """
    n, m = r.shape
    keep = np.empty((n, m), np.bool_)
    dmin = np.empty(m)
    per_scan = motion.size > 1
    bounds = rule.bounds[u]
    for i in range(n):
        up = r[i - 1] if i > 0 else r[i]
        down = r[i + 1] if i < n - 1 else r[i]
        _dmin_row(up, r[i], down, i > 0, i < n - 1, rule.eight, dmin)
        _decide_row(dmin, motion[i if per_scan else 0], bounds, rule.inner, metres[i], keep[i])
    return keep


# -- the streaming push ----------------------------------------------------------------------------
# State: a ring of `RING` scans (slot ``s % RING`` holds scan s of the stream) — ``ring[0]`` the
# ranges in metres, ``ring[1]`` the image of integer codes where the scan carries codes that are
# its readings, ``scan`` each slot's scale (an index of the rule's scales: 0 = metres), time and
# position (t, x, y, z: for ``v_robot = "pose"``) — and ``st = [scans seen, scans decided]``.

#: scans the ring holds (a scan is decided with the scans before and after it)
RING = 4
#: columns of ``scan``: the scale index (as a float), then t, x, y, z
S_UNITS, S_T = 0, 1


@njit(cache=True, nogil=True)
def _speed(scan: np.ndarray, up: int, cur: int, down: int) -> float:
    """The robot's speed at slot `cur` as `daf.robot_speed` computes it on the scans
    (up, cur, down) (−1: absent): numpy.gradient's formulas, term by term."""
    t = S_T
    if up >= 0 and down >= 0:
        dx1 = scan[cur, t] - scan[up, t]
        dx2 = scan[down, t] - scan[cur, t]
        v0 = v1 = v2 = 0.0
        if dx1 == dx2:  # numpy.gradient's uniform spacing
            den = 2.0 * dx1
            v0 = (scan[down, t + 1] - scan[up, t + 1]) / den
            v1 = (scan[down, t + 2] - scan[up, t + 2]) / den
            v2 = (scan[down, t + 3] - scan[up, t + 3]) / den
        else:
            a = -(dx2) / (dx1 * (dx1 + dx2))
            b = (dx2 - dx1) / (dx1 * dx2)
            c = dx1 / (dx2 * (dx1 + dx2))
            v0 = a * scan[up, t + 1] + b * scan[cur, t + 1] + c * scan[down, t + 1]
            v1 = a * scan[up, t + 2] + b * scan[cur, t + 2] + c * scan[down, t + 2]
            v2 = a * scan[up, t + 3] + b * scan[cur, t + 3] + c * scan[down, t + 3]
    elif down >= 0 or up >= 0:
        lo, hi = (cur, down) if down >= 0 else (up, cur)
        dx = scan[hi, t] - scan[lo, t]
        v0 = (scan[hi, t + 1] - scan[lo, t + 1]) / dx
        v1 = (scan[hi, t + 2] - scan[lo, t + 2]) / dx
        v2 = (scan[hi, t + 3] - scan[lo, t + 3]) / dx
    else:
        return 0.0  # one scan: robot_speed's zeros
    return math.sqrt(v0 * v0 + v1 * v1 + v2 * v2)


@njit(cache=True, nogil=True)
def _decide_slot(ring, scan, s, has_up, has_down, rule, dmin, out):
    """The decisions of scan s of the stream (its neighbours s − 1, s + 1 where present)."""
    cur_slot = s % RING
    up_slot = (s - 1) % RING if has_up else cur_slot
    down_slot = (s + 1) % RING if has_down else cur_slot
    u = int(scan[cur_slot, S_UNITS])
    # on the codes when every scan of the window carries codes in the same units
    if u > 0 and has_up and int(scan[up_slot, S_UNITS]) != u:
        u = 0
    if u > 0 and has_down and int(scan[down_slot, S_UNITS]) != u:
        u = 0
    img = ring[1] if u > 0 else ring[0]
    if rule.pose:
        v = _speed(scan, up_slot if has_up else -1, cur_slot, down_slot if has_down else -1)
        motion = ((rule.v_target + abs(v)) * rule.period) * rule.per_metre[u]
    else:
        motion = rule.motion[u]
    _dmin_row(img[up_slot], img[cur_slot], img[down_slot], has_up, has_down, rule.eight, dmin)
    _decide_row(dmin, motion, rule.bounds[u], rule.inner, ring[0, cur_slot], out)


@njit(cache=True, nogil=True)
def daf_push(ring, scan, st, ranges, codes, unit, t, pose, final, rule, keep):
    """Push scans into the ring and decide every scan that now has its next scan (and, when
    `final`, the last one, without a next scan); returns the number of scans decided.

    ring : (2, RING, n_beams) float64 — ranges in metres; their integer codes. scan : (RING, 5)
        float64 — scale index, t, x, y, z. st : (2,) int64 — scans seen, scans decided (in/out).
    ranges : (k, n_beams) float64 — the new scans (metres, NaN: no echo). codes : (k, n_beams)
        uint16 (read when unit > 0) — their raw values. unit : int — the block's scale index
        (0: none). t : (k,) float64. pose : (k, 6) float64, or (0, 6): zeros.
    rule : `Rule`. keep : (≥ decided, n_beams) bool — out, the decisions in stream order.
    """
    k, m = ranges.shape
    seen = st[0]
    decided = st[1]
    dmin = np.empty(m)  # one scan's Δρ_min
    o = 0
    for q in range(k):
        s = seen + q
        slot = s % RING
        rr, rc = ring[0, slot], ring[1, slot]
        row = ranges[q]
        for j in range(m):
            rr[j] = row[j]
        u = unit
        if u > 0:  # workbench.filters.exact: codes that are the readings
            per = rule.per_metre[u]
            crow = codes[q]
            for j in range(m):
                if abs(row[j] * per - np.float64(crow[j])) > rule.code_tolerance:
                    u = 0
                    break
            if u > 0:
                for j in range(m):
                    rc[j] = np.rint(row[j] * per)
        info = scan[slot]
        info[S_UNITS] = u
        info[S_T] = t[q]
        if rule.pose and pose.shape[0] > 0:
            info[S_T + 1] = pose[q, 0]
            info[S_T + 2] = pose[q, 1]
            info[S_T + 3] = pose[q, 2]
        else:
            info[S_T + 1] = info[S_T + 2] = info[S_T + 3] = 0.0
        if s >= 1:  # scan s − 1 has its next scan
            _decide_slot(ring, scan, s - 1, s >= 2, True, rule, dmin, keep[o])
            o += 1
            decided = s
    seen += k
    if final and decided < seen:
        s = seen - 1
        _decide_slot(ring, scan, s, s >= 1, False, rule, dmin, keep[o])
        o += 1
        decided = seen
    st[0] = seen
    st[1] = decided
    return o


def compile_all() -> float:
    """Compile (or load from the cache) every kernel; returns the seconds it took."""
    start = time.perf_counter()
    r = np.array([[1.0, np.nan, 2.0], [1.5, 1.0, 3.0]])
    scales = np.array([1.0, 100.0, 1000.0])
    for eight in (False, True):
        neighbour_dmin(r, eight)
        for pose in (False, True):
            for bands in (1, 2):
                inner = np.full(bands - 1, 2.0)
                inner.flags.writeable = False  # as `SigmaTable.inner` and `daf._NO_EDGES` are
                rule = Rule(
                    eight=eight,
                    pose=pose,
                    v_target=0.0,
                    period=0.04,
                    per_metre=scales,
                    motion=np.zeros(3),
                    bounds=np.full((3, bands), 0.5),
                    inner=inner,
                    code_tolerance=1e-6,
                )
                daf_keep(r, r, np.zeros(2), 0, rule)
                m = r.shape[1]
                ring, scan = np.zeros((2, RING, m)), np.zeros((RING, 5))
                codes = np.array([[100, 0, 200], [150, 100, 300]], np.uint16)
                keep = np.zeros((3, m), np.bool_)
                t, pose6 = np.array([0.0, 0.1]), np.zeros((2, 6))
                st = np.zeros(2, np.int64)
                daf_push(ring, scan, st, r, codes, 1, t, pose6, True, rule, keep)
    return time.perf_counter() - start
