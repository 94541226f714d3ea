"""The scene's truth on a grid covering what a run's scans observed (`ground_truth.npz`)."""

from __future__ import annotations

import json
from typing import Any

import numpy as np

from drivers.acquire.errors import AcquisitionError
from drivers.sim.scene import Scene
from workbench.geometry import Mount, scan_to_world
from workbench.maps.layers import MapLayers
from workbench.metrics import map_truth
from workbench.scan import Label, ScanBlock

__all__ = ["observed_ground_truth"]


def observed_ground_truth(
    scene: Scene,
    block: ScanBlock,
    mount: Mount,
    *,
    cell: float = 0.03,
    margin: float = 0.30,
    max_cells: int = 30_000_000,
) -> dict[str, Any]:
    """The scene's truth on a `cell` grid covering the area the scans observed.

    The grid is the bounding box of the valid-labelled world points (all finite ones without
    labels), padded by `margin`, clipped to the scene and snapped to multiples of `cell`.
    Returns arrays for `ground_truth.npz`: heights (n_x, n_y) float32 m (NaN outside),
    obstacle int8 (+1 / -1 / 0), object_ids int32, moving bool (the cells a pedestrian covered
    during the run, as `workbench.metrics.map_truth` marks them: left out of the free ground
    when a map is scored), origin (2,), cell, min_height, and `objects` (a JSON string: the
    object list with heights).
    """
    pts = scan_to_world(block, mount)
    ok = np.isfinite(block.ranges)
    if block.labels is not None:
        ok &= block.labels == Label.VALID
    xy = pts[ok][:, :2]
    x0, x1, y0, y1 = scene.extent
    if xy.size:
        lo = np.maximum(xy.min(axis=0) - margin, (x0, y0))
        hi = np.minimum(xy.max(axis=0) + margin, (x1, y1))
    else:
        lo, hi = np.array([x0, y0]), np.array([x1, y1])
    origin = np.floor(lo / cell) * cell
    shape = np.maximum(np.ceil((hi - origin) / cell).astype(int), 1)
    if shape[0] * shape[1] > max_cells:
        msg = f"ground truth grid of {shape[0]} x {shape[1]} cells exceeds {max_cells}; use a larger cell"
        raise AcquisitionError(msg)
    gt = scene.ground_truth(origin, cell, (int(shape[0]), int(shape[1])))
    grid = MapLayers(
        origin=origin, cell=cell, quantum=0.02, layers={"height": np.zeros(gt.heights.shape)}
    )
    moving = map_truth(scene, grid, times=block.t[::8]).moving
    return {
        "heights": gt.heights.astype(np.float32),
        "obstacle": gt.obstacle,
        "object_ids": gt.object_ids,
        "moving": np.asarray(moving, bool),
        "origin": origin.astype(np.float64),
        "cell": np.float64(cell),
        "min_height": np.float64(scene.config.obstacle_min_height_m),
        "objects": np.array(json.dumps(scene.objects_truth())),
    }
