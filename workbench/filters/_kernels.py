"""Compiled kernels (numba) for the DAF's hot path, each beside the numpy reference it replaces:
the references stay the definitions, oracle tests hold the two together
(tests/workbench/filters/test_kernels.py).

=================  ===========================================================  ============
kernel             what it replaces (the reference, `workbench.filters.daf`)    agreement
=================  ===========================================================  ============
`neighbour_dmin`   `daf.neighbour_dmin_reference`: eq. (9), the smallest |Δρ|   bit for bit
                   over the valid direct neighbours (NaN: none)
`daf_keep`         `daf.daf_reference` with a scalar σ: eq. (9)–(10) in one      the same
                   pass, ``(Δρ_min − motion_i) ≤ limit`` per reading             decisions
=================  ===========================================================  ============

Every difference, minimum, subtraction and comparison is the reference's own float64 operation
(a minimum is exact, ``|a − b| = |b − a|``), so the results are identical, not close: Δρ_min bit
for bit, every decision the same, ties included (`workbench.filters.exact`).

The streaming push `daf_push` (below; `workbench.filters._stream_kernels` names it) lives in this
file too: numba's on-disk cache notices a change only in the file of the cached function, not in
the functions it calls from other files (numba#1833), so a kernel and every kernel it calls share
one file.

Compiled on first use and cached on disk (``cache=True``); `compile_all` compiles them up front
(the benchmark reports its time). ``WORKBENCH_FILTERS_KERNELS=0`` in the environment makes the
DAF take the numpy reference path (`enabled`).
"""

from __future__ import annotations

import math
import time

import numpy as np
from numba import njit

from workbench import switches

__all__ = [
    "EIGHT",
    "ENV",
    "FINAL",
    "POSE",
    "RING",
    "S_T",
    "S_UNITS",
    "compile_all",
    "compile_stream",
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


@njit(cache=True, nogil=True)
def _border(r: np.ndarray, i: int, j: int, eight: bool) -> float:
    """Δρ_min at (i, j) with bounds tests (the image's border); NaN: no valid neighbour.
    A |Δρ| of NaN (a NaN reading on either side) is no neighbour; the minimum is exact."""
    n, m = r.shape
    c = r[i, j]
    best = np.inf
    found = False
    for di in (-1, 0, 1):
        for dj in (-1, 0, 1):
            if (di == 0 and dj == 0) or (not eight and di != 0 and dj != 0):
                continue
            a, b = i + di, j + dj
            if 0 <= a < n and 0 <= b < m:
                d = abs(r[a, b] - c)
                if d == d:
                    found = True
                    if d < best:
                        best = d
    return best if found else np.nan


@njit(cache=True, nogil=True)
def _inner_row(up, row, down, out, eight: bool) -> None:
    """Δρ_min of the beams 1 … m − 2 of an inner scan (every neighbour exists), NaN for none."""
    m = row.size
    if eight:
        for j in range(1, m - 1):
            c = row[j]
            d1, d2 = abs(up[j] - c), abs(down[j] - c)
            d3, d4 = abs(row[j - 1] - c), abs(row[j + 1] - c)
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
            c = row[j]
            d1, d2 = abs(up[j] - c), abs(down[j] - c)
            d3, d4 = abs(row[j - 1] - c), abs(row[j + 1] - c)
            best = np.inf
            best = d1 if d1 < best else best
            best = d2 if d2 < best else best
            best = d3 if d3 < best else best
            best = d4 if d4 < best else best
            found = (d1 == d1) | (d2 == d2) | (d3 == d3) | (d4 == d4)
            out[j] = best if found else np.nan


@njit(cache=True, nogil=True)
def _dmin_row(r: np.ndarray, i: int, out: np.ndarray, eight: bool) -> None:
    """Δρ_min of scan i into `out` (n_beams,)."""
    n, m = r.shape
    if 0 < i < n - 1 and m > 2:
        _inner_row(r[i - 1], r[i], r[i + 1], out, eight)
        out[0] = _border(r, i, 0, eight)
        out[m - 1] = _border(r, i, m - 1, eight)
    else:
        for j in range(m):
            out[j] = _border(r, i, j, eight)


@njit(cache=True, nogil=True)
def neighbour_dmin(r: np.ndarray, eight: bool) -> np.ndarray:
    """(n_scans, n_beams) float64 Δρ_min of a C-contiguous float64 image (NaN: no valid
    neighbour, or a NaN reading); `eight`: the 3×3 window, else the 4 direct neighbours."""
    n, m = r.shape
    out = np.empty((n, m))
    for i in range(n):
        _dmin_row(r, i, out[i], eight)
    return out


@njit(cache=True, nogil=True)
def daf_keep(r: np.ndarray, motion: np.ndarray, limit: float, eight: bool) -> np.ndarray:
    """(n_scans, n_beams) bool: ``(Δρ_min − motion[i]) ≤ limit`` (False where Δρ_min is NaN).

    r : C-contiguous float64 image (metres or integer codes); motion : (n_scans,) or (1,)
    (one for every scan) float64 in the image's units; limit : σ in the image's units plus the
    tie tolerance. One scan's Δρ_min at a time (a row buffer), so the image is read once and
    only the decisions are written.
    """
    n, m = r.shape
    keep = np.empty((n, m), np.bool_)
    dmin = np.empty(m)
    per_scan = motion.size > 1
    for i in range(n):
        _dmin_row(r, i, dmin, eight)
        mi = motion[i if per_scan else 0]
        out = keep[i]
        for j in range(m):
            out[j] = (dmin[j] - mi) <= limit  # NaN: False
    return keep


def compile_all() -> float:
    """Compile (or load from the cache) the batch kernels; returns the seconds it took."""
    start = time.perf_counter()
    r = np.array([[1.0, np.nan, 2.0], [1.5, 1.0, 3.0]])
    for eight in (False, True):
        neighbour_dmin(r, eight)
        daf_keep(r, np.zeros(2), 0.5, eight)
    return time.perf_counter() - start


# -- the streaming push ----------------------------------------------------------------------------
# The compiled (numba) push of the streaming DAF: one kernel call per pushed block, on ring
# buffers of the filter's history, no per-push Python machinery.
#
# =============  ================================================================  ==============
# kernel         what it replaces (the reference, `workbench.filters._daf_stream`)  agreement
# =============  ================================================================  ==============
# `daf_push`     `_daf_stream.ReferenceWindow.push`: each scan decided by            the same
#                `daf.daf_reference` on the window of its direct neighbours          decisions
#                (scans i − 1 … i + 1), once scan i + 1 has arrived
# =============  ================================================================  ==============
#
# State: a ring of `RING` scans (slot ``s % RING`` holds scan s of the stream) — ``ring[0]`` the
# ranges in metres, ``ring[1]`` the image of integer codes where the scan carries codes that are
# its readings, ``scan`` each slot's units (an index into the units of ``par``: 0 = metres), time
# and position (t, x, y, z: for ``v_robot = "pose"``) — and ``st = [scans seen, scans decided]``.
# Every difference, minimum, subtraction and comparison is the reference's own float64 operation,
# in the reference's order (the batch kernels above), so the decisions are identical, ties
# included (`workbench.filters.exact`). Compiled on first use and cached on disk (``cache=True``).

#: scans the ring holds (a scan is decided with the scans before and after it)
RING = 4
#: columns of ``scan``: the units index (as a float), then t, x, y, z
S_UNITS, S_T = 0, 1
#: bits of ``flags``: the end of the stream, the 3×3 window, v_robot from the poses
FINAL, EIGHT, POSE = 1, 2, 4
#: codes — as `workbench.filters.exact.CODE_TOLERANCE` (the codes-are-the-readings check)
_CODE_TOLERANCE = 1e-6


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
def _dmin_at(up, cur, down, has_up: bool, has_down: bool, j: int, eight: bool) -> float:
    """Δρ_min at beam j of `cur` with bounds tests (NaN: no valid neighbour), as
    `_kernels._border` on the window's rows; a minimum is exact."""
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
def _decide(ring, scan, s, has_up, has_down, flags, par, table, dmin, out):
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
    up, cur, down = img[up_slot], img[cur_slot], img[down_slot]
    metres = ring[0, cur_slot]
    n_units = (par.size - 2) // 2
    eight = (flags & EIGHT) != 0
    if flags & POSE:
        v = _speed(scan, up_slot if has_up else -1, cur_slot, down_slot if has_down else -1)
        motion = ((par[0] + abs(v)) * par[1]) * par[2 + u]
    else:
        motion = par[2 + n_units + u]
    bnd = table[u]
    inner = table[n_units]
    m = cur.size
    if has_up and has_down and m > 2:  # an inner scan: the batch kernel's row loop
        _inner_row(up, cur, down, dmin, eight)
        dmin[0] = _dmin_at(up, cur, down, True, True, 0, eight)
        dmin[m - 1] = _dmin_at(up, cur, down, True, True, m - 1, eight)
    else:
        for j in range(m):
            dmin[j] = _dmin_at(up, cur, down, has_up, has_down, j, eight)
    if bnd.size == 1:
        limit = bnd[0]
        for j in range(m):
            out[j] = (dmin[j] - motion) <= limit  # NaN (no valid neighbour): False
    else:
        # a σ band table: e ≤ bound(σ(ρ)), the band looked up only between the smallest and
        # the largest bound (`daf._decide`); band = the number of inner edges ≤ ρ (metres),
        # as `SigmaTable.__call__` finds it
        nb = bnd.size
        lo = hi = bnd[0]
        for b in range(1, nb):
            lo = min(lo, bnd[b])
            hi = max(hi, bnd[b])
        for j in range(m):
            e = dmin[j] - motion
            if e <= lo:
                out[j] = True
            elif not e <= hi:  # NaN too
                out[j] = False
            else:
                r = metres[j]
                band = 0
                while band < nb - 1 and inner[band] <= r:
                    band += 1
                out[j] = e <= bnd[band]


@njit(cache=True, nogil=True)
def daf_push(ring, scan, st, ranges, codes, unit, t, pose, flags, par, table, keep):
    """Push scans into the ring and decide every scan that now has its next scan (and, with
    the FINAL flag, the last one, without a next scan); returns the number of scans decided.

    ring : (2, RING, n_beams) float64 — ranges in metres; their integer codes. scan : (RING, 5)
        float64 — units index, t, x, y, z. st : (2,) int64 — scans seen, scans decided (in/out).
    ranges : (k, n_beams) float64 — the new scans (metres, NaN: no echo). codes : (k, n_beams)
        uint16 (read when unit > 0) — their raw values. unit : int — the block's units index
        (0: none). t : (k,) float64. pose : (k, 6) float64, or (0, 6): zeros.
    flags : FINAL | EIGHT | POSE. par : (2 + 2·n_units,) float64 — |v_target| (m/s), period (s),
        codes per metre by units index (1.0 first), then the motion term of a constant v_robot
        by units index (in the image's units). table : (n_units + 1, n_bands) float64 — σ of each
        band in each units' image plus the tie tolerance; last row, the inner band edges
        (metres).
    keep : (≥ decided, n_beams) bool — out, the decisions in stream order.
    """
    k, m = ranges.shape
    seen = st[0]
    decided = st[1]
    use_pose = (flags & POSE) != 0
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
            per = par[2 + u]
            crow = codes[q]
            for j in range(m):
                if abs(row[j] * per - np.float64(crow[j])) > _CODE_TOLERANCE:
                    u = 0
                    break
            if u > 0:
                for j in range(m):
                    rc[j] = np.rint(row[j] * per)
        info = scan[slot]
        info[S_UNITS] = u
        info[S_T] = t[q]
        if use_pose and pose.shape[0] > 0:
            info[S_T + 1] = pose[q, 0]
            info[S_T + 2] = pose[q, 1]
            info[S_T + 3] = pose[q, 2]
        else:
            info[S_T + 1] = info[S_T + 2] = info[S_T + 3] = 0.0
        if s >= 1:  # scan s − 1 has its next scan
            _decide(ring, scan, s - 1, s >= 2, True, flags, par, table, dmin, keep[o])
            o += 1
            decided = s
    seen += k
    if (flags & FINAL) and decided < seen:
        s = seen - 1
        _decide(ring, scan, s, s >= 1, False, flags, par, table, dmin, keep[o])
        o += 1
        decided = seen
    st[0] = seen
    st[1] = decided
    return o


def compile_stream() -> float:
    """Compile (or load from the cache) the streaming push; returns the seconds it took."""
    start = time.perf_counter()
    m = 3
    ring, scan = np.zeros((2, RING, m)), np.zeros((RING, 5))
    st = np.zeros(2, np.int64)
    ranges = np.array([[1.0, np.nan, 2.0], [1.5, 1.0, 3.0]])
    codes = np.array([[100, 0, 200], [150, 100, 300]], np.uint16)
    keep = np.zeros((3, m), np.bool_)
    par = np.array([0.0, 0.04, 1.0, 100.0, 1000.0, 0.0, 0.0, 0.0])
    table = np.array([[0.01, 0.02], [1.0, 2.0], [10.0, 20.0], [4.0, np.inf]])
    t, pose = np.array([0.0, 0.1]), np.zeros((2, 6))
    daf_push(ring, scan, st, ranges, codes, 1, t, pose, FINAL | POSE, par, table, keep)
    return time.perf_counter() - start
