"""The maps of the paper, one module per equation (PAPER §2, §5, §6; DESIGN §5).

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
                                                       in `maps.config`
=========  ==========================================  =======================================

Fast paths and the references they are tested against (tests/maps/test_fast_paths.py and the
module's own tests): `fill_gaps_at` ↔ `smooth`; `gradient_at` ↔ `gradient` on the dense map;
`ObstacleMemory.observe_keys` (closed form) ↔ `memory.reference_cell`; `TickHistory.replay` ↔
`TickHistory.at`; the `max` aggregate's `_running_max` ↔ a rank form; `deskew._pose_apply` ↔
`geometry.robot_to_world`.

Compiled kernels (numba) live in `maps/_kernels.py`, each listed there with the numpy reference
it replaces and held to it by tests/maps/test_kernels.py: `deskew_points` ↔
`deskew.deskewed_points`; `map_scans` (eq. 7, 12, 13 tick by tick) ↔ `HeightMap.add_points_ticked`
+ `TickHistory.replay` + `gradient_at` + `ObstacleMemory.observe_keys`; `dense_terrain` ↔ the
scipy lines of `analysis.analyse`. `maps.stream.TickMapper` feeds them from ring buffers behind
`MapPipeline`. ``WORKBENCH_MAPS_KERNELS=0`` (`maps._switch`), ``MapPipeline(kernels=False)`` and
``analyse(kernels=False)`` select the numpy references.

Bounded maps: the tiles exist only where points fall, and a map too sparse for one box (patches
far apart, a long diagonal drive) is analysed and returned as regions, each a dense box at most
4 × fuller than its tiles (`partition_tiles`); readings beyond `grid.range_max` (80 m), outside
`grid.window` or beyond the grid's reach are dropped and counted (`UpdateInfo.dropped_*`).

Everything here is core: numpy/scipy only, no drivers, no outputs (`config` reads the shipped
TOML through `workbench.schema`). `pipeline` maps ScanBlocks and opens nothing; opening a source
by URL is the composition root's (`workbench.app.root.build_map`). The package imports nothing on
its own (``import workbench.maps.layers`` stays light).
"""
