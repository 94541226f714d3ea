"""The compiled kernels (numba) of the map pipeline — the compiled path `workbench.maps.compiled`
runs on them; the numpy modules of `workbench.maps` are their oracles (DESIGN §1), held together
by tests/workbench/maps/test_kernels.py and test_live_kernels.py.

===============  ======================================  =============================  ===========
module           kernels                                 the numpy oracle               agreement
===============  ======================================  =============================  ===========
`deskew`         `deskew_points` (eq. 1–6, per beam)     `maps.deskew.deskewed_points`  1e-12 m
`ticks`          `map_scans` (eq. 7, 12, 13 tick by      `MapPipeline(kernels=False)`:  same cells,
                 tick; window, reach dropped and         `HeightMap.add_points_ticked`, decisions;
                 counted)                                `TickHistory.replay`,          heights
                                                         `gradient_at`, `ObstacleMemory 1e-12 m
                                                         .observe_keys` / `advance`
`dense`          `dense_terrain`, `dense_field`,         `analysis.analyse(kernels=     bit for bit
                 `tile_extents` (eq. 11, 12 on a         False)`, `TileGrid.dense`,
                 window)                                 `HeightMap.tile_extents`
`live`           `record_scans`, `store_scans` (the      `TickMapper._record_reference` bit for bit
                 ring buffers of a live push)            / `_store_reference`
===============  ======================================  =============================  ===========

Each module is a closed unit for numba's on-disk cache (numba#1833: a cached kernel sees changes
only in its own file): a kernel calls only kernels of its own module and reads only its own
constants, and its parameters arrive as one typed record (`deskew.DeskewParams`,
`ticks.MapParams`), never by position in arrays. ``WORKBENCH_MAPS_KERNELS=0`` (`maps._switch`)
selects the numpy oracles instead.
"""

from __future__ import annotations

import time

__all__ = ["compile_all"]


def compile_all() -> float:
    """Compile (or load from the on-disk cache) every kernel of the maps on tiny inputs; returns
    the seconds it took."""
    import numpy as np

    from workbench.maps._kernels import dense, deskew, live, ticks

    start = time.perf_counter()
    ranges = np.array([[1.0, 2.0, np.nan], [1.5, 2.5, 3.0]])
    kin = np.zeros((2, len(deskew.KIN_FIELDS)))
    kin[1, 0] = 0.04
    kin[:, 2] = -0.5
    kin[1, 9] = 1.0
    angles = np.array([-0.5, 0.0, 0.5])
    beam_time = np.array([0.0, 0.01, 0.005])
    order = np.argsort(beam_time, kind="stable")
    pts = np.empty((6, 4))
    row_ptr = np.empty(3, np.int64)
    size = 16
    keys = np.array([ticks._tile_key_py(0, 0)], np.int64)
    slots = np.zeros(1, np.int64)
    for aggregate in ticks.AGGREGATES.values():
        k = deskew.deskew_points(
            ranges, kin, 0, 2, 2, np.cos(angles), np.sin(angles), beam_time, order,
            deskew.DeskewParams(True, 0.8, 0.025, 0.075), pts, row_ptr,
        )  # fmt: skip
        params = ticks.params_of(
            ax=0.0, ay=0.0, cell=0.03, quantum=0.02, gap=1.0, threshold=0.04, least=1.2,
            forget_period=10.0, window=5.0, bits=2, aggregate=aggregate, min_hits=1, mode=0,
            increment=2, cap=9, radius=1, forget_window=10, weights=np.ones(9),
        )  # fmt: skip
        grid = ticks.HeightPools(
            np.full(size, np.nan), np.zeros(size, np.int32), np.full(size, np.nan),
            np.zeros(size, np.int64), np.zeros(size, np.int32), keys, slots,
        )  # fmt: skip
        memory = ticks.MemoryPools(np.full(size, -1, np.int8), keys.copy(), slots.copy())
        work = ticks.Scratch(
            np.array([np.nan, 0.0, np.nan]), np.empty((6, 3), np.int64), np.zeros(size, np.uint8),
            np.empty(4, np.int64), np.zeros(6, np.int64),
        )  # fmt: skip
        ticks.map_scans(pts, row_ptr, k, kin, 0, 2, grid, memory, params, work)
    pool_h, pool_k = np.zeros(size), np.ones(size, np.int32)
    outs = (np.empty((2, 2)), np.empty((2, 2), np.int32), np.empty((2, 2), np.bool_),
            np.empty((2, 2)), np.empty((2, 2)))  # fmt: skip
    for mode, min_hits in ((0, 1), (1, 1), (0, 2)):
        params = dense.DenseParams(min_hits, 1, 2, np.ones(9), 1.2, 9.0, mode, 0.02, min_hits > 1)
        dense.dense_terrain(pool_h, pool_k, keys, slots, 2, 0, 0, params, *outs)
    dense.dense_field(pool_h, np.nan, keys, slots, 2, 0, 0, outs[0])
    dense.tile_extents(pool_k, keys, slots, 2)
    dense.dense_field(np.zeros(size, np.int8), -1, keys, slots, 2, 0, 0, np.empty((2, 2), np.int8))
    rows = np.zeros((2, 10))
    live.record_scans(
        rows, 0, np.zeros(1), np.zeros(1), np.zeros(1), np.zeros((1, 6)), 0.0, 0.04, 0
    )
    dst = np.zeros((2, 3))
    ranges = np.array([[1.0, np.nan, 50.0]])
    live.store_scans(dst, 0, ranges, np.ones((1, 3), np.bool_), 30.0)
    live.store_scans(dst, 0, ranges, np.zeros((0, 0), np.bool_), np.inf)
    return time.perf_counter() - start
