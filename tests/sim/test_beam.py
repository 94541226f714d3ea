"""The beam model's entry points: footprint rays, readings from hits, readings from true ranges
(the one a range source with its own geometry calls), and their agreement."""

from __future__ import annotations

import numpy as np
import pytest

from drivers.sim.beam import (
    ABOVE_MAX,
    N_UNIFORMS,
    NO_ECHO,
    BeamModel,
    draw_randomness,
    footprint_pattern,
    footprint_rays,
    readings_from_hits,
    readings_from_ranges,
    simulate_readings,
)
from drivers.sim.scene import scene_from_mapping
from workbench.scan import Label


@pytest.fixture(scope="module")
def wall_scene():
    return scene_from_mapping(
        {
            "name": "walls",
            "ground": {"extent": [-1.0, 30.0, -10.0, 10.0], "height": -1.0},
            "objects": [
                {"kind": "box", "center": [3.05, -2.0], "size": [0.1, 4.0, 3.0], "z": -0.5},
                {"kind": "box", "center": [6.05, 2.0], "size": [0.1, 4.0, 3.0], "z": -0.5, "reflectivity": 0.05},
            ],
        }
    )  # fmt: skip


def _horizontal(angles_deg):
    a = np.radians(np.asarray(angles_deg, dtype=np.float64))
    n = a.size
    return (
        np.tile([0.0, 0.0, 0.5], (n, 1)),
        np.stack([np.cos(a), np.sin(a), np.zeros(n)], axis=1),
        np.stack([-np.sin(a), np.cos(a), np.zeros(n)], axis=1),
        np.tile([0.0, 0.0, 1.0], (n, 1)),
    )


def test_readings_from_ranges_known_answers() -> None:
    model = BeamModel(sigma0_m=0.0, sigma_per_m=0.0, impulse_rate=0.0, range_10pct_m=200.0)
    true = np.array([1.234, np.nan, np.inf, 90.0, 5.0, 0.003])
    cos = np.array([1.0, 1.0, 1.0, 1.0, 0.01, 1.0])  # beam 4 grazes at 89.4 deg
    uniforms = np.full((6, N_UNIFORMS), 0.5)
    rd = readings_from_ranges(true, model, uniforms, np.zeros(6), cos_incidence=cos, object_id=3)
    np.testing.assert_array_equal(rd.ranges[:1], [1.23])
    assert np.isnan(rd.ranges[1:]).all()
    assert rd.codes.tolist() == [0, NO_ECHO, NO_ECHO, ABOVE_MAX, NO_ECHO, NO_ECHO]
    assert rd.labels.tolist() == [Label.VALID] + [Label.DROPOUT] * 5
    assert rd.object_id.tolist() == [3, -1, -1, 3, 3, 3]
    np.testing.assert_array_equal(rd.true_range[[0, 3]], [1.234, 90.0])
    # noise: sigma0 + sigma_per_m * rho, times the normals given
    noisy = BeamModel(sigma0_m=0.01, sigma_per_m=0.0, impulse_rate=0.0)
    rd = readings_from_ranges(
        np.full(3, 2.0), noisy, np.full((3, N_UNIFORMS), 0.5), np.array([-2.0, 0.0, 1.0])
    )
    np.testing.assert_array_equal(rd.ranges, [1.98, 2.0, 2.01])  # fmt: skip


def test_readings_from_ranges_is_the_centre_ray_model(wall_scene) -> None:
    """A range source that knows only true ranges gets what the simulator gives a one-ray
    footprint: same randomness, same readings, bit for bit."""
    model = BeamModel(footprint_rings=0, impulse_rate=0.01, dropout_rate=0.02)
    angles = np.tile(np.linspace(-60, 60, 241), 20)
    o, d, e1, e2 = _horizontal(angles)
    n = len(o)
    uniforms, normals = draw_randomness(np.random.default_rng(4), n)
    sim = simulate_readings(wall_scene, o, d, e1, e2, np.zeros(n), model, uniforms, normals)
    hits = wall_scene.cast(o, d)
    alone = readings_from_ranges(
        hits.t,
        model,
        uniforms,
        normals,
        cos_incidence=hits.cos_incidence,
        reflectivity=hits.reflectivity,
        object_id=hits.object_id,
    )
    for name in sim._fields:
        np.testing.assert_array_equal(getattr(alone, name), getattr(sim, name), err_msg=name)
    assert {Label.VALID, Label.IMPULSE, Label.DROPOUT} <= set(sim.labels.tolist())


def test_readings_from_hits_takes_footprints_flat_or_by_sub_ray(wall_scene) -> None:
    model = BeamModel(mixed_prob=1.0)
    o, d, e1, e2 = _horizontal(np.linspace(-40, 40, 161))
    n = len(o)
    k = len(footprint_pattern(model.footprint_rings)[1])
    rays = footprint_rays(o, d, e1, e2, model)
    assert rays.shape == (k * n, 6) and rays.dtype == np.float32
    np.testing.assert_array_equal(rays[:n, 3:], d.astype(np.float32))  # sub-ray 0: the centre
    hits = wall_scene.cast_rays(rays, np.zeros(n), repeat=k)
    uniforms, normals = draw_randomness(np.random.default_rng(1), n)
    flat = readings_from_hits(hits, model, uniforms, normals)
    by_ray = readings_from_hits(
        type(hits)(*(np.reshape(a, (k, n)) for a in hits)), model, uniforms, normals
    )
    np.testing.assert_array_equal(flat.ranges, by_ray.ranges)
    # the wall edges at atan(0/3) and atan(0/6) (y = 0) give mixed pixels
    assert (flat.labels == Label.MIXED).any()
    with pytest.raises(ValueError, match=r"7 sub-rays"):
        readings_from_hits(type(hits)(*(a[:-1] for a in hits)), model, uniforms, normals)
    with pytest.raises(ValueError, match=r"uniforms must be \(161, 8\) and normals \(161,\)"):
        readings_from_hits(hits, model, uniforms[:-1], normals)
