"""The geometry kernel of the compiled map path: world points of a run of scans, each reading at
its own beam time (eq. 1–6 with per-beam deskew).

`deskew_points` is the fast form of the numpy oracle `maps.deskew.deskewed_points` (points within
1e-12 m: numba's libm and numpy's SIMD loops may differ in the last bit): pan, tilt and pose
interpolated per beam between scan i and i + 1, the trigonometry once per scan where pan, tilt
and heading are constant in a scan. Its parameters arrive as one typed record, `DeskewParams`.
Compiled on first use and cached on disk (``cache=True``); oracle tests in
tests/workbench/maps/test_kernels.py.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numba import njit

__all__ = ["KIN_FIELDS", "DeskewParams", "deskew_points"]

#: the per-scan kinematics row of the compiled path's ring buffer: (C, 10) float64
KIN_FIELDS = ("t", "pan", "tilt", "x", "y", "z", "heading", "pitch", "roll", "tick")


class DeskewParams(NamedTuple):
    """The parameters of `deskew_points`: deskew per beam (False: each scan at its own pose, beam
    times 0 or none), and the mount's d0, d1, d2 (m, eq. 2–3)."""

    deskew: bool
    d0: float
    d1: float
    d2: float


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
def deskew_points(ranges, kin, a, b, n_rows, cos_l, sin_l, beam_time, order, params, out, row_ptr):
    """World points of the finite readings of scans [a, b), each at its own beam time.

    The fast form of the numpy oracle `maps.deskew.deskewed_points` (eq. 1–6): pan, tilt and
    pose interpolated per beam between scan i and i + 1 (i − 1 and i for the last row of the
    buffer, held for a lone scan), but the sines and cosines taken once per scan when pan and tilt (and heading, pitch,
    roll) are equal in both scans, per beam otherwise.

    Parameters
    ----------
    ranges : (C, n_beams) float64 — metres; NaN = not mapped (no echo, filtered, beyond range).
    kin : (C, 10) float64 — per scan `KIN_FIELDS` (s, rad, m, rad).
    a, b : rows to map. n_rows : rows with kinematics (a scan's successor must be below it).
    cos_l, sin_l : (n_beams,) — of the beam angles. beam_time : (n_beams,) s.
    order : (n_beams,) int64 — beams by beam time (stable), the order of the output.
    params : DeskewParams.
    out : (≥ k, 4) float64 — written: x, y, z (m, world), t (s) per reading, scan by scan,
        each scan's readings in time order. row_ptr : (≥ b − a + 1,) int64 — written: the
        first output row of each scan.

    Returns
    -------
    int — k, the number of points written.
    """
    deskew, d0, d1, d2 = params.deskew, params.d0, params.d1, params.d2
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
