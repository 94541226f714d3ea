"""Readings ⇄ world points for the filters that work on the cloud (cas, sor, ror)."""

from __future__ import annotations

import numpy as np

from workbench.geometry import Mount, scan_to_world
from workbench.scan import ScanBlock

__all__ = ["scatter_keep", "world_points"]


def world_points(block: ScanBlock, mount: Mount) -> tuple[np.ndarray, np.ndarray]:
    """The finite readings of `block` as world points (eq. 1–6, deskewed per beam).

    Returns
    -------
    points : (m, 3) float64 — metres, world frame.
    flat : (m,) int64 — each point's index into ``block.ranges.ravel()``.
    """
    finite = np.isfinite(block.ranges).ravel()
    flat = np.flatnonzero(finite)
    if flat.size == 0:
        return np.zeros((0, 3)), flat
    points = scan_to_world(block, mount).reshape(-1, 3)[flat]
    return points, flat


def scatter_keep(shape: tuple[int, int], flat: np.ndarray, kept: np.ndarray) -> np.ndarray:
    """(n_scans, n_beams) bool — True at the readings ``flat[kept]`` (kept: bool or indices)."""
    keep = np.zeros(shape[0] * shape[1], dtype=bool)
    keep[flat[kept]] = True
    return keep.reshape(shape)
