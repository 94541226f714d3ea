"""The synthetic scenes of experiments/filter_scores.py: ray-caster known answers, and the
paper's Fig. 4 claim on the seeded static scene."""

from __future__ import annotations

import math

import numpy as np

from experiments.filter_scores import Box, Scene, Walker, fig4_static_mixed, static_scene
from workbench.filters.daf import daf
from workbench.scan import Label


def test_ray_caster_known_answers() -> None:
    scene = Scene(
        objects=(
            Box((2.0, -1.0, 0.0), (3.0, 1.0, 1.0)),
            Walker(start=(0.0, 5.0), velocity=(1.0, 0.0)),
        )
    )
    origin = np.array([[0.0, 0.0, 0.5], [0.0, 0.0, 0.5], [0.0, 0.0, 0.5], [0.0, 0.0, 0.5]])
    s = math.sqrt(0.5)
    direction = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 1.0, 0.0], [-s, 0.0, s]])
    times = np.array([0.0, 0.0, 0.0, 0.0])
    rho, hit = scene.cast(origin, direction, times)
    np.testing.assert_allclose(rho[:3], [2.0, 0.5, 4.8])  # box face, ground, walker (r 0.2)
    assert hit.tolist() == [1, 0, 2, -1]
    assert np.isnan(rho[3])
    # the walker moves: one second later its centre is at x = 1, out of the beam's way
    rho, hit = scene.cast(origin[2:3], direction[2:3], np.array([1.0]))
    assert hit[0] == -1


def test_static_scene_has_mixed_pixels_along_2_degrees_only() -> None:
    block, obstacle, _ = static_scene(0, n_scans=30)
    beams = set(np.nonzero(block.labels == Label.MIXED)[1].tolist())
    assert beams == {int(np.argmin(np.abs(block.angles - np.deg2rad(2.0))))}
    assert obstacle[block.labels == Label.VALID].all()  # every valid hit is the box or a wall
    # cm quantum
    r = block.ranges[np.isfinite(block.ranges)]
    np.testing.assert_allclose(r * 100, np.round(r * 100), atol=1e-6)


def test_fig4_daf_removes_about_98_percent_of_the_mixed_pixels() -> None:
    # PAPER §4, Fig. 4: static, δ = 1 cm, "removes 98 %"; the seeded scene of
    # experiments/filter_scores.py. With the paper's tie rule (Δρ_min = δ is kept) this seed
    # gives 97.4 % (98.5 % with the float rule that also drops exact 1 cm differences).
    block, _, _ = static_scene(0, n_scans=400)
    keep = daf(block.ranges, sigma=0.01)
    mixed = block.labels == Label.MIXED
    assert mixed.sum() > 300
    assert (~keep[mixed]).mean() >= 0.97


def test_fig4_study_reports_its_figures() -> None:
    result = fig4_static_mixed(0, quick=True)
    assert set(result["figures"]) >= {"mixed_removed", "valid_lost", "lambda_2deg_removed"}
    assert result["metrics"]["none"]["valid_lost"] == 0.0
    assert "daf δ=1cm" in result["table"]
