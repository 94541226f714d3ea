"""The maps of the paper, one module per equation (PAPER §2, §5, §6; DESIGN §5).

The way in is this package: ``from workbench.maps import MapPipeline, build_map, MapConfig``
(`__all__`). One way to build a map per input:

=================  ==========================================================================
ScanBlocks         ``workbench.maps.build_map(blocks, filters=..., config=...)``
live pushes        ``pipe = workbench.maps.MapPipeline(robot, config); pipe.push(block) …
                   pipe.finish()``
a world cloud      ``workbench.maps.map_from_cloud(xyz, t, config)``
a URL, a log file  ``workbench.app.root.build_map("npz://log.npz")`` (the composition root
                   opens the source, then calls `build_map`)
=================  ==========================================================================

=========  ==========================================  =======================================
equation   what                                        where
=========  ==========================================  =======================================
eq. (1–6)  readings → robot → world points             `workbench.geometry` (`scan_to_robot`,
                                                       `apply_pose`, `robot_to_world`, …)
—          per-beam deskew of a stream                 `maps.deskew.deskewed_points`
eq. (7)    cells m = ⌊x/cell⌋, heights ⌊z/quantum⌋      `maps.heightmap` (`cell_index`,
                                                       `quantise`, `HeightMap`)
—          the tiles the maps live in                  `maps.tiles.TileGrid`
—          a sparse map's dense regions                `maps.tiles.partition_tiles`,
                                                       `HeightMap.regions`, `MapLayers.regions`
eq. (11)   Gaussian smoothing, gap filling             `maps.smoothing` (`smooth`, `fill_gaps`,
                                                       `fill_gaps_at`)
eq. (12)   3×3 step g, the obstacle test g > 2 quanta  `maps.gradient` (`gradient`,
                                                       `gradient_at`, `is_obstacle`)
eq. (13)   obstacle memory +2 / 0, cap 9, forgetting   `maps.memory` (`reference_cell`, `step`,
                                                       `ObstacleMemory`)
—          connected obstacle cells → obstacles        `maps.segmentation.segment_obstacles`
Fig. 6c    segmentation for avoidance: closed          `maps.avoidance.avoidance_layer` (the
           regions, box tops, drop-offs                ``avoidance`` layer, metric mode)
—          every layer of a window at once             `maps.analysis.analyse`
—          the layers (result type)                    `maps.layers.MapLayers`
—          source → filters → map, live or offline     `maps.pipeline` (`MapPipeline`,
                                                       `build_map`, `map_from_cloud`), configs
                                                       in `maps.config`; its engine the
                                                       compiled path `maps.compiled`
=========  ==========================================  =======================================

The numpy oracles and the fast paths held to them (tests/workbench/maps/test_fast_paths.py and
the modules' own tests): `fill_gaps_at` ↔ `smooth`; `gradient_at` ↔ `gradient` on the dense map;
`ObstacleMemory.observe_keys` (closed form) ↔ `memory.reference_cell`; `TickHistory.replay` ↔
`TickHistory.at`; the `max` aggregate's `_running_max` ↔ a rank form; `deskew._pose_apply` ↔
`geometry.robot_to_world`.

One map engine: the compiled path, `maps.compiled.TickMapper` behind `MapPipeline`, on the
kernels of `maps/_kernels/` (numba; `deskew`, `ticks`, `dense`, `live`, each listed there with
its numpy oracle and held to it by tests/workbench/maps/test_kernels.py). It applies every
option of `MapConfig`, `grid.window` included. The numpy code stays as the oracle the kernels
are tested against: ``MapPipeline(kernels=False)``, ``analyse(kernels=False)``, or
``WORKBENCH_MAPS_KERNELS=0`` (`maps._switch`) for everything.

Bounded maps: the tiles exist only where points fall, and a map too sparse for one box (patches
far apart, a long diagonal drive) is analysed and returned as regions, each a dense box at most
4 × fuller than its tiles (`partition_tiles`); readings beyond `grid.range_max` (80 m), outside
`grid.window` or beyond the grid's reach are dropped and counted (`UpdateInfo.dropped_*`).

Everything here is core: numpy/scipy only (and numba for the kernels), no drivers, no outputs
(`config` reads the shipped TOML through `workbench.schema`). `pipeline` maps ScanBlocks and
opens nothing; opening a source by URL is the composition root's
(`workbench.app.root.build_map`). The package imports nothing on its own: a name of `__all__` is
imported from its module on first use (``import workbench.maps.layers`` stays light).
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    from workbench.maps.analysis import analyse
    from workbench.maps.config import (
        GridConfig,
        MapConfig,
        ObstacleConfig,
        SmoothingConfig,
        TerrainConfig,
        load_map_config,
    )
    from workbench.maps.deskew import deskewed_points
    from workbench.maps.heightmap import HeightMap
    from workbench.maps.layers import MapLayers, MapLayersError, map_counts
    from workbench.maps.memory import ObstacleMemory
    from workbench.maps.pipeline import (
        DROP_COUNTS,
        MapPipeline,
        UpdateInfo,
        build_map,
        map_from_cloud,
    )
    from workbench.maps.segmentation import segment_obstacles
    from workbench.maps.tiles import TileGrid

__all__ = [
    "DROP_COUNTS",
    "GridConfig",
    "HeightMap",
    "MapConfig",
    "MapLayers",
    "MapLayersError",
    "MapPipeline",
    "ObstacleConfig",
    "ObstacleMemory",
    "SmoothingConfig",
    "TerrainConfig",
    "TileGrid",
    "UpdateInfo",
    "analyse",
    "build_map",
    "deskewed_points",
    "load_map_config",
    "map_counts",
    "map_from_cloud",
    "segment_obstacles",
]

#: the module of each name of `__all__` (imported on first use)
_HOME = {
    "DROP_COUNTS": "pipeline",
    "GridConfig": "config",
    "HeightMap": "heightmap",
    "MapConfig": "config",
    "MapLayers": "layers",
    "MapLayersError": "layers",
    "MapPipeline": "pipeline",
    "ObstacleConfig": "config",
    "ObstacleMemory": "memory",
    "SmoothingConfig": "config",
    "TerrainConfig": "config",
    "TileGrid": "tiles",
    "UpdateInfo": "pipeline",
    "analyse": "analysis",
    "build_map": "pipeline",
    "deskewed_points": "deskew",
    "load_map_config": "config",
    "map_counts": "layers",
    "map_from_cloud": "pipeline",
    "segment_obstacles": "segmentation",
}


def __getattr__(name: str) -> Any:
    home = _HOME.get(name)
    if home is None:
        msg = f"module 'workbench.maps' has no attribute {name!r}"
        raise AttributeError(msg)
    value = getattr(importlib.import_module(f"workbench.maps.{home}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
