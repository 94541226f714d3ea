"""Obstacle segmentation: connected obstacle cells of the eq. (13) memory → obstacles with id,
cells, bounding box, footprint area, heights and hits (scipy.ndimage.label). Pure numpy/scipy.

Each obstacle has a `kind`: ``boundary`` (walls and the edge of what was seen: a component within
`edge_band` metres of the edge of the mapped area, or longer than `wall_length` metres) or
``object`` (everything a planner has to drive around inside the map). The list is in planner
order, ids 1 … k: objects first, then boundary pieces; within each, nearest to `reference`
(the robot or its route) first when one is given, else the largest footprint first (what blocks
most of the map first) — ties by height, then raster order, so the order is deterministic.

Components smaller than `min_cells` are dropped (the function keeps every cell by default; the
map pipeline's default, ``[obstacles] min_cells = 4``, is measured on the demo maps: see
``configs/maps/default.toml``).
"""

from __future__ import annotations

from typing import Any, Literal

import numpy as np
from scipy import ndimage

from workbench.errors import InputError

__all__ = ["KINDS", "segment_obstacles"]

#: obstacle kinds, in list order
KINDS = ("object", "boundary")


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
    reference: np.ndarray | tuple[float, float] | None = None,
    edge_band: float = 0.15,
    wall_length: float = 3.0,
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
    reference : (2,) or (k, 2) world x, y (m), optional — the robot's position or its route;
        objects are then listed nearest first and get ``distance_m`` (to the nearest cell edge).
    edge_band : m — a component with a cell this close to the edge of the mapped area (the
        bounding box of the known cells, memory ≥ 0) is ``boundary``.
    wall_length : m — a component whose bounding box is at least this long is ``boundary``
        wherever it is (a wall inside the map).

    Returns
    -------
    list of JSON-serialisable dicts in planner order (module docstring), ids 1 … k: ``id``,
    ``kind`` (``object`` | ``boundary``), ``cells``, ``area_m2``,
    ``bbox`` (world ``[x_min, y_min, x_max, y_max]`` in metres), ``cell_bbox`` (array indices
    ``[m0, m1, n0, n1]``, half-open), ``centroid`` (world x, y), ``max_height`` and
    ``min_height`` (m, None if unknown), ``memory`` (the largest value), ``hits`` and
    ``max_step`` (m) when those layers are given.
    """
    memory = np.asarray(memory)
    heights = np.asarray(heights, dtype=np.float64)
    if memory.ndim != 2 or heights.shape != memory.shape:
        msg = f"segment_obstacles: memory {memory.shape} and heights {heights.shape} must be the same 2-D shape"
        raise InputError(msg)
    if connectivity not in (4, 8):
        msg = f"segment_obstacles: connectivity must be 4 or 8, got {connectivity!r}"
        raise InputError(msg)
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
    known_m, known_n = np.nonzero(memory >= 0)
    if known_m.size:
        km0, km1, kn0, kn1 = known_m.min(), known_m.max() + 1, known_n.min(), known_n.max() + 1
    else:
        km0, km1, kn0, kn1 = 0, memory.shape[0], 0, memory.shape[1]
    band = max(int(np.ceil(edge_band / cell - 1e-9)), 0)
    wall_cells = wall_length / cell
    ref = None if reference is None else np.asarray(reference, np.float64).reshape(-1, 2)
    out: list[dict[str, Any]] = []
    keys: list[tuple] = []
    for i, slc in enumerate(ndimage.find_objects(labels)):
        if slc is None or n_cells[i] < min_cells:
            continue
        sm, sn = slc
        at_edge = (
            sm.start - km0 < band
            or km1 - sm.stop < band
            or sn.start - kn0 < band
            or kn1 - sn.stop < band
        )
        long = max(sm.stop - sm.start, sn.stop - sn.start) >= wall_cells
        kind = "boundary" if at_edge or long else "object"
        ob: dict[str, Any] = {
            "id": 0,
            "kind": kind,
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
        distance = 0.0
        if ref is not None:
            distance = _distance(labels[slc] == i + 1, sm.start, sn.start, x0, y0, cell, ref)
            ob["distance_m"] = distance
        height = ob["max_height"] if ob["max_height"] is not None else -np.inf
        size = distance if ref is not None else -float(n_cells[i])
        keys.append((KINDS.index(kind), size, -height, len(out)))
        out.append(ob)
    ordered = [out[k[-1]] for k in sorted(keys)]
    for new_id, ob in enumerate(ordered, start=1):
        ob["id"] = new_id
    return ordered


def _distance(
    mask: np.ndarray, m0: int, n0: int, x0: float, y0: float, cell: float, ref: np.ndarray
) -> float:
    """Distance (m) from the nearest reference point to the nearest cell of `mask` (0 inside)."""
    mm, nn = np.nonzero(mask)
    lo_x, lo_y = x0 + (mm + m0) * cell, y0 + (nn + n0) * cell
    best = np.inf
    step = max(1, 2_000_000 // max(mm.size, 1))  # bounded (points × cells) blocks of a route
    for k in range(0, ref.shape[0], step):
        px, py = ref[k : k + step, :1], ref[k : k + step, 1:]
        dx = np.maximum(np.maximum(lo_x - px, px - (lo_x + cell)), 0.0)
        dy = np.maximum(np.maximum(lo_y - py, py - (lo_y + cell)), 0.0)
        best = min(best, float(np.sqrt(dx * dx + dy * dy).min()))
    return best
