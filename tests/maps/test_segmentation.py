"""Obstacle segmentation: known answers and JSON."""

from __future__ import annotations

import json

import numpy as np
import pytest

from workbench.maps.segmentation import segment_obstacles

# -- segmentation ----------------------------------------------------------------------------


def test_segment_obstacles_known_answer_and_json():
    memory = np.full((6, 8), 0, np.int8)
    memory[0, :] = -1
    memory[1:3, 1:3] = [[2, 4], [9, 2]]
    memory[4, 6] = 1
    memory[5, 7] = 3  # diagonal neighbour of (4, 6): one obstacle with 8-connectivity
    heights = np.zeros((6, 8))
    heights[1:3, 1:3] = [[0.05, 0.12], [np.nan, 0.07]]
    heights[4, 6], heights[5, 7] = 0.2, 0.3
    hits = np.ones((6, 8), np.int32)
    obs = segment_obstacles(memory, heights, origin=(-1.0, 2.0), cell=0.5, hits=hits)
    assert [o["id"] for o in obs] == [1, 2]
    a, b = obs
    assert a["cells"] == 4 and a["area_m2"] == 1.0
    assert a["bbox"] == [-0.5, 2.5, 0.5, 3.5]
    assert a["cell_bbox"] == [1, 3, 1, 3]
    assert a["centroid"] == [0.0, 3.0]
    assert a["max_height"] == 0.12 and a["min_height"] == 0.05
    assert a["memory"] == 9 and a["hits"] == 4
    assert b["cells"] == 2 and b["memory"] == 3 and b["max_height"] == 0.3
    assert json.loads(json.dumps(obs)) == obs
    four = segment_obstacles(memory, heights, connectivity=4)
    assert len(four) == 3
    big = segment_obstacles(memory, heights, min_cells=3)
    assert [o["cells"] for o in big] == [4] and big[0]["id"] == 1
    assert segment_obstacles(np.zeros((3, 3)), np.zeros((3, 3))) == []
    with pytest.raises(ValueError, match="connectivity must be 4 or 8, got 6"):
        segment_obstacles(memory, heights, connectivity=6)
