"""The tiles the maps live in: keys, growth, dense windows."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.maps.tiles import TileGrid


def test_tile_grid_keys_round_trip_and_dense():
    grid = TileGrid({"v": (np.int16, -1)}, tile=8)
    m = np.array([-17, -1, 0, 7, 8, 100, -100])
    n = np.array([5, -9, 0, -8, 7, -3, 44])
    keys = grid.keys(m, n)
    mm, nn = grid.cells(keys)
    assert mm.tolist() == m.tolist() and nn.tolist() == n.tolist()
    for (tile_key, sl), want in zip(grid.groups(np.sort(keys)), [1] * 7, strict=False):
        arr = grid.tile_arrays(tile_key)
        arr["v"][grid.local(np.sort(keys)[sl])] = want
    dense = grid.dense("v", -100, 101, -10, 45)
    assert dense.shape == (201, 55)
    assert dense.sum() == 7 * 1 + (-1) * (201 * 55 - 7)
    assert dense[-17 + 100, 5 + 10] == 1 and dense[0 + 100, 1 + 10] == -1
    assert grid.gather("v", np.array([[keys[0], grid.keys([3], [3])[0]]])).tolist() == [[1, -1]]
    with pytest.raises(ValueError, match="power of two"):
        TileGrid({"v": (np.int8, 0)}, tile=48)
