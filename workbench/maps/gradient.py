"""Eq. (12): ``g[m][n] = max |A[m][n] − A[m+i][n+j]|``, i, j ∈ {−1, 0, 1} — the largest 3×3 height
step — and the obstacle test g > threshold that eq. (13) counts.

Two modes (DESIGN §5): ``metric`` (default) takes g on metric heights, gaps filled by eq. (11),
against 0.04 m, so a 5 cm step is an obstacle and a 3 cm one is not; ``paper`` takes g on the
quantised heights (unknown = 0) against 2 quanta. `gradient` works on a dense map (the
reference), `gradient_at` on the neighbourhoods of single cells (the streaming update; an oracle
test holds the two together). Pure numpy/scipy.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from scipy import ndimage

from workbench.errors import InputError
from workbench.maps.heightmap import quantise
from workbench.maps.smoothing import _inner_positions, fill_gaps_at, patch_size

__all__ = ["TerrainMode", "gradient", "gradient_at", "is_obstacle"]

TerrainMode = Literal["metric", "paper"]


def _check_mode(mode: str) -> None:
    if mode not in ("metric", "paper"):
        msg = f"terrain: mode must be 'metric' or 'paper', got {mode!r}"
        raise InputError(msg)


def gradient(
    height: np.ndarray, *, mode: TerrainMode = "metric", quantum: float = 0.02
) -> np.ndarray:
    """Eq. (12): g[m, n] = max |A[m, n] − A[m+i, n+j]|, i, j ∈ {−1, 0, 1}.

    Parameters
    ----------
    height : (n_x, n_y) float64 — metres; NaN where unknown.
    mode : {'metric', 'paper'}
        ``metric``: on the metric heights; unknown neighbours (and those beyond the array) are
        ignored. ``paper``: on the quantised heights A = ⌊z/quantum⌋ with unknown = 0, as the
        paper assumes for occlusions and scan gaps; the result is g in quanta × quantum.
    quantum : float — metres (paper: 0.02).

    Returns
    -------
    (n_x, n_y) float64 — the largest 3×3 step in metres; NaN where `height` is unknown.
    """
    _check_mode(mode)
    height = np.asarray(height, dtype=np.float64)
    if height.ndim != 2:
        msg = f"gradient: height must be a 2-D (n_x, n_y) array, got shape {height.shape}"
        raise InputError(msg)
    unknown = np.isnan(height)
    if mode == "paper":
        a = np.nan_to_num(quantise(height, quantum), nan=0.0)
        hi = ndimage.maximum_filter(a, size=3, mode="constant", cval=0.0)
        lo = ndimage.minimum_filter(a, size=3, mode="constant", cval=0.0)
        g = np.maximum(hi - a, a - lo) * quantum
    else:
        hi = ndimage.maximum_filter(
            np.where(unknown, -np.inf, height), size=3, mode="constant", cval=-np.inf
        )
        lo = ndimage.minimum_filter(
            np.where(unknown, np.inf, height), size=3, mode="constant", cval=np.inf
        )
        with np.errstate(invalid="ignore"):
            g = np.maximum(hi - height, height - lo)
    g[unknown] = np.nan
    return g


def is_obstacle(
    g: np.ndarray, threshold: float = 0.04, *, mode: TerrainMode = "metric", quantum: float = 0.02
) -> np.ndarray:
    """g > threshold (eq. 13's test); in ``paper`` mode compared in whole quanta (g > 2).

    NaN (unknown) is never an obstacle.
    """
    _check_mode(mode)
    g = np.asarray(g, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        if mode == "paper":
            return np.rint(g / quantum) > threshold / quantum + 1e-9
        return g > threshold


def gradient_at(
    patches: np.ndarray,
    *,
    mode: TerrainMode = "metric",
    quantum: float = 0.02,
    radius: int = 1,
    k: float = 1.0,
    min_weight: float = 0.4,
) -> np.ndarray:
    """Eq. (12) at single cells from their raw neighbourhoods (the streaming update).

    The same numbers as `gradient` on the gap-filled map (``metric``: `fill_gaps` of the
    normalised smoothing of eq. 11) or on the quantised map (``paper``), for the centre cells only.

    Parameters
    ----------
    patches : (u, P, P) float64 — raw heights (m, NaN unknown) around each cell, P = 2·radius + 3
        (the 3×3 of eq. 12 plus the smoothing radius), the cell in the middle.

    Returns
    -------
    (u,) float64 — g in metres; NaN where the centre cell is unknown.
    """
    _check_mode(mode)
    patches = np.asarray(patches, dtype=np.float64)
    r = radius
    size = patch_size(r)
    if patches.ndim != 3 or patches.shape[1:] != (size, size):
        msg = (
            f"gradient_at: patches must be (u, {size}, {size}) for radius {r}, got {patches.shape}"
        )
        raise InputError(msg)
    centre = patches[:, r + 1, r + 1][:, None]
    if mode == "paper":
        inner = patches.reshape(patches.shape[0], size * size)[:, _inner_positions(r)]
        a = np.nan_to_num(quantise(inner, quantum), nan=0.0)
        g = np.abs(a - a[:, 4:5]).max(axis=1) * quantum
    else:
        inner = fill_gaps_at(patches, radius=r, k=k, min_weight=min_weight)
        with np.errstate(invalid="ignore"):
            g = np.fmax.reduce(np.abs(inner - centre), axis=1)
    g[np.isnan(centre[:, 0])] = np.nan
    return g
