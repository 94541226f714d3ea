"""Readings ⇄ world points for the filters that work on the cloud (cas, sor, ror), and the one
way the Open3D baselines (sor, ror) decide: world points → Open3D's kept indices → readings."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from workbench.geometry import Mount, scan_to_world
from workbench.scan import ScanBlock

__all__ = ["decide_on_cloud", "open3d_kept", "scatter_keep", "world_points"]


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


def decide_on_cloud(
    block: ScanBlock, mount: Mount, kept_of: Callable[[np.ndarray], np.ndarray]
) -> np.ndarray:
    """(n_scans, n_beams) bool — `kept_of` (points (m, 3) -> (m,) bool) decided on the block's
    finite world points, mapped back to its readings (NaN: not kept)."""
    points, flat = world_points(block, mount)
    return scatter_keep(block.ranges.shape, flat, kept_of(points))


def open3d_kept(points: np.ndarray, remove: str, **params: Any) -> np.ndarray:
    """(m,) bool — the points (m, 3) an Open3D outlier removal keeps: `remove` names the
    `PointCloud` method (``remove_statistical_outlier``, ``remove_radius_outlier``), `params`
    its arguments. Open3D is imported (through the one adapter) only when this runs."""
    from workbench.io.o3d import to_pointcloud

    points = np.ascontiguousarray(points, dtype=np.float64)
    kept = np.zeros(len(points), dtype=bool)
    if len(points) == 0:
        return kept
    _, index = getattr(to_pointcloud(points), remove)(**params)
    kept[np.asarray(index, dtype=np.int64)] = True
    return kept
