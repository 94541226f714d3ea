"""Obstacle memory (eq. 13): known answers, forgetting, and the fast form against the reference."""

from __future__ import annotations

import numpy as np
import pytest

from tests.workbench.maps.synth import step_map
from workbench.maps.analysis import analyse
from workbench.maps.memory import UNKNOWN, ObstacleMemory, reference_cell, step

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


# -- the fast form against the one-cell reference -----------------------------------------------


@pytest.mark.parametrize(
    ("seed", "increment", "cap"), [(0, 2, 9), (1, 1, 3), (2, 3, 9), (3, 2, 2), (4, 5, 3)]
)
def test_memory_equals_the_one_cell_reference_on_random_event_sequences(seed, increment, cap):
    """ObstacleMemory (closed form over batches, repeated cells, forgetting on the data clock in
    a window) against `reference_cell`, a plain loop over each cell's events."""
    gen = np.random.default_rng(seed)
    robot = (2, 2)  # the 5 × 5 window: cells 0 … 4 on both axes
    mem = ObstacleMemory(increment=increment, cap=cap, forget_period=10.0, forget_window=5, tile=4)
    span = range(-2, 8)  # cells inside and outside the window, across tiles
    events: dict[tuple[int, int], list[str]] = {(m, n): [] for m in span for n in span}
    t = 100.0
    assert mem.advance(t, robot) == 0
    for _ in range(300):
        if gen.random() < 0.25:
            t += float(gen.uniform(0.0, 25.0))  # none, one or two periods
            for _ in range(mem.advance(t, robot)):
                for m, n in events:
                    if 0 <= m < 5 and 0 <= n < 5:
                        events[(m, n)].append("forget")
        else:
            k = int(gen.integers(1, 60))
            m = gen.integers(-2, 8, k)
            n = gen.integers(-2, 8, k)
            obstacle = gen.random(k) < gen.uniform(0.2, 0.95)
            if gen.random() < 0.5:  # in cell order, as the pipeline passes them
                order = np.argsort(mem.grid.keys(m, n), kind="stable")
                m, n, obstacle = m[order], n[order], obstacle[order]
            mem.observe(m, n, obstacle)
            for mi, ni, oi in zip(m.tolist(), n.tolist(), obstacle.tolist(), strict=True):
                events[(mi, ni)].append("obstacle" if oi else "free")
        got = mem.values((-2, 8, -2, 8))
        want = np.array(
            [
                [reference_cell(events[(m, n)], increment=increment, cap=cap) for n in span]
                for m in span
            ]
        )
        assert np.array_equal(got, want)
    assert {"forget", "obstacle", "free"} <= {e for ev in events.values() for e in ev}
    assert (got >= 1).any() and (got == 0).any()


@pytest.mark.parametrize(("increment", "cap"), [(2, 9), (1, 3), (5, 3), (9, 9)])
def test_step_is_the_reference_rule_for_every_value(increment, cap):
    values = np.arange(-1, cap + 1)
    for obstacle in (True, False):
        got = step(values, np.full(values.shape, obstacle), increment=increment, cap=cap)
        want = [
            reference_cell(
                ["obstacle" if obstacle else "free"], increment=increment, cap=cap, value=v
            )
            for v in values.tolist()
        ]
        assert got.dtype == np.int8
        assert got.tolist() == want


def test_reference_cell_known_answers_and_unknown_event():
    assert reference_cell([]) == UNKNOWN
    assert reference_cell(["obstacle"] * 3 + ["forget"] * 2) == 4
    assert reference_cell(["obstacle"] * 9 + ["forget"] * 20) == 0  # down to 0, not below
    assert reference_cell(["free", "obstacle"], increment=1) == 1
    assert reference_cell(["forget", "forget"]) == UNKNOWN  # unknown stays unknown
    with pytest.raises(ValueError, match="unknown event 'seen'"):
        reference_cell(["seen"])


def test_survey_memory_is_one_step_of_the_rule_capped():
    # the survey path observes every seen cell once: min(increment, cap) where g > threshold
    layers = analyse(step_map(0.0, 0.05), increment=5, cap=3)
    assert set(np.unique(layers.layers["memory"]).tolist()) == {0, 3}
    default = analyse(step_map(0.0, 0.05))
    assert set(np.unique(default.layers["memory"]).tolist()) == {0, 2}
    assert np.array_equal(default.layers["memory"] == 2, layers.layers["memory"] == 3)
