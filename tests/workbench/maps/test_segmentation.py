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


def _yard() -> tuple[np.ndarray, np.ndarray]:
    """A 40 × 30 known map (1 m cells): a wall along the top edge, a long wall inside, three
    objects of 9, 4 and 2 cells and a one-cell speck."""
    memory = np.zeros((40, 30), np.int8)
    heights = np.zeros((40, 30))
    memory[:, 29] = 9  # wall along the edge of the mapped area
    memory[5:35, 15] = 9  # 30 m interior wall: longer than wall_length
    memory[20:23, 5:8] = 4  # 9-cell object, 10 cm
    heights[20:23, 5:8] = 0.10
    memory[30:32, 2:4] = 4  # 4-cell object, 40 cm
    heights[30:32, 2:4] = 0.40
    memory[8, 8:10] = 2  # 2 cells
    heights[8, 8:10] = 0.2
    memory[12, 3] = 2  # a speck
    return memory, heights


def test_min_cells_drops_small_components_and_boundary_goes_last():
    memory, heights = _yard()
    obs = segment_obstacles(memory, heights, cell=1.0, wall_length=20.0, min_cells=3)
    assert [o["id"] for o in obs] == [1, 2, 3, 4]
    assert [o["kind"] for o in obs] == ["object", "object", "boundary", "boundary"]
    # objects largest footprint first, then the boundary pieces largest first
    assert [o["cells"] for o in obs] == [9, 4, 40, 30]
    every = segment_obstacles(memory, heights, cell=1.0, wall_length=20.0, min_cells=1)
    assert [o["cells"] for o in every if o["kind"] == "object"] == [9, 4, 2, 1]
    # a 20 m wall_length makes the 30 m interior wall boundary; 40 m leaves it an object
    inner = segment_obstacles(memory, heights, cell=1.0, wall_length=40.0, min_cells=3)
    assert [(o["kind"], o["cells"]) for o in inner] == [
        ("object", 30),
        ("object", 9),
        ("object", 4),
        ("boundary", 40),
    ]


def test_reference_orders_objects_nearest_first_with_distances():
    memory, heights = _yard()
    # robot at (31, 10): the 4-cell object [30, 32) × [2, 4) is 6 m away, the 9-cell one
    # [20, 23) × [5, 8) is sqrt(8² + 2²) m away
    obs = segment_obstacles(
        memory, heights, cell=1.0, wall_length=20.0, min_cells=3, reference=(31.0, 10.0)
    )
    assert [o["cells"] for o in obs if o["kind"] == "object"] == [4, 9]
    assert obs[0]["distance_m"] == 6.0
    assert obs[1]["distance_m"] == pytest.approx(np.hypot(8.0, 2.0))
    # a route: its nearest point counts; a point inside an object is at distance 0
    route = np.array([[0.5, 0.5], [21.5, 6.5]])
    first = segment_obstacles(
        memory, heights, cell=1.0, wall_length=20.0, min_cells=3, reference=route
    )[0]
    assert first["cells"] == 9 and first["distance_m"] == 0.0


def test_edge_band_is_measured_from_the_known_area():
    memory = np.full((20, 20), -1, np.int8)
    memory[5:15, 5:15] = 0  # the mapped area is the middle
    memory[6, 9:11] = 3  # 1 cell inside its edge
    memory[10, 9:11] = 3  # 5 cells inside
    heights = np.zeros(memory.shape)
    obs = segment_obstacles(memory, heights, cell=0.1, edge_band=0.2)
    assert [(o["kind"], o["cell_bbox"][0]) for o in obs] == [("object", 10), ("boundary", 6)]
    obs = segment_obstacles(memory, heights, cell=0.1, edge_band=0.1)
    assert [o["kind"] for o in obs] == ["object", "object"]


def test_the_map_pipeline_default_minimum_is_four_cells():
    from workbench.maps import MapConfig, load_map_config
    from workbench.resources import CONFIG_DIR

    assert MapConfig().obstacles.min_cells == 4
    assert load_map_config(CONFIG_DIR / "maps" / "default.toml").obstacles.min_cells == 4
