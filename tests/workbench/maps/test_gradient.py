"""The 3×3 step of eq. (12) and the obstacle test: known answers, steps, the streaming form."""

from __future__ import annotations

import numpy as np
import pytest

from tests.workbench.maps.synth import step_map
from workbench.maps.analysis import analyse
from workbench.maps.gradient import gradient, gradient_at, is_obstacle
from workbench.maps.smoothing import fill_gaps, smooth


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


@pytest.mark.parametrize("low", [0.0, 0.011, 0.019, 0.021, -0.013])
def test_a_3cm_step_is_not_an_obstacle_and_a_5cm_step_is(low):
    flat = analyse(step_map(low, low + 0.03))
    assert flat.obstacles == []
    assert (flat.layers["memory"] == 0).all()
    step = analyse(step_map(low, low + 0.05))
    assert len(step.obstacles) == 1
    ob = step.obstacles[0]
    # both sides of the step: the columns at x = 0.42 and 0.45 m, all along y
    assert ob["cell_bbox"] == [14, 16, 0, 30]
    assert ob["max_height"] == pytest.approx(low + 0.05)
    assert ob["max_step"] == pytest.approx(0.05)


def test_paper_mode_finds_a_step_from_6cm_and_only_sometimes_between_4_and_6():
    def found(low, high):
        return len(analyse(step_map(low, high), mode="paper").obstacles) > 0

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
