"""A point cloud from anywhere → the survey form of the map (the root side of `workbench map
--input CLOUD`): height map (eq. 7), eq. (11) filling, eq. (12) terrain, obstacle memory (13)
and segmentation, through `workbench.maps.pipeline.map_from_cloud`.

Memory. A cloud is one survey: every hit cell is observed once (increment where g > threshold,
0 elsewhere, −1 unknown) and nothing is forgotten. When the points carry times (a `time`,
`timestamp`, `gps_time` … field), the data clock is theirs: each cell's observation is dated by
its last point (`last_hit`) and forgets −1 every `terrain.forget_period` seconds from then to the
cloud's last point. A cloud has no robot position, so the forgetting window is the whole map
(not the 300 × 300 cells around a robot), which the map's meta records.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np

from workbench.errors import InputError
from workbench.maps.config import MapConfig
from workbench.maps.layers import MapLayers
from workbench.maps.pipeline import map_from_cloud
from workbench.maps.segmentation import segment_obstacles

__all__ = ["map_config_with", "map_point_cloud"]


def map_config_with(
    config: MapConfig, *, cell: float | None = None, threshold: float | None = None
) -> MapConfig:
    """`config` with the grid cell (m) and/or the eq. (12) threshold (m) replaced."""
    if cell is not None:
        if not (cell > 0 and math.isfinite(cell)):
            msg = f"--cell must be a positive number of metres, got {cell!r}"
            raise InputError(msg)
        config = dataclasses.replace(config, grid=dataclasses.replace(config.grid, cell=cell))
    if threshold is not None:
        if not (threshold >= 0 and math.isfinite(threshold)):
            msg = f"--threshold must be >= 0 metres, got {threshold!r}"
            raise InputError(msg)
        config = dataclasses.replace(
            config, terrain=dataclasses.replace(config.terrain, threshold=threshold)
        )
    return config


def map_point_cloud(
    fields: dict[str, np.ndarray],
    config: MapConfig | None = None,
    *,
    source: str | Path = "cloud",
    use_times: bool = True,
) -> MapLayers:
    """The survey map of a cloud {x, y, z, …} (world frame, metres); see the module text."""
    from workbench.io.cloud_readers import check_points, point_times

    cfg = config or MapConfig()
    xyz = check_points(fields, source)
    finite = np.isfinite(xyz).all(axis=1)
    timed = point_times(fields) if use_times else None
    t: np.ndarray | float = 0.0
    if timed is not None:
        t = np.where(np.isfinite(timed[1]), timed[1], np.nanmin(timed[1]))
        t = t[finite]
    layers = map_from_cloud(xyz[finite], t, cfg)
    layers.meta.update(
        {
            "input": str(source),
            "survey": True,
            "points_in": int(xyz.shape[0]),
            "points_not_finite": int((~finite).sum()),
        }
    )
    if timed is None:
        layers.meta["memory"] = "one observation per cell, no forgetting (the points have no times)"
        return layers
    return _forget(layers, np.asarray(t), cfg, timed[0])


def _forget(layers: MapLayers, t: np.ndarray, cfg: MapConfig, field: str) -> MapLayers:
    period = cfg.terrain.forget_period
    t0, t1 = float(t.min()), float(t.max())
    info: dict[str, Any] = {"time_field": field, "t0": t0, "t1": t1, "forget_period": period}
    if not math.isfinite(period) or period <= 0:
        layers.meta["memory"] = {**info, "forgetting": "off"}
        return layers
    mem = layers.layers["memory"].astype(np.int16)
    last = layers.layers.get("last_hit")
    obst = mem >= 1
    if last is not None and obst.any():
        end_steps = math.floor((t1 - t0) / period)
        with np.errstate(invalid="ignore"):
            at = np.floor((np.where(np.isfinite(last), last, t1) - t0) / period)
        steps = np.clip(end_steps - at, 0, None).astype(np.int16)
        mem[obst] = np.maximum(mem[obst] - steps[obst], 0)
    new_layers = dict(layers.layers)
    new_layers["memory"] = mem.astype(layers.layers["memory"].dtype)
    obstacles = segment_obstacles(
        new_layers["memory"],
        new_layers["height"],
        origin=layers.origin,
        cell=layers.cell,
        hits=new_layers.get("hits"),
        gradient=new_layers.get("gradient"),
        min_memory=cfg.obstacles.min_memory,
        min_cells=cfg.obstacles.min_cells,
        connectivity=cfg.obstacles.connectivity,
    )
    meta = dict(layers.meta)
    meta["memory"] = {
        **info,
        "forgetting": "each cell's observation dated by its last point; -1 per forget_period "
        "until the last point; window: the whole map (a cloud has no robot position)",
        "obstacle_cells_before": int(obst.sum()),
        "obstacle_cells_after": int((mem >= cfg.obstacles.min_memory).sum()),
    }
    return MapLayers(
        origin=layers.origin,
        cell=layers.cell,
        quantum=layers.quantum,
        layers=new_layers,
        obstacles=obstacles,
        meta=meta,
    )
