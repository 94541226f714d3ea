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


def _edge_hits(n: int):
    """n footprints of 7 sub-rays: the centre and two more on a panel at 2 m (object 1), four
    on a wall at 5 m (object 2), head-on."""
    from drivers.sim.raycast import Hits

    t = np.array([2.0, 2.0, 2.0, 5.0, 5.0, 5.0, 5.0])[:, None].repeat(n, axis=1)
    obj = np.array([1, 1, 1, 2, 2, 2, 2], np.int32)[:, None].repeat(n, axis=1)
    return Hits(t=t, object_id=obj, cos_incidence=np.ones_like(t), reflectivity=np.ones_like(t))


def test_uniform_mixed_values_lie_uniformly_between_the_surfaces() -> None:
    n = 101
    u = np.linspace(0.0, 1.0, n)
    uniforms = np.full((n, N_UNIFORMS), 0.5)
    uniforms[:, 0] = 0.0  # every edge footprint mixes
    uniforms[:, 1] = u
    quiet = {"sigma0_m": 0.0, "sigma_per_m": 0.0, "impulse_rate": 0.0, "mixed_prob": 1.0}
    flat = readings_from_hits(
        _edge_hits(n), BeamModel(mixed_value="uniform", **quiet), uniforms, np.zeros(n)
    )
    np.testing.assert_allclose(flat.fg, 2.0)
    np.testing.assert_allclose(flat.bg, 5.0)
    np.testing.assert_allclose(flat.ranges, np.rint((2.0 + 3.0 * u) * 100) / 100, atol=1e-12)
    assert (flat.labels[(u > 0.01) & (u < 0.99)] == Label.MIXED).all()
    # the default draws around the far part's share of the echo energy (far: 4 weaker sub-rays
    # at 5 m): the same uniforms give values nearer the panel
    energy = readings_from_hits(_edge_hits(n), BeamModel(**quiet), uniforms, np.zeros(n))
    assert np.median(energy.ranges) < np.median(flat.ranges) - 0.5


def test_impulses_before_the_target_or_anywhere() -> None:
    n = 3
    true = np.full(n, 2.0)
    uniforms = np.full((n, N_UNIFORMS), 0.5)
    uniforms[:, 3] = 0.0  # every reading an impulse
    uniforms[:, 4] = [0.0, 0.5, 0.9]
    common = {"impulse_rate": 0.5, "min_range_m": 0.3, "impulse_max_m": 20.0}
    before = readings_from_ranges(true, BeamModel(**common), uniforms, np.zeros(n))
    anywhere = readings_from_ranges(
        true, BeamModel(impulse_range="anywhere", **common), uniforms, np.zeros(n)
    )
    np.testing.assert_allclose(before.ranges, [0.3, 1.15, 1.83])  # 0.3 + u (2.0 - 0.3)
    np.testing.assert_allclose(anywhere.ranges, [0.3, 10.15, 18.03])  # 0.3 + u (20 - 0.3)
    assert (before.labels == Label.IMPULSE).all() and (anywhere.labels == Label.IMPULSE).all()
