"""The layers of a terrain map, as the maps produce them and the exports consume them.

Grid convention (eq. 7 with floor indexing): layer[m, n] is the cell with
m = floor((x − origin_x) / cell) along world x and n = floor((y − origin_y) / cell) along world y;
cell [m, n] covers x ∈ [origin_x + m·cell, origin_x + (m+1)·cell), likewise y. Axis 0 is x, axis 1
is y (not image rows): exporters that write images flip to north-up themselves.

A sparse map (patches far apart, a long diagonal drive: `HeightMap.regions`) is several dense
regions on the same world grid instead of one box over all of them, so its memory follows the
area seen: the MapLayers itself is the main region (the one with the most hit tiles) and
`regions` holds the others, each a MapLayers with its own origin, layers and obstacles (obstacle
ids are unique across the regions; `cell_bbox` indexes the obstacle's own region). A map that
fits in one box has no `regions`, as before. `all_regions()` lists every region, main first.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from workbench.errors import WorkbenchError

__all__ = ["LAYER_DTYPES", "MapLayers", "MapLayersError", "map_counts"]

#: every layer, its dtype and meaning (shape (n_x, n_y) for all)
LAYER_DTYPES: dict[str, Any] = {
    "height": np.float64,  # m, aggregated observed height; NaN unknown
    "height_smoothed": np.float64,  # m, eq. (11) normalised smoothing; NaN where still unknown
    "gradient": np.float64,  # m, eq. (12) max 3×3 step (quanta × quantum); NaN unknown
    "memory": np.int8,  # eq. (13): −1 unknown, 0 free, 1 … 9 obstacle
    "avoidance": np.int8,  # maps.avoidance: the memory closed for a planner (−1 / 0 / ≥ 1)
    "hits": np.int32,  # points that fell into the cell
    "last_hit": np.float64,  # s, data time of the last point; NaN never hit
    "unknown": np.bool_,  # True where no point ever fell (before smoothing)
}


class MapLayersError(WorkbenchError, ValueError):
    """Layers of inconsistent shape or dtype."""


@dataclass(eq=False)
class MapLayers:
    """A terrain map: layers on one world-anchored grid.

    origin : (2,) float64 — world x, y in metres of the corner of cell [0, 0].
    cell : float — cell size in metres (paper: 0.03). quantum : float — height quantum (0.02).
    layers : {name: (n_x, n_y) array} with the names and dtypes of LAYER_DTYPES (any subset
        that includes "height").
    obstacles : list of dicts from the segmentation (id, cells, area_m2, bbox, max_height, memory).
    meta : JSON-serialisable provenance.
    regions : the other regions of a sparse map (see the module docstring); each on the same
        cell and quantum, disjoint from the others, without regions of its own.
    """

    origin: np.ndarray
    cell: float
    quantum: float
    layers: dict[str, np.ndarray]
    obstacles: list[dict[str, Any]] = field(default_factory=list)
    meta: dict[str, Any] = field(default_factory=dict)
    regions: list[MapLayers] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.origin = np.asarray(self.origin, dtype=np.float64)
        if self.origin.shape != (2,):
            msg = f"MapLayers.origin: expected shape (2,), got {self.origin.shape}"
            raise MapLayersError(msg)
        if not (self.cell > 0 and self.quantum > 0):
            msg = f"MapLayers: cell and quantum must be > 0, got {self.cell!r}, {self.quantum!r}"
            raise MapLayersError(msg)
        if "height" not in self.layers:
            msg = "MapLayers.layers: the 'height' layer is required"
            raise MapLayersError(msg)
        shape = np.shape(self.layers["height"])
        for name, arr in list(self.layers.items()):
            if name not in LAYER_DTYPES:
                msg = f"MapLayers.layers: unknown layer {name!r} (known: {', '.join(LAYER_DTYPES)})"
                raise MapLayersError(msg)
            arr = np.asarray(arr)
            if arr.shape != shape or arr.ndim != 2:
                msg = f"MapLayers.layers[{name!r}]: expected shape {shape}, got {arr.shape}"
                raise MapLayersError(msg)
            self.layers[name] = np.ascontiguousarray(arr, dtype=LAYER_DTYPES[name])
        for region in self.regions:
            if not isinstance(region, MapLayers) or region.regions:
                msg = "MapLayers.regions: each region is a MapLayers without regions of its own"
                raise MapLayersError(msg)
            if region.cell != self.cell or region.quantum != self.quantum:
                msg = (
                    f"MapLayers.regions: a region has cell {region.cell!r}, quantum "
                    f"{region.quantum!r}; the map has {self.cell!r}, {self.quantum!r}"
                )
                raise MapLayersError(msg)

    def all_regions(self) -> list[MapLayers]:
        """Every region of the map, the main one (this one) first."""
        return [self, *self.regions]

    @property
    def n_cells(self) -> int:
        """Cells held over all regions (not the box around them)."""
        return sum(int(np.prod(r.shape)) for r in self.all_regions())

    @property
    def shape(self) -> tuple[int, int]:
        return self.layers["height"].shape

    def cell_centres(self) -> tuple[np.ndarray, np.ndarray]:
        """(n_x,), (n_y,) world coordinates of the cell centres in metres."""
        n_x, n_y = self.shape
        return (
            self.origin[0] + (np.arange(n_x) + 0.5) * self.cell,
            self.origin[1] + (np.arange(n_y) + 0.5) * self.cell,
        )

    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) in metres."""
        n_x, n_y = self.shape
        x0, y0 = self.origin
        return (x0, x0 + n_x * self.cell, y0, y0 + n_y * self.cell)


def map_counts(layers: MapLayers, min_memory: int = 1) -> dict[str, Any]:
    """The summary counts of a map over all its regions: ``cells`` (the main region's shape),
    ``regions``, ``cells_total`` (held), ``cells_known`` (hit), ``obstacle_cells`` (memory ≥
    `min_memory`) and ``obstacles``."""
    regions = layers.all_regions()
    known = obstacle_cells = 0
    for r in regions:
        if "unknown" in r.layers:
            known += int(np.count_nonzero(~r.layers["unknown"]))
        if "memory" in r.layers:
            obstacle_cells += int(np.count_nonzero(r.layers["memory"] >= min_memory))
    return {
        "cells": list(layers.shape),
        "regions": len(regions),
        "cells_total": layers.n_cells,
        "cells_known": known,
        "obstacle_cells": obstacle_cells,
        "obstacles": sum(len(r.obstacles) for r in regions),
    }
