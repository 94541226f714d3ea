"""Obstacle segmentation: connected obstacle cells of the eq. (13) memory → obstacles with id,
cells, bounding box, footprint area, heights and hits (scipy.ndimage.label). Pure numpy/scipy.
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from scipy import ndimage

__all__ = ["segment_obstacles"]


def segment_obstacles(
    memory: np.ndarray,
    heights: np.ndarray,
    *,
    origin: tuple[float, float] | np.ndarray = (0.0, 0.0),
    cell: float = 0.03,
    hits: np.ndarray | None = None,
    gradient: np.ndarray | None = None,
    min_memory: int = 1,
    min_cells: int = 1,
    connectivity: Literal[4, 8] = 8,
) -> list[dict[str, Any]]:
    """Connected obstacle cells (memory ≥ `min_memory`) as obstacles (scipy.ndimage.label).

    Parameters
    ----------
    memory : (n_x, n_y) int — eq. (13) values (−1 unknown, 0 free, ≥ 1 obstacle).
    heights : (n_x, n_y) float64 — metres, NaN unknown (for each obstacle's height).
    origin : world (x, y) of the corner of cell [0, 0]; cell : cell size in metres.
    hits, gradient : optional (n_x, n_y) layers summed / maximised per obstacle.
    min_memory : int — memory value that makes a cell an obstacle cell.
    min_cells : int — smaller components are dropped.
    connectivity : {4, 8} — which neighbours join cells into one obstacle.

    Returns
    -------
    list of JSON-serialisable dicts in raster order, ids 1 … k: ``id``, ``cells``, ``area_m2``,
    ``bbox`` (world ``[x_min, y_min, x_max, y_max]`` in metres), ``cell_bbox`` (array indices
    ``[m0, m1, n0, n1]``, half-open), ``centroid`` (world x, y), ``max_height`` and
    ``min_height`` (m, None if unknown), ``memory`` (the largest value), ``hits`` and
    ``max_step`` (m) when those layers are given.
    """
    memory = np.asarray(memory)
    heights = np.asarray(heights, dtype=np.float64)
    if memory.ndim != 2 or heights.shape != memory.shape:
        msg = f"segment_obstacles: memory {memory.shape} and heights {heights.shape} must be the same 2-D shape"
        raise ValueError(msg)
    if connectivity not in (4, 8):
        msg = f"segment_obstacles: connectivity must be 4 or 8, got {connectivity!r}"
        raise ValueError(msg)
    structure = ndimage.generate_binary_structure(2, 1 if connectivity == 4 else 2)
    labels, count = ndimage.label(memory >= min_memory, structure=structure)
    if count == 0:
        return []
    x0, y0 = float(origin[0]), float(origin[1])
    flat = labels.ravel()
    sel = flat > 0
    lab = flat[sel] - 1
    n_cells = np.bincount(lab, minlength=count)
    h = heights.ravel()[sel]
    finite = np.isfinite(h)
    h_max = np.full(count, -np.inf)
    h_min = np.full(count, np.inf)
    np.maximum.at(h_max, lab[finite], h[finite])
    np.minimum.at(h_min, lab[finite], h[finite])
    mem_max = np.full(count, -128, np.int64)
    np.maximum.at(mem_max, lab, memory.ravel()[sel].astype(np.int64))
    mm, nn = np.nonzero(labels)
    order_lab = labels[mm, nn] - 1
    cx = np.bincount(order_lab, weights=mm + 0.5, minlength=count) / n_cells
    cy = np.bincount(order_lab, weights=nn + 0.5, minlength=count) / n_cells
    hit_sum = None
    if hits is not None:
        hit_sum = np.bincount(lab, weights=np.asarray(hits).ravel()[sel], minlength=count)
    step_max = None
    if gradient is not None:
        g = np.asarray(gradient, dtype=np.float64).ravel()[sel]
        step_max = np.full(count, -np.inf)
        ok = np.isfinite(g)
        np.maximum.at(step_max, lab[ok], g[ok])
    out: list[dict[str, Any]] = []
    for i, slc in enumerate(ndimage.find_objects(labels)):
        if slc is None or n_cells[i] < min_cells:
            continue
        sm, sn = slc
        ob: dict[str, Any] = {
            "id": len(out) + 1,
            "cells": int(n_cells[i]),
            "area_m2": float(n_cells[i] * cell * cell),
            "bbox": [
                x0 + sm.start * cell,
                y0 + sn.start * cell,
                x0 + sm.stop * cell,
                y0 + sn.stop * cell,
            ],
            "cell_bbox": [int(sm.start), int(sm.stop), int(sn.start), int(sn.stop)],
            "centroid": [x0 + float(cx[i]) * cell, y0 + float(cy[i]) * cell],
            "max_height": float(h_max[i]) if np.isfinite(h_max[i]) else None,
            "min_height": float(h_min[i]) if np.isfinite(h_min[i]) else None,
            "memory": int(mem_max[i]),
        }
        if hit_sum is not None:
            ob["hits"] = int(hit_sum[i])
        if step_max is not None:
            ob["max_step"] = float(step_max[i]) if np.isfinite(step_max[i]) else None
        out.append(ob)
    return out
