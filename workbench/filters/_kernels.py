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

Compiled on first use and cached on disk (``cache=True``); `compile_all` compiles them up front
(the benchmark reports its time). ``WORKBENCH_FILTERS_KERNELS=0`` in the environment makes the
DAF take the numpy reference path (`enabled`).
"""

from __future__ import annotations

import os
import time

import numpy as np
from numba import njit

__all__ = ["ENV", "compile_all", "daf_keep", "enabled", "neighbour_dmin"]

#: the environment variable; 0, false, no or off select the numpy reference path
ENV = "WORKBENCH_FILTERS_KERNELS"


def enabled() -> bool:
    """True unless ``WORKBENCH_FILTERS_KERNELS`` is ``0`` (or ``false``/``no``/``off``)."""
    return os.environ.get(ENV, "1").strip().lower() not in ("0", "false", "no", "off")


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
    """Compile (or load from the cache) every kernel; returns the seconds it took."""
    start = time.perf_counter()
    r = np.array([[1.0, np.nan, 2.0], [1.5, 1.0, 3.0]])
    for eight in (False, True):
        neighbour_dmin(r, eight)
        daf_keep(r, np.zeros(2), 0.5, eight)
    return time.perf_counter() - start
