"""Ground truth of a scene: the true height field, positive and negative obstacle cells and
object ids on any grid, and one record per object (the targets of the height map of eq. 7 and
the obstacle map of eq. 12–13).

The functions take a `drivers.sim.raycast.Scene` (its downward casts `cast_down`, its intact
`ground_level` and its objects); `Scene.ground_truth` and `Scene.objects_truth` call them.
"""

from __future__ import annotations

import math
from typing import Any, NamedTuple

import numpy as np

from drivers.sim.spec import (
    BoxSpec,
    CylinderSpec,
    HoleSpec,
    PedestrianSpec,
    RampSpec,
    SphereSpec,
    WallSpec,
    rect_corners,
)
from workbench.errors import InputError

__all__ = ["GroundTruth", "ground_truth", "objects_truth"]


class GroundTruth(NamedTuple):
    """The true scene on a grid (axis 0 = world x, axis 1 = world y, like `MapLayers`).

    heights : (n_x, n_y) float64 — metres, the top surface at each cell centre; NaN outside.
    obstacle : (n_x, n_y) int8 — +1 positive obstacle, -1 negative (hole deeper than the
        threshold), 0 free.
    object_ids : (n_x, n_y) int32 — 0 ground, k ≥ 1 objects[k-1], -1 no surface.
    """

    heights: np.ndarray
    obstacle: np.ndarray
    object_ids: np.ndarray

    @property
    def mask(self) -> np.ndarray:
        """(n_x, n_y) bool — any obstacle, positive or negative."""
        return self.obstacle != 0


def ground_truth(
    scene: Any,
    origin: tuple[float, float] | np.ndarray,
    cell: float,
    shape: tuple[int, int],
    t: float | None = None,
    *,
    min_height: float | None = None,
) -> GroundTruth:
    """The true height field, obstacle cells and object ids on a grid.

    Parameters
    ----------
    scene : drivers.sim.raycast.Scene
    origin : (2,) — world (x, y) of cell [0, 0]'s lower corner, metres.
    cell : cell size in metres (e.g. 0.03, as the height map of eq. 7).
    shape : (n_x, n_y).
    t : scene time for pedestrians; None: static scene only.
    min_height : obstacle threshold (m); default the scene's `obstacle_min_height_m`.

    A cell is a positive obstacle when the object on top there is an `obstacle` and stands
    more than `min_height` above the intact ground; a negative obstacle when a hole there
    is deeper than `min_height`. Sampled at cell centres.
    """
    cell = float(cell)
    if cell <= 0:
        msg = f"ground_truth: cell must be > 0, got {cell!r}"
        raise InputError(msg)
    n_x, n_y = (int(s) for s in shape)
    thr = scene.config.obstacle_min_height_m if min_height is None else float(min_height)
    xs = origin[0] + (np.arange(n_x) + 0.5) * cell
    ys = origin[1] + (np.arange(n_y) + 0.5) * cell
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    heights, ids = scene.cast_down(gx, gy, t)
    x0, x1, y0, y1 = scene.extent
    inside = (gx >= x0) & (gx <= x1) & (gy >= y0) & (gy <= y1)
    ref = np.where(inside, scene.ground_level(gx, gy), np.nan)
    rel = heights - ref
    is_obstacle = np.zeros(len(scene.objects) + 2, bool)  # index by id, -1 → last
    is_hole = np.zeros(len(scene.objects) + 2, bool)
    for k, o in enumerate(scene.objects):
        is_obstacle[k + 1] = o.obstacle and not isinstance(o, HoleSpec)
        is_hole[k + 1] = isinstance(o, HoleSpec)
    with np.errstate(invalid="ignore"):
        pos = is_obstacle[ids] & (rel > thr)
        neg = is_hole[ids] & (rel < -thr)
    obstacle = np.zeros((n_x, n_y), np.int8)
    obstacle[pos] = 1
    obstacle[neg] = -1
    return GroundTruth(heights=heights, obstacle=obstacle, object_ids=ids.astype(np.int32))


def objects_truth(scene: Any, t: float | None = None) -> list[dict[str, Any]]:
    """One record per object: id, name, kind, height (m; negative for holes: the depth),
    obstacle (bool: counts for recall), footprint bounding box [x0, y0, x1, y1] (m),
    centre [x, y] (pedestrians: at time t, or their first waypoint)."""
    out = []
    thr = scene.config.obstacle_min_height_m
    walkers = scene.pedestrian_positions(np.array([0.0 if t is None else t]))
    for k, o in enumerate(scene.objects):
        oid = k + 1
        if isinstance(o, BoxSpec | RampSpec | HoleSpec):
            pts = rect_corners(o.center, o.size[0], o.size[1], math.radians(o.yaw_deg))
            height = -o.size[2] if isinstance(o, HoleSpec) else o.size[2] + getattr(o, "z", 0.0)
            center = list(o.center)
        elif isinstance(o, CylinderSpec | SphereSpec):
            r = o.radius
            pts = np.asarray(o.center) + np.array([[-r, -r], [r, r]])
            height = (o.height if isinstance(o, CylinderSpec) else 2 * r) + o.z
            center = list(o.center)
        elif isinstance(o, WallSpec):
            pts = np.array([o.start, o.end])
            pts = np.vstack([pts - o.thickness / 2, pts + o.thickness / 2])
            height = o.height
            center = list(np.add(o.start, o.end) / 2)
        else:  # pedestrian
            c = walkers[oid][0]
            pts = np.vstack([c - o.radius, c + o.radius])
            height = o.height
            center = [float(c[0]), float(c[1])]
        bbox = [
            float(pts[:, 0].min()),
            float(pts[:, 1].min()),
            float(pts[:, 0].max()),
            float(pts[:, 1].max()),
        ]
        out.append(
            {
                "id": oid,
                "name": scene.object_name(oid),
                "kind": o.kind,
                "height": float(height),
                "obstacle": bool(o.obstacle and abs(height) > thr),
                "moving": isinstance(o, PedestrianSpec),
                "bbox": bbox,
                "center": [float(c) for c in center],
                "reflectivity": o.reflectivity,
            }
        )
    return out
