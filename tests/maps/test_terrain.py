"""Terrain (eq. 12), obstacle memory (eq. 13) and segmentation: known answers and oracles."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from workbench.heightmap import HeightMap, fill_gaps, smooth
from workbench.terrain import (
    ObstacleMemory,
    analyse,
    gradient,
    gradient_at,
    is_obstacle,
    segment_obstacles,
)


def test_gradient_known_answer_with_unknown_neighbours_ignored():
    h = np.array([[0.0, 0.0, 0.0], [0.0, 0.05, np.nan], [0.01, 0.0, 0.0]])
    g = gradient(h)
    assert g[1, 1] == pytest.approx(0.05)
    assert g[0, 0] == pytest.approx(0.05)
    assert g[2, 0] == pytest.approx(0.04)  # neighbour (1,1) is 4 cm higher than 0.01
    assert g[2, 2] == pytest.approx(0.05)
    assert np.isnan(g[1, 2])
    lone = gradient(np.array([[np.nan, np.nan], [np.nan, 0.3]]))
    assert lone[1, 1] == 0.0  # no known neighbour: no step


def test_gradient_paper_mode_counts_quanta_with_unknown_as_zero():
    h = np.array([[0.01, 0.05], [np.nan, 0.03]])
    g = gradient(h, mode="paper", quantum=0.02)
    # quanta: 0, 2 / (0), 1 and beyond the array 0
    assert g[0, 0] == pytest.approx(0.04)
    assert g[0, 1] == pytest.approx(0.04)
    assert g[1, 1] == pytest.approx(0.02)  # 1 quantum against 2, 0 and the 0s beyond
    assert np.isnan(g[1, 0])
    with pytest.raises(ValueError, match="mode must be 'metric' or 'paper', got 'x'"):
        gradient(h, mode="x")


def _step_map(low: float, high: float, *, seed: int = 0, noise: float = 0.0) -> HeightMap:
    """A dense field of points: z = low for x < 0.45 m, z = high beyond, 1.2 × 0.9 m."""
    gen = np.random.default_rng(seed)
    x, y = np.meshgrid(np.arange(0.0, 1.2, 0.01) + 0.005, np.arange(0.0, 0.9, 0.01) + 0.005)
    x, y = x.ravel(), y.ravel()
    z = (
        np.where(x < 0.45, low, high) + gen.normal(0, noise, x.size)
        if noise
        else np.where(x < 0.45, low, high)
    )
    hm = HeightMap()
    hm.add_points(np.column_stack([x, y, z]), np.zeros(x.size))
    return hm


@pytest.mark.parametrize("low", [0.0, 0.011, 0.019, 0.021, -0.013])
def test_a_3cm_step_is_not_an_obstacle_and_a_5cm_step_is(low):
    flat = analyse(_step_map(low, low + 0.03))
    assert flat.obstacles == []
    assert (flat.layers["memory"] == 0).all()
    step = analyse(_step_map(low, low + 0.05))
    assert len(step.obstacles) == 1
    ob = step.obstacles[0]
    # both sides of the step: the columns at x = 0.42 and 0.45 m, all along y
    assert ob["cell_bbox"] == [14, 16, 0, 30]
    assert ob["max_height"] == pytest.approx(low + 0.05)
    assert ob["max_step"] == pytest.approx(0.05)


def test_paper_mode_finds_a_step_from_6cm_and_only_sometimes_between_4_and_6():
    def found(low, high):
        return len(analyse(_step_map(low, high), mode="paper").obstacles) > 0

    assert not found(0.01, 0.04)  # 0 → 2 quanta: g = 2, not > 2
    assert found(0.01, 0.07)  # 6 cm: 0 → 3 quanta
    assert found(0.039, 0.09)  # 5.1 cm: 1 → 4 quanta
    assert not found(0.001, 0.051)  # 5 cm: 0 → 2 quanta
    for low in np.linspace(0.0, 0.02, 7):
        assert found(low, low + 0.0601)


def test_is_obstacle_threshold_is_strict():
    g = np.array([0.039, 0.04, 0.0401, np.nan])
    assert is_obstacle(g, 0.04).tolist() == [False, False, True, False]
    assert is_obstacle(np.array([0.04, 0.06]), 0.04, mode="paper").tolist() == [False, True]


@pytest.mark.parametrize("mode", ["metric", "paper"])
@pytest.mark.parametrize("radius", [1, 2])
def test_gradient_at_equals_the_dense_gradient_on_the_filled_map(mode, radius):
    gen = np.random.default_rng(7)
    h = np.round(gen.normal(0, 0.04, (30, 25)), 3)
    h[gen.random(h.shape) < 0.3] = np.nan
    if mode == "paper":
        dense = gradient(h, mode="paper")
    else:
        dense = gradient(fill_gaps(h, smooth(h, radius=radius)))
    p = 2 * radius + 3
    padded = np.pad(h, p, constant_values=np.nan)
    cells = np.argwhere(np.isfinite(h))
    patches = np.stack(
        [
            padded[m + p - p // 2 : m + p + p // 2 + 1, n + p - p // 2 : n + p + p // 2 + 1]
            for m, n in cells
        ]
    )
    sparse = gradient_at(patches, mode=mode, radius=radius)
    assert np.allclose(sparse, dense[cells[:, 0], cells[:, 1]], rtol=0, atol=1e-12)
    with pytest.raises(ValueError, match=r"patches must be \(u, 5, 5\) for radius 1"):
        gradient_at(np.zeros((2, 3, 3)))


# -- eq. (13) ---------------------------------------------------------------------------------


def test_memory_adds_2_per_obstacle_observation_to_9_and_a_free_observation_clears():
    mem = ObstacleMemory()
    m, n = np.array([0, 5]), np.array([0, -7])
    assert mem.values((0, 1, 0, 1)).tolist() == [[-1]]  # unknown
    seen = []
    for _ in range(6):
        mem.observe(m, n, np.array([True, False]))
        seen.append(int(mem.values((0, 1, 0, 1))[0, 0]))
    assert seen == [2, 4, 6, 8, 9, 9]
    assert mem.values((5, 6, -7, -6))[0, 0] == 0
    mem.observe(m[:1], n[:1], np.array([False]))
    assert mem.values((0, 1, 0, 1))[0, 0] == 0
    one = ObstacleMemory(increment=1, cap=3)
    for want in (1, 2, 3, 3):
        one.observe([1], [1], [True])
        assert one.values((1, 2, 1, 2))[0, 0] == want


def test_forgetting_minus_1_per_10s_of_data_time_inside_the_300_window_only():
    mem = ObstacleMemory(forget_period=10.0, forget_window=300)
    robot = (1000, -2000)
    # the window is m 850 … 1149, n −2150 … −1851
    inside = [(850, -2150), (1149, -1851), (1000, -2000), (900, -1900)]
    outside = [(849, -2000), (1150, -2000), (1000, -2151), (1000, -1850), (0, 0)]
    cells = inside + outside
    m = np.array([c[0] for c in cells])
    n = np.array([c[1] for c in cells])
    for _ in range(5):
        mem.observe(m, n, np.ones(len(cells), bool))
    mem.observe([1001], [-2001], [False])  # a free cell inside stays free
    grid = mem.grid

    def values():
        return grid.gather("memory", grid.keys(m, n)).tolist()

    assert mem.advance(100.0, robot) == 0  # starts the data clock
    assert mem.advance(109.999, robot) == 0
    assert values() == [9] * 9
    assert mem.advance(110.0, robot) == 1
    assert values() == [8] * 4 + [9] * 5
    assert mem.advance(135.0, robot) == 2  # 120 and 130 both passed
    assert values() == [6] * 4 + [9] * 5
    assert mem.advance(1000.0, robot) == 87
    assert values() == [0] * 4 + [9] * 5
    assert grid.gather("memory", grid.keys([1001], [-2001]))[0] == 0
    assert grid.gather("memory", grid.keys([1002], [-2001]))[0] == -1  # unknown stays unknown


def test_memory_rejects_bad_parameters():
    with pytest.raises(ValueError, match="increment and cap must be in 1 … 127, got 0, 9"):
        ObstacleMemory(increment=0)
    with pytest.raises(ValueError, match="forget_period must be > 0 s"):
        ObstacleMemory(forget_period=0.0)
    with pytest.raises(ValueError, match=r"2 cells but \(3,\) decisions"):
        ObstacleMemory().observe([0, 1], [0, 1], [True, False, True])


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


def test_analyse_window_equals_whole_map_and_survey_memory():
    hm = _step_map(0.0, 0.05, noise=0.004, seed=2)
    whole = analyse(hm)
    m0, _, n0, _ = whole.meta["cell_bounds"]
    part = analyse(hm, (m0 + 10, m0 + 20, n0 + 3, n0 + 12))
    sl = np.s_[10:20, 3:12]
    for name in ("height", "height_smoothed", "gradient", "memory", "hits", "unknown"):
        assert np.array_equal(part.layers[name], whole.layers[name][sl], equal_nan=True), name
    mem = whole.layers["memory"]
    assert set(np.unique(mem).tolist()) <= {-1, 0, 2}
    assert (mem[whole.layers["unknown"]] == -1).all()
    assert set(whole.layers) == {
        "height",
        "height_smoothed",
        "gradient",
        "memory",
        "hits",
        "last_hit",
        "unknown",
    }
    assert math.isclose(whole.cell, 0.03)


def test_repeated_observations_in_one_call_equal_one_by_one():
    gen = np.random.default_rng(9)
    keys_m = gen.integers(0, 6, 300)
    keys_n = gen.integers(0, 3, 300)
    obst = gen.random(300) < 0.7
    together = ObstacleMemory()
    apart = ObstacleMemory()
    together.observe(np.array([0, 1]), np.array([0, 0]), np.array([True, True]))
    apart.observe(np.array([0, 1]), np.array([0, 0]), np.array([True, True]))
    together.observe(keys_m, keys_n, obst)
    for m, n, o in zip(keys_m, keys_n, obst, strict=True):
        apart.observe(np.array([m]), np.array([n]), np.array([o]))
    assert np.array_equal(together.values((0, 6, 0, 3)), apart.values((0, 6, 0, 3)))


def test_min_hits_keeps_a_lone_low_point_out_of_the_gradient():
    gen = np.random.default_rng(4)
    x, y = gen.uniform(0, 0.3, 3000), gen.uniform(0, 0.3, 3000)
    ground = np.column_stack([x, y, np.full(x.size, 0.01)])
    lone = np.array([[0.315, 0.15, -0.035]])  # one point 4.5 cm lower, in a new cell
    for min_hits, expected in ((1, 1), (2, 0)):
        hm = HeightMap(min_hits=min_hits)
        hm.add_points(np.vstack([ground, lone]), 0.0)
        layers = analyse(hm)
        assert len(layers.obstacles) == expected, min_hits
        assert layers.layers["memory"][10, 5] == (-1 if min_hits == 2 else 2)
    hm = HeightMap(min_hits=2)
    hm.add_points(
        np.vstack([ground, lone, lone + np.array([[0.001, 0.0, 0.07]])]), 0.0
    )  # a second point
    assert len(analyse(hm).obstacles) == 0  # max of the two is 3.5 cm up: no 4 cm step
    with pytest.raises(ValueError, match="min_hits must be an integer >= 1, got 0"):
        HeightMap(min_hits=0)
