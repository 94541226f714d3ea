"""Every layer at once: windows equal the whole map, the survey memory, min_hits."""

from __future__ import annotations

import math

import numpy as np
import pytest

from tests.workbench.maps.synth import step_map
from workbench.maps.analysis import analyse
from workbench.maps.heightmap import HeightMap


def test_analyse_window_equals_whole_map_and_survey_memory():
    hm = step_map(0.0, 0.05, noise=0.004, seed=2)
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
        "avoidance",
        "hits",
        "last_hit",
        "unknown",
    }
    assert math.isclose(whole.cell, 0.03)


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
