"""Every layer of a map at once, on a dense window: the height map's layers (eq. 7, 11), the
gradient (eq. 12), the obstacle memory (eq. 13) and the obstacle list. The final (offline) analysis
of the pipeline and the survey path. Pure numpy/scipy.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from workbench.maps import memory as eq13
from workbench.maps.gradient import TerrainMode, _check_mode, gradient, is_obstacle
from workbench.maps.heightmap import HeightMap
from workbench.maps.layers import MapLayers
from workbench.maps.memory import ObstacleMemory
from workbench.maps.segmentation import segment_obstacles
from workbench.maps.smoothing import fill_gaps, smooth

__all__ = ["analyse"]


def analyse(
    height_map: HeightMap,
    bounds: tuple[int, int, int, int] | None = None,
    *,
    mode: TerrainMode = "metric",
    threshold: float = 0.04,
    radius: int = 1,
    k: float = 1.0,
    min_weight: float = 0.4,
    memory: ObstacleMemory | None = None,
    increment: int = 2,
    cap: int = 9,
    min_memory: int = 1,
    min_cells: int = 1,
    connectivity: Literal[4, 8] = 8,
    max_cells: int = 100_000_000,
    min_hits: int | None = None,
) -> MapLayers:
    """Every layer of the map over `bounds` (default: all hit cells), with the obstacle list.

    height, height_smoothed, hits, last_hit, unknown come from `height_map.to_layers` (eq. 7, 11);
    gradient is eq. (12) on the gap-filled map (``metric``) or the quantised one (``paper``),
    computed two cells beyond `bounds` so a window matches the whole map, on the cells with at
    least `min_hits` points (default the height map's); memory is the
    streaming `ObstacleMemory` when given, else a single observation of every cell with at least
    `min_hits` points (the survey path: eq. 13's `step` from unknown, min(`increment`, `cap`)
    where g > threshold, 0 elsewhere; −1 for the rest).

    Without `bounds`, a sparse map is analysed region by region (`HeightMap.regions`: patches
    far apart, a long diagonal drive), each on its own dense box, and comes back as the main
    region with the others in `MapLayers.regions`; obstacle ids run on across the regions. Each
    region holds the values the whole map has at its cells (every layer looks beyond its box
    into the map). A map that fits in one box is one region: `height_map.bounds()`.
    """
    _check_mode(mode)
    kwargs = {
        "mode": mode,
        "threshold": threshold,
        "radius": radius,
        "k": k,
        "min_weight": min_weight,
        "memory": memory,
        "increment": increment,
        "cap": cap,
        "min_memory": min_memory,
        "min_cells": min_cells,
        "connectivity": connectivity,
        "max_cells": max_cells,
        "min_hits": min_hits,
    }
    if bounds is None:
        regions = height_map.regions() or [(0, 0, 0, 0)]
        parts = [analyse(height_map, b, **kwargs) for b in regions]  # type: ignore[arg-type]
        first_id = 0
        for part in parts:
            for ob in part.obstacles:
                ob["id"] += first_id
            first_id += len(part.obstacles)
        main = parts[0]
        main.regions = parts[1:]
        if main.regions:
            main.meta["regions"] = len(parts)
        return main
    m0, m1, n0, n1 = (int(v) for v in bounds)
    pad = 2
    big = height_map.to_layers(
        (m0 - pad, m1 + pad, n0 - pad, n1 + pad),
        radius=radius,
        k=k,
        mode="paper" if mode == "paper" else "normalised",
        min_weight=min_weight,
        max_cells=max_cells,
    )
    crop = np.s_[pad : big.shape[0] - pad, pad : big.shape[1] - pad]
    min_hits = height_map.min_hits if min_hits is None else int(min_hits)
    seen = big.layers["hits"] >= min_hits
    heights = np.where(seen, big.layers["height"], np.nan)
    if mode == "paper":
        g = gradient(heights, mode="paper", quantum=height_map.quantum)
    else:
        smoothed = big.layers["height_smoothed"]
        if min_hits > 1:
            smoothed = smooth(heights, radius=radius, k=k, min_weight=min_weight)
        g = gradient(fill_gaps(heights, smoothed), mode="metric", quantum=height_map.quantum)
    layers = {name: arr[crop] for name, arr in big.layers.items()}
    layers["gradient"] = g[crop]
    if memory is not None:
        layers["memory"] = memory.values((m0, m1, n0, n1))
    else:
        obst = is_obstacle(layers["gradient"], threshold, mode=mode, quantum=height_map.quantum)
        once = eq13.step(np.full(obst.shape, eq13.UNKNOWN), obst, increment=increment, cap=cap)
        layers["memory"] = np.where(seen[crop], once, eq13.UNKNOWN).astype(np.int8)
    origin = np.array(height_map.cell_corner(m0, n0))
    obstacles = segment_obstacles(
        layers["memory"],
        layers["height"],
        origin=origin,
        cell=height_map.cell,
        hits=layers["hits"],
        gradient=layers["gradient"],
        min_memory=min_memory,
        min_cells=min_cells,
        connectivity=connectivity,
    )
    meta = dict(big.meta)
    meta["cell_bounds"] = [m0, m1, n0, n1]
    meta["terrain"] = {"mode": mode, "threshold": threshold}
    return MapLayers(
        origin=origin,
        cell=height_map.cell,
        quantum=height_map.quantum,
        layers=layers,
        obstacles=obstacles,
        meta=meta,
    )
