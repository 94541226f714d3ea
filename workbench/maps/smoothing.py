"""Eq. (11): Gaussian-weighted smoothing of the height map, and the gap filling built on it.

One derivation, two shapes: `smooth` on a dense map (scipy.ndimage, the reference) and
`fill_gaps_at` on the small neighbourhoods of single cells (the streaming update of eq. 12; the
same sums as matrix products, held to `smooth` by an oracle test). Pure numpy/scipy.
"""

from __future__ import annotations

import functools
from typing import Any, Literal

import numpy as np
from scipy import ndimage

from workbench.errors import InputError

__all__ = ["SmoothMode", "fill_gaps", "fill_gaps_at", "gaussian_kernel", "patch_size", "smooth"]

SmoothMode = Literal["normalised", "paper"]


def gaussian_kernel(radius: int = 1, k: float = 1.0) -> np.ndarray:
    """Eq. (11)'s weights w[i, j] = e^{−k(i² + j²)}, i, j ∈ −R … R (not normalised).

    Returns
    -------
    (2R+1, 2R+1) float64, centre weight 1.
    """
    if isinstance(radius, bool) or not isinstance(radius, int | np.integer) or radius < 1:
        msg = f"gaussian_kernel: radius must be an integer >= 1, got {radius!r}"
        raise InputError(msg)
    if not k > 0:
        msg = f"gaussian_kernel: k must be > 0 (smaller k = stronger smoothing), got {k!r}"
        raise InputError(msg)
    i = np.arange(-radius, radius + 1, dtype=np.float64)
    return np.exp(-k * (i[:, None] ** 2 + i[None, :] ** 2))


def smooth(
    height: np.ndarray,
    *,
    radius: int = 1,
    k: float = 1.0,
    mode: SmoothMode = "normalised",
    min_weight: float = 0.4,
) -> np.ndarray:
    """Eq. (11): Gaussian-weighted smoothing of a height map.

    ``mode="normalised"`` (default): a normalised convolution over the *known* cells,
    A'[m, n] = Σ w·A·K / Σ w·K with K = 1 where A is known. A known cell always gets a value; an
    unknown cell gets one (a filled scan gap) when the known weight in its window is at least
    `min_weight` of the whole kernel's weight, otherwise it stays NaN. With R = 1, k = 1 the
    kernel weighs 1, e^−1 (4×) and e^−2 (4×), Σ = 3.01: a gap cell between two known rows has
    0.42 of the weight and is filled at the default 0.4; a cell just outside a straight edge of the
    known area has 0.21 and stays unknown; so does everything farther out.

    ``mode="paper"``: eq. (11) literally, unknown cells (and cells beyond the array) counted as
    height 0 and the full kernel weight in the denominator. Every cell gets a value.

    Parameters
    ----------
    height : (n_x, n_y) float64 — metres (or quanta); NaN where unknown.
    radius : int — R (paper: 1). k : float — smoothing factor (paper: 1; smaller is stronger).
    mode : {'normalised', 'paper'}
    min_weight : float — fraction of the kernel weight that must be known to fill a gap.

    Returns
    -------
    (n_x, n_y) float64 — smoothed heights, same units; NaN where still unknown (normalised mode).
    """
    height = np.asarray(height, dtype=np.float64)
    if height.ndim != 2:
        msg = f"smooth: height must be a 2-D (n_x, n_y) array, got shape {height.shape}"
        raise InputError(msg)
    if not 0.0 <= min_weight <= 1.0:
        msg = f"smooth: min_weight must be in [0, 1], got {min_weight!r}"
        raise InputError(msg)
    w = gaussian_kernel(radius, k)
    known = np.isfinite(height)
    values = np.where(known, height, 0.0)
    num = ndimage.correlate(values, w, mode="constant", cval=0.0)
    if mode == "paper":
        return num / w.sum()
    if mode != "normalised":
        msg = f"smooth: mode must be 'normalised' or 'paper', got {mode!r}"
        raise InputError(msg)
    den = ndimage.correlate(known.astype(np.float64), w, mode="constant", cval=0.0)
    ok = known | (den >= min_weight * w.sum())
    out = np.full(height.shape, np.nan)
    np.divide(num, den, out=out, where=ok & (den > 0))
    return out


def fill_gaps(height: np.ndarray, smoothed: np.ndarray) -> np.ndarray:
    """Known cells keep their own height; unknown cells take the smoothed one (if any).

    This is the surface terrain analysis looks at by default: gaps are filled, edges are not
    blurred (a 5 cm step smoothed by eq. 11 shows only a 2.9 cm 3×3 step).
    """
    return np.where(np.isfinite(height), height, smoothed)


def patch_size(radius: int) -> int:
    """P = 2·radius + 3: the side of the raw neighbourhood a cell's eq. (12) needs after eq. (11)
    (the 3×3 of eq. 12, each of its cells with its smoothing window)."""
    return 2 * radius + 3


def _inner_positions(radius: int) -> np.ndarray:
    """The central 3×3 of a (P, P) patch as flat positions, row-major, the centre at index 4."""
    size = patch_size(radius)
    return ((np.arange(3)[:, None] + radius) * size + np.arange(3)[None, :] + radius).ravel()


def fill_gaps_at(
    patches: np.ndarray, *, radius: int = 1, k: float = 1.0, min_weight: float = 0.4
) -> np.ndarray:
    """`fill_gaps(A, smooth(A))` (eq. 11, normalised) at the central 3×3 of each patch only.

    Parameters
    ----------
    patches : (u, P, P) float64 — raw heights (m, NaN unknown), P = 2·radius + 3: a cell's 3×3
        and the smoothing window of each of its nine cells.
    radius, k, min_weight : eq. (11), as for `smooth`.

    Returns
    -------
    (u, 9) float64 — the central 3×3 of each patch, row-major (the centre at index 4): known
    cells keep their height, unknown ones take the normalised smoothing where the known weight
    is at least `min_weight` of the kernel's, else NaN. The numbers of `smooth` on each patch up
    to the rounding of the sums (oracle test: within 1e-15 m, the same NaN pattern).
    """
    patches = np.asarray(patches, dtype=np.float64)
    r = radius
    size = patch_size(r)
    if patches.ndim != 3 or patches.shape[1:] != (size, size):
        msg = (
            f"fill_gaps_at: patches must be (u, {size}, {size}) for radius {r}, got {patches.shape}"
        )
        raise InputError(msg)
    u = patches.shape[0]
    flat = patches.reshape(u, size * size)
    inner = flat[:, _inner_positions(r)]
    holes = np.isnan(inner)
    if not holes.any():
        return inner
    # eq. (11) normalised over the known cells at the holes of the 3×3, in blocks of patches
    # (cache-sized): the weighted sum of the known heights around each of the 9 cells as one
    # matrix product; the known weight tap by tap as first written, or (R = 1) looked up from
    # the known pattern (9 bits, an exact matrix product)
    ops = _fill_operators(r, float(k), size)
    least = min_weight * ops["total"]
    for s in range(0, u, _FILL_BLOCK):
        part = flat[s : s + _FILL_BLOCK]
        known = ~np.isnan(part)
        num = _matmul_one_thread(np.where(known, part, 0.0), ops["weights"])
        if "bits" in ops:
            pattern = _matmul_one_thread(known.astype(np.float64), ops["bits"])
            den = ops["pattern_weight"][pattern.astype(np.intp)]
        else:
            den = np.zeros(num.shape)
            for cols, weight in zip(ops["columns"], ops["w"].tolist(), strict=True):
                den += known[:, cols] * weight
        fill = np.full(num.shape, np.nan)
        np.divide(num, den, out=fill, where=(den >= least) & (den > 0))
        block = inner[s : s + _FILL_BLOCK]
        np.copyto(block, fill, where=holes[s : s + _FILL_BLOCK])
    return inner


#: multiply-adds per matrix product below which OpenBLAS stays on one thread (its GEMM
#: threshold is 65,536 × 4): a second thread costs a scheduler wake-up per call on a busy machine,
#: far more than these skinny products take
_ONE_THREAD_MACS = 200_000


#: patches per block of `fill_gaps_at`'s gap filling (its temporaries stay in cache)
_FILL_BLOCK = 4096


def _matmul_one_thread(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a @ b for a tall (n, k) `a` and a small (k, m) `b`, in row blocks small enough for BLAS
    to run each on the calling thread (the same numbers: every row is its own dot products)."""
    out = np.empty((a.shape[0], b.shape[1]))
    step = max(16, _ONE_THREAD_MACS // max(1, b.shape[0] * b.shape[1]))
    for s in range(0, a.shape[0], step):
        np.matmul(a[s : s + step], b, out=out[s : s + step])
    return out


#: known patterns up to this many taps get their weight from a table (R = 1: 9 taps, 512 rows)
_PATTERN_TAPS = 9


@functools.lru_cache(maxsize=16)
def _fill_operators(radius: int, k: float, size: int) -> dict[str, Any]:
    """For `fill_gaps_at`'s gap filling on flat (size²) patches: `weights` (size², 9), eq. (11)'s
    weights around each cell of the central 3×3; `total`, the kernel's weight; `columns` (taps, 9),
    the flat patch position of every tap around each of the 9 cells, and `w` the tap weights; for
    small kernels `bits` (size², 9), tap bit 2^tap at each position, and `pattern_weight`, the
    weight of every known pattern summed tap by tap."""
    kernel = gaussian_kernel(radius, k)
    w = kernel.ravel()
    span = np.arange(2 * radius + 1) - radius
    taps = (span[:, None] * size + span[None, :]).ravel()
    pos = _inner_positions(radius)
    weights = np.zeros((size * size, 9))
    for q, centre in enumerate(pos.tolist()):
        weights[centre + taps, q] = w
    out: dict[str, Any] = {
        "weights": weights,
        "total": w.sum(),
        "columns": pos[None, :] + taps[:, None],
        "w": w,
    }
    if taps.size <= _PATTERN_TAPS:
        bits = np.zeros((size * size, 9))
        for q, centre in enumerate(pos.tolist()):
            bits[centre + taps, q] = 2.0 ** np.arange(taps.size)
        patterns = np.arange(1 << taps.size)
        pattern_weight = np.zeros(patterns.size)
        for tap, weight in enumerate(w.tolist()):
            pattern_weight += ((patterns >> tap) & 1) * weight
        out["bits"], out["pattern_weight"] = bits, pattern_weight
    for array in out.values():
        if isinstance(array, np.ndarray):
            array.setflags(write=False)
    return out
