"""Every layer of a map at once, on a dense window: the height map's layers (eq. 7, 11), the
gradient (eq. 12), the obstacle memory (eq. 13), the segmentation for avoidance (metric mode:
`workbench.maps.avoidance`, the layer a planner reads) and the obstacle list. The final
(offline) analysis of the pipeline and the survey path. Pure numpy/scipy.
"""

from __future__ import annotations

from typing import Literal

import numpy as np

from workbench.errors import InputError
from workbench.maps import memory as eq13
from workbench.maps.avoidance import avoidance_layer
from workbench.maps.gradient import TerrainMode, _check_mode, gradient, is_obstacle
from workbench.maps.heightmap import HeightMap
from workbench.maps.layers import MapLayers
from workbench.maps.memory import ObstacleMemory
from workbench.maps.segmentation import segment_obstacles
from workbench.maps.smoothing import fill_gaps, gaussian_kernel, smooth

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
    kernels: bool | None = None,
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
    `kernels` : compute the smoothed and gradient layers with the compiled
    `_kernels.dense.dense_terrain` (one pass, each smoothing only where it is read; the same
    numbers) or with scipy.ndimage (False: the numpy oracle); None: the kernels unless
    ``WORKBENCH_MAPS_KERNELS=0``.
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
    if kernels is None:
        from workbench.maps._switch import kernels_enabled

        kernels = kernels_enabled()
    kwargs["kernels"] = kernels
    if bounds is None:
        extents = None
        if kernels:
            from workbench.maps._kernels import dense

            grid = height_map.grid
            extents = dense.tile_extents(grid.data["hits"], *grid.directory(), grid.bits)
        regions = height_map.regions(extents=extents) or [(0, 0, 0, 0)]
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
    min_hits = height_map.min_hits if min_hits is None else int(min_hits)
    if kernels:
        layers = _dense_layers(
            height_map,
            (m0, m1, n0, n1),
            pad,
            mode,
            radius,
            k,
            min_weight,
            min_hits,
            max_cells,
            memory,
        )
        meta = {
            "aggregate": height_map.aggregate,
            "revisit_gap": height_map.revisit_gap,
            "smoothing": {
                "radius": radius,
                "k": k,
                "mode": "paper" if mode == "paper" else "normalised",
                "min_weight": min_weight,
            },
            "cell_bounds": [m0, m1, n0, n1],
            "anchor": list(height_map.anchor),
        }
        return _finish(
            height_map, layers, (m0, m1, n0, n1), meta, mode, threshold, memory, increment, cap,
            min_hits, min_memory, min_cells, connectivity,
        )  # fmt: skip
    big = height_map.to_layers(
        (m0 - pad, m1 + pad, n0 - pad, n1 + pad),
        radius=radius,
        k=k,
        mode="paper" if mode == "paper" else "normalised",
        min_weight=min_weight,
        max_cells=max_cells,
    )
    crop = np.s_[pad : big.shape[0] - pad, pad : big.shape[1] - pad]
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
    return _finish(
        height_map, layers, (m0, m1, n0, n1), dict(big.meta), mode, threshold, memory, increment,
        cap, min_hits, min_memory, min_cells, connectivity,
    )  # fmt: skip


def _dense_layers(
    height_map: HeightMap,
    bounds: tuple[int, int, int, int],
    pad: int,
    mode: str,
    radius: int,
    k: float,
    min_weight: float,
    min_hits: int,
    max_cells: int,
    memory: ObstacleMemory | None,
) -> dict[str, np.ndarray]:
    """height, height_smoothed, hits, last_hit, unknown, gradient (and the memory) over `bounds`
    with the compiled `dense_terrain` and `dense_field`, read straight from the tiles (what
    `to_layers`, the reference lines of `analyse` and `ObstacleMemory.values` give)."""
    from workbench.maps._kernels import dense

    m0, m1, n0, n1 = bounds
    if m1 < m0 or n1 < n0:
        msg = f"HeightMap.to_layers: empty or inverted bounds {(m0 - pad, m1 + pad, n0 - pad, n1 + pad)!r}"
        raise InputError(msg)
    span = (m1 - m0 + 2 * pad) * (n1 - n0 + 2 * pad)
    if span > max_cells:
        msg = (
            f"HeightMap.to_layers: bounds {(m0 - pad, m1 + pad, n0 - pad, n1 + pad)!r} span "
            f"{span} cells, more than max_cells={max_cells}; ask for a window"
        )
        raise InputError(msg)
    grid = height_map.grid
    keys, slots = grid.directory()
    shape = (m1 - m0, n1 - n0)
    layers = {
        "height": np.empty(shape),
        "height_smoothed": np.empty(shape),
        "hits": np.empty(shape, np.int32),
        "last_hit": np.empty(shape),
        "unknown": np.empty(shape, bool),
        "gradient": np.empty(shape),
    }
    weights = gaussian_kernel(radius, k)
    total = weights.sum()
    params = dense.DenseParams(
        int(min_hits), int(radius), int(pad), np.ascontiguousarray(weights.ravel(), np.float64),
        float(min_weight * total), float(total), 1 if mode == "paper" else 0,
        float(height_map.quantum), bool(min_hits > 1 and mode != "paper"),
    )  # fmt: skip
    dense.dense_terrain(
        grid.data["height"], grid.data["hits"], keys, slots, grid.bits, m0, n0, params,
        layers["height"], layers["hits"], layers["unknown"], layers["height_smoothed"],
        layers["gradient"],
    )  # fmt: skip
    dense.dense_field(grid.data["last_hit"], np.nan, keys, slots, grid.bits, m0, n0,
                         layers["last_hit"])  # fmt: skip
    if memory is not None:
        mem = memory.grid
        layers["memory"] = np.empty(shape, np.int8)
        mem_keys, mem_slots = mem.directory()
        dense.dense_field(mem.data["memory"], eq13.UNKNOWN, mem_keys, mem_slots, mem.bits,
                             m0, n0, layers["memory"])  # fmt: skip
    return layers


def _finish(
    height_map: HeightMap,
    layers: dict[str, np.ndarray],
    bounds: tuple[int, int, int, int],
    meta: dict,
    mode: str,
    threshold: float,
    memory: ObstacleMemory | None,
    increment: int,
    cap: int,
    min_hits: int,
    min_memory: int,
    min_cells: int,
    connectivity: Literal[4, 8],
) -> MapLayers:
    """The memory layer and the obstacle list over the dense layers of `bounds`."""
    m0, m1, n0, n1 = bounds
    if memory is not None:
        if "memory" not in layers:  # (the compiled path reads it with the other layers)
            layers["memory"] = memory.values((m0, m1, n0, n1))
    else:
        obst = is_obstacle(layers["gradient"], threshold, mode=mode, quantum=height_map.quantum)
        once = eq13.step(np.full(obst.shape, eq13.UNKNOWN), obst, increment=increment, cap=cap)
        seen = layers["hits"] >= min_hits
        layers["memory"] = np.where(seen, once, eq13.UNKNOWN).astype(np.int8)
    if mode == "metric":  # the paper's map as printed (mode "paper") is the memory alone
        seen = layers["hits"] >= min_hits
        layers["avoidance"] = avoidance_layer(
            layers["memory"],
            np.where(seen, layers["height_smoothed"], np.nan),
            cell=height_map.cell,
            threshold=threshold,
            min_cells=min_cells,
            observed=layers["memory"] >= 0,
        )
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
