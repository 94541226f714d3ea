"""Compiled (numba) bookkeeping of the live map path (`workbench.maps.compiled.TickMapper` fed
a scan or two per push): the ring-buffer writes that numpy does with temporaries and a Python
call per field, in one kernel call each.

===============  ==========================================================  ==============
kernel           the numpy oracle (`maps.compiled`)                          agreement
===============  ==========================================================  ==============
`record_scans`   `TickMapper._record_reference`: the kinematics rows          bit for bit
                 (t, pan, tilt, pose, tick) of the pushed scans
`store_scans`    `TickMapper._store_reference`: the filtered ranges, NaN      bit for bit
                 where not mapped (no echo, dropped, beyond range_max)
===============  ==========================================================  ==============

Compiled on first use and cached on disk (``cache=True``; `maps._kernels.compile_all` warms them);
oracle tests in tests/workbench/maps/test_live_kernels.py.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

__all__ = ["record_scans", "store_scans"]


@njit(cache=True, nogil=True)
def record_scans(kin, i, t, pan, tilt, pose, t_first, period, n_in) -> bool:
    """Write the kinematics of scans t[0 …] into rows i … of `kin` (`KIN_FIELDS`); pose : (k, 6)
    or (0, 6) (no pose: zeros). The tick is ⌊(t − t_first) / period⌋, or the scan's number
    (n_in + q) when period is 0. Returns True when a pitch or roll is not 0 (the caller checks
    eq. 6 on them)."""
    tilted = False
    has_pose = pose.shape[0] > 0
    for q in range(t.size):
        row = kin[i + q]
        tq = t[q]
        row[0] = tq
        row[1] = pan[q]
        row[2] = tilt[q]
        if has_pose:
            for c in range(6):
                row[3 + c] = pose[q, c]
            if pose[q, 4] != 0.0 or pose[q, 5] != 0.0:
                tilted = True
        else:
            for c in range(6):
                row[3 + c] = 0.0
        row[9] = math.floor((tq - t_first) / period) if period > 0 else float(n_in + q)
    return tilted


@njit(cache=True, nogil=True)
def store_scans(dst, a, ranges, keep, range_max) -> int:
    """Rows a … of `dst` = `ranges` where mapped, NaN elsewhere: a reading is mapped when it has
    an echo, `keep` (if not (0, 0)) is True and it is within `range_max` (inf: no limit).
    Returns the readings kept but beyond range_max (counted, not mapped)."""
    far = 0
    has_keep = keep.shape[0] > 0
    k, m = ranges.shape
    for q in range(k):
        out = dst[a + q]
        for j in range(m):
            r = ranges[q, j]
            if has_keep and not keep[q, j]:
                out[j] = np.nan
            elif r > range_max:  # NaN (no echo) is not beyond
                far += 1
                out[j] = np.nan
            else:
                out[j] = r  # NaN (no echo) stays NaN
    return far
