"""The planner check: would a robot planning on our exported map drive into the objects?

The map is what Nav2 reads back from the exported ``.yaml``/``.pgm`` (map_server's trinary
rule: `workbench.io.nav2.read_nav2` gives the occupancy grid, 100 occupied / 0 free / −1
unknown); the robot is a disc. As Nav2's costmap does, every occupied cell is inflated by the
robot radius (a cell whose centre lies within `robot_radius` of an occupied cell's centre is in
collision); only free cells outside the inflation are passable — unknown cells are not (Nav2's
``allow_unknown: false``); the robot reaches every passable cell 8-connected to its start.

Per static object of the truth, on the map's grid:

- an obstacle (flagged ``obstacle``, or with a true step such as a ramp's far face; at least
  `min_height` high or deep) is ``reachable`` when the
  robot's centre can reach one of its true step cells (eq. 12 on the true heights above
  `threshold`, on or next to its footprint: where its body would hit the box or drop into the
  ditch; for a box the step ring has to be crossed to reach its top), else ``blocked``;
- an object below `threshold` (a bump the robot drives over) is ``passable`` when at least
  `passable_fraction` of its footprint cells are reachable, else ``not passable``.

Pure numpy and scipy.ndimage; the grid is (n_x, n_y), axis 0 = world x (the map's layout).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from workbench.errors import InputError

__all__ = ["ROBOT_RADIUS", "passable_cells", "planner_metrics", "reachable_cells"]

#: m — a small robot's radius (the issue's planner check)
ROBOT_RADIUS = 0.15
_EIGHT = np.ones((3, 3), bool)


def passable_cells(
    occupancy: np.ndarray, *, resolution: float, robot_radius: float = ROBOT_RADIUS
) -> np.ndarray:
    """Free cells (0 ≤ occupancy < 100) farther than `robot_radius` from every occupied cell
    (occupancy ≥ 100), cell centre to cell centre. (n_x, n_y) bool."""
    from scipy import ndimage

    occ = np.asarray(occupancy)
    occupied = occ >= 100
    free = (occ >= 0) & ~occupied
    if not occupied.any():
        return free
    distance = ndimage.distance_transform_edt(~occupied, sampling=float(resolution))
    return free & (distance > float(robot_radius) + 1e-9)


def _seed(passable: np.ndarray, start: np.ndarray, origin: np.ndarray, res: float):
    """The start cell: the first point of `start` (a point or a route) on a passable cell, else
    the passable cell nearest the first point. None when nothing is passable."""
    from scipy import ndimage

    if not passable.any():
        return None
    cells = np.floor((start - origin[None, :]) / res).astype(np.int64)
    shape = np.array(passable.shape)
    inside = np.all((cells >= 0) & (cells < shape[None, :]), axis=1)
    for m, n in cells[inside]:
        if passable[m, n]:
            return int(m), int(n)
    _, (im, in_) = ndimage.distance_transform_edt(~passable, return_indices=True)
    m, n = np.clip(cells[0], 0, shape - 1)
    return int(im[m, n]), int(in_[m, n])


def reachable_cells(
    occupancy: np.ndarray,
    *,
    origin: np.ndarray | tuple[float, float],
    resolution: float,
    start: np.ndarray | tuple[float, float],
    robot_radius: float = ROBOT_RADIUS,
) -> tuple[np.ndarray, tuple[int, int] | None]:
    """The cells the robot's centre reaches from `start` ((2,) world x, y or a (k, 2) route: the
    first route point on a passable cell, else the passable cell nearest the first point) and
    the start cell (None: nothing is passable). (n_x, n_y) bool."""
    from scipy import ndimage

    passable = passable_cells(occupancy, resolution=resolution, robot_radius=robot_radius)
    start_xy = np.asarray(start, np.float64).reshape(-1, 2)
    seed = _seed(passable, start_xy, np.asarray(origin, np.float64), float(resolution))
    if seed is None:
        return np.zeros(passable.shape, bool), None
    labels, _ = ndimage.label(passable, structure=_EIGHT)
    return labels == labels[seed], seed


def planner_metrics(
    occupancy: np.ndarray,
    truth: Any,
    *,
    origin: np.ndarray | tuple[float, float],
    resolution: float,
    start: np.ndarray | tuple[float, float],
    robot_radius: float = ROBOT_RADIUS,
    threshold: float = 0.04,
    min_height: float = 0.05,
    passable_fraction: float = 0.5,
) -> dict[str, Any]:
    """The planner check of the module docstring.

    Parameters
    ----------
    occupancy : (n_x, n_y) int — map_server's occupancy of the exported map (`read_nav2`).
    truth : `workbench.metrics.MapTruth` on the same grid (heights, object_ids, objects).
    origin, resolution : the map's lower-left corner (world x, y) and cell size (m).
    start : (2,) or (k, 2) world x, y — the robot's start or its route.
    robot_radius : m — the inflation radius (0.15 m default).
    threshold : m — true steps are eq. (12) on the true heights above it; objects lower than it
        are bumps that must stay passable.
    min_height : m — obstacles at least this high (or deep) must be blocked.

    Returns
    -------
    dict — ``robot_radius``, ``start_cell`` ([m, n] or None), ``start_offset_m`` (from the first
    start point to the start cell's centre), ``reachable_cells``; ``objects`` (per static
    object: name, kind, height, ``verdict`` — ``blocked`` / ``reachable`` for the obstacles,
    ``passable`` / ``not passable`` for the bumps, None between —, ``reachable_steps`` and
    ``reachable_fraction`` of its footprint); ``planner_counted``, ``planner_blocked``,
    ``planner_reachable`` (names), ``planner_low``, ``planner_passable``; ``planner_safe``
    (every counted obstacle blocked).

    Examples
    --------
    >>> import numpy as np
    >>> from workbench.metrics import MapTruth
    >>> heights = np.zeros((40, 40)); heights[15:25, 15:25] = 0.2   # a 30 cm box, 20 cm high
    >>> ids = np.zeros((40, 40), np.int32); ids[15:25, 15:25] = 1
    >>> box = {"id": 1, "name": "box", "kind": "box", "height": 0.2, "obstacle": True}
    >>> truth = MapTruth(heights, (ids > 0).astype(np.int8), ids, (box,))
    >>> occ = np.zeros((40, 40), np.int8); occ[14:26, 14:26] = 100   # its footprint, occupied
    >>> planner_metrics(occ, truth, origin=(0, 0), resolution=0.03, start=(0.1, 0.1))["planner_safe"]
    True
    >>> occ[20:25, 20:25] = 0; occ[14:20, 14:20] = 0   # an outline of two sides, the rest free
    >>> planner_metrics(occ, truth, origin=(0, 0), resolution=0.03, start=(0.1, 0.1))["planner_reachable"]
    ['box']
    """
    from scipy import ndimage

    from workbench.maps.gradient import gradient

    occupancy = np.asarray(occupancy)
    heights = np.asarray(truth.heights, np.float64)
    if occupancy.ndim != 2 or heights.shape != occupancy.shape:
        msg = (
            f"planner_metrics: occupancy {occupancy.shape} and the truth {heights.shape} must be "
            "the same 2-D grid"
        )
        raise InputError(msg)
    reach, seed = reachable_cells(
        occupancy, origin=origin, resolution=resolution, start=start, robot_radius=robot_radius
    )
    inside = np.isfinite(heights)
    true_step = inside & (gradient(np.where(inside, heights, np.nan)) > threshold)
    first = np.asarray(start, np.float64).reshape(-1, 2)[0]
    offset = math.nan
    if seed is not None:
        centre = np.asarray(origin, np.float64) + (np.array(seed) + 0.5) * float(resolution)
        offset = float(np.hypot(*(centre - first)))
    records = []
    for ob in truth.objects:
        if ob.get("moving"):
            continue
        footprint = np.asarray(truth.object_ids) == ob["id"]
        if not footprint.any():
            continue
        height = float(ob["height"])
        steps = ndimage.binary_dilation(footprint, _EIGHT) & true_step
        n_steps = int((steps & reach).sum())
        fraction = float((footprint & reach).sum() / footprint.sum())
        verdict = None
        if (ob.get("obstacle", True) or steps.any()) and abs(height) >= min_height:
            verdict = "reachable" if n_steps else "blocked"
        elif abs(height) < threshold:
            verdict = "passable" if fraction >= passable_fraction else "not passable"
        records.append(
            {
                "name": ob["name"],
                "kind": ob.get("kind", ""),
                "height": height,
                "verdict": verdict,
                "reachable_steps": n_steps,
                "reachable_fraction": fraction,
            }
        )
    counted = [r for r in records if r["verdict"] in ("blocked", "reachable")]
    low = [r for r in records if r["verdict"] in ("passable", "not passable")]
    reachable = [r["name"] for r in counted if r["verdict"] == "reachable"]
    return {
        "robot_radius": float(robot_radius),
        "start_cell": None if seed is None else [int(seed[0]), int(seed[1])],
        "start_offset_m": offset,
        "reachable_cells": int(reach.sum()),
        "objects": records,
        "planner_counted": len(counted),
        "planner_blocked": len(counted) - len(reachable),
        "planner_reachable": reachable,
        "planner_low": len(low),
        "planner_passable": sum(r["verdict"] == "passable" for r in low),
        "planner_safe": bool(seed is not None and not reachable),
    }
