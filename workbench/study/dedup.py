"""Open3D's cloud filters on de-duplicated input, for a fair SOR / ROR baseline.

A static, quantised recording repeats the same point: a still beam returns the same range code
scan after scan, and the same code gives the same world point bit for bit. Open3D's
``remove_statistical_outlier`` computes each point's mean distance to its k nearest points and
keeps it only when that mean is **> 0** and below mean + std_ratio · std of the means; a point
with k exact copies has mean 0 and is **removed**, and the zeros still count in the number of
points the cloud's mean is divided by (not in its sum), which lowers the threshold for every
other point. On such data SOR removes good readings because they are good (repeatable).
`dedup_keep` runs the filter on the unique points and gives each reading the decision of its
point, so a duplicate counts once; `duplicate_fraction` measures how much of a cloud is copies.
ROR (a count of neighbours within a radius) is not fooled the same way, but de-duplication
changes its counts too, so it is offered for both.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from workbench.errors import InputError

__all__ = ["DEDUP_METHODS", "dedup_keep", "duplicate_fraction", "duplicates"]

#: the filters that can run on de-duplicated points
DEDUP_METHODS = ("sor", "ror")


def duplicates(points: np.ndarray) -> np.ndarray:
    """(m,) bool — points that have at least one bit-identical copy in `points` (m, 3)."""
    points = np.asarray(points, np.float64)
    if len(points) == 0:
        return np.zeros(0, bool)
    _, inverse, counts = np.unique(points, axis=0, return_inverse=True, return_counts=True)
    return counts[inverse.ravel()] > 1


def duplicate_fraction(block: Any, mount: Any, mask: np.ndarray | None = None) -> float:
    """The share of the readings (of `mask`, default every finite one) whose world point has an
    exact copy among the block's points."""
    from workbench.filters._cloud import world_points

    points, flat = world_points(block, mount)
    dup = np.zeros(block.ranges.size, bool)
    dup[flat] = duplicates(points)
    sel = np.isfinite(block.ranges).ravel() if mask is None else np.asarray(mask, bool).ravel()
    return float(dup[sel].mean()) if sel.any() else float("nan")


def dedup_keep(block: Any, method: str, params: Any, *, mount: Any) -> np.ndarray:
    """keep (n_scans, n_beams) — `method` ('sor' or 'ror', parameters `params` of its registry
    entry, ``window = 0``) decided on the block's unique world points; every reading takes the
    decision of its point."""
    from workbench.filters._cloud import scatter_keep, world_points

    if method not in DEDUP_METHODS:
        msg = f"dedup_keep: only {', '.join(DEDUP_METHODS)} run on de-duplicated points, not {method!r}"
        raise InputError(msg)
    if getattr(params, "window", 0):
        msg = "dedup_keep: window must be 0 (the whole cloud at once)"
        raise InputError(msg)
    points, flat = world_points(block, mount)
    if len(points) == 0:
        return np.zeros(block.ranges.shape, bool)
    unique, inverse = np.unique(points, axis=0, return_inverse=True)
    if method == "sor":
        from workbench.filters.sor import open3d_sor

        kept = open3d_sor(unique, nb_neighbors=params.nb_neighbors, std_ratio=params.std_ratio)
    else:
        from workbench.filters.ror import open3d_ror

        kept = open3d_ror(unique, nb_points=params.nb_points, radius=params.radius)
    return scatter_keep(block.ranges.shape, flat, kept[inverse.ravel()])
