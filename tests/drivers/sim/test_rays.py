"""The LMS291 beam model: geometry against eq. (1)-(6), mixed pixels at edges, noise, impulses,
dropouts and their codes, quantisation."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drivers.sim.beam import (
    ABOVE_MAX,
    DAZZLE,
    N_UNIFORMS,
    NO_ECHO,
    BeamModel,
    footprint_pattern,
    quantise,
    simulate_readings,
)
from drivers.sim.rays import beam_rays
from drivers.sim.scene import scene_from_mapping
from workbench.geometry import Mount, robot_to_world, scan_to_robot
from workbench.scan import Label


@pytest.fixture(scope="module")
def edge_scene():
    """A panel whose edge is at y = 0 (x = 2 m) in front of a far wall at x = 5 m."""
    return scene_from_mapping(
        {
            "name": "edge",
            "ground": {"extent": [-1.0, 8.0, -4.0, 4.0], "height": -1.0},
            "objects": [
                {"kind": "box", "name": "panel", "center": [2.05, -1.0], "size": [0.1, 2.0, 3.0], "z": -0.5},
                {"kind": "box", "name": "far", "center": [5.05, 0.0], "size": [0.1, 6.0, 3.0], "z": -0.5},
                {"kind": "box", "name": "dark", "center": [4.0, 2.5], "size": [0.1, 0.5, 3.0], "z": -0.5, "reflectivity": 0.01},
            ],
        }
    )  # fmt: skip


def _horizontal(angles_deg: np.ndarray, z: float = 0.5):
    a = np.radians(np.asarray(angles_deg, dtype=np.float64))
    n = a.size
    origins = np.tile([0.0, 0.0, z], (n, 1))
    dirs = np.stack([np.cos(a), np.sin(a), np.zeros(n)], axis=1)
    across = np.stack([-np.sin(a), np.cos(a), np.zeros(n)], axis=1)
    normal = np.tile([0.0, 0.0, 1.0], (n, 1))
    return origins, dirs, across, normal


def _simulate(scene, angles_deg, model, *, repeats=1, seed=0, z=0.5):
    o, d, e1, e2 = _horizontal(np.tile(angles_deg, repeats), z)
    rng = np.random.default_rng(seed)
    n = len(o)
    return simulate_readings(
        scene, o, d, e1, e2, np.zeros(n), model, rng.random((n, N_UNIFORMS)), rng.standard_normal(n)
    )


def test_quantisation_is_exactly_rint_over_the_unit() -> None:
    rng = np.random.default_rng(3)
    r = rng.uniform(0.0, 80.0, 10000)
    cm = quantise(r, "cm")
    np.testing.assert_array_equal(cm, np.rint(r * 100) / 100)
    np.testing.assert_array_equal(quantise(r, "mm"), np.rint(r * 1000) / 1000)
    # the device sends rint(q * 100); the client decodes value / 100.0: the same float
    values = np.rint(cm * 100).astype(np.int64)
    np.testing.assert_array_equal(values / 100.0, cm)
    with pytest.raises(ValueError, match="units must be 'cm' or 'mm', got 'm'"):
        quantise(r, "m")


def test_beam_rays_follow_the_geometry_of_eq_1_to_6() -> None:
    rng = np.random.default_rng(5)
    n = 500
    angles = rng.uniform(-math.pi / 2, math.pi / 2, n)
    pan = rng.uniform(-2.5, 2.5, n)
    tilt = rng.uniform(-0.87, 0.26, n)
    pose = np.column_stack(
        [rng.normal(0, 5, (n, 3)), rng.uniform(-3, 3, n), rng.uniform(-0.2, 0.2, (n, 2))]
    )
    rho = rng.uniform(0.5, 30.0, n)
    mount = Mount(d0=0.8, d1=0.025, d2=0.075)
    o, d, e1, e2 = beam_rays(angles, pan, tilt, pose, mount)
    # reference: eq. (1)-(3) then (5)-(6), one reading at a time
    expected = np.array(
        [
            robot_to_world(scan_to_robot(rho[i : i + 1, None], angles[i : i + 1], pan[i], tilt[i], mount), pose[i])[0, 0]
            for i in range(n)
        ]
    )  # fmt: skip
    np.testing.assert_allclose(o + rho[:, None] * d, expected, atol=1e-9)
    for v in (d, e1, e2):
        np.testing.assert_allclose(np.linalg.norm(v, axis=1), 1.0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("ij,ij->i", d, e1), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("ij,ij->i", d, e2), 0.0, atol=1e-12)
    np.testing.assert_allclose(np.einsum("ij,ij->i", e1, e2), 0.0, atol=1e-12)


def test_footprint_pattern() -> None:
    for rings, k in ((0, 1), (1, 7), (2, 19), (3, 37)):
        off, w = footprint_pattern(rings)
        assert off.shape == (k, 2) and w.shape == (k,)
        assert (np.hypot(*off.T) < 1).all() and w[0] == 1.0
        np.testing.assert_allclose(off.mean(axis=0), 0.0, atol=1e-12)  # symmetric: no bias


def test_every_straddled_edge_gives_scattered_mixed_pixels_between_the_surfaces(edge_scene) -> None:
    model = BeamModel(mixed_prob=1.0, impulse_rate=0.0)
    angles = np.linspace(-0.6, 0.6, 49)  # the panel edge is at 0 deg (x = 2 m, y = 0)
    repeats = 200
    rd = _simulate(edge_scene, angles, model, repeats=repeats, seed=11)
    labels = rd.labels.reshape(repeats, -1)
    ranges = rd.ranges.reshape(repeats, -1)
    # the outer sub-ray ring reaches 0.23 deg from the centre at 2 m: beams within 0.1 deg of
    # the edge straddle it, beams beyond 0.35 deg see one surface only
    straddle = np.abs(angles) <= 0.1
    clear = np.abs(angles) >= 0.35
    # every straddling direction gives mixed pixels (those whose value falls within the noise
    # of one surface are that surface's readings: label valid)
    mixed_share = (labels == Label.MIXED).mean(axis=0)
    assert (mixed_share[straddle] > 0.1).all() and mixed_share[straddle].mean() > 0.5
    assert (mixed_share[clear] == 0).all()
    sigma = model.sigma(np.array([2.0, 5.0]), 0.5)
    m = labels == Label.MIXED
    values = ranges[m]
    assert (values > 2.0 + 3 * sigma[0]).all() and (values < 5.0 - 3 * sigma[1]).all()
    # a large scatter from scan to scan in each straddling direction
    for j in np.flatnonzero(straddle):
        col = ranges[labels[:, j] == Label.MIXED, j]
        assert col.std() > 0.3
    # valid readings lie on one of the two surfaces
    valid = labels == Label.VALID
    secant = 1.0 / np.cos(np.radians(angles))[None, :]
    off = np.minimum(np.abs(ranges - 2.0 * secant), np.abs(ranges - 5.0 * secant))
    assert (off[valid] < 4.5 * sigma[1] + 0.005).all()


def test_centre_ray_only_has_no_mixed_pixels(edge_scene) -> None:
    rd = _simulate(edge_scene, np.linspace(-0.6, 0.6, 49), BeamModel(footprint_rings=0), repeats=20)
    assert not (rd.labels == Label.MIXED).any()


def test_range_noise_matches_sigma(edge_scene) -> None:
    model = BeamModel(impulse_rate=0.0, units="mm")
    rd = _simulate(edge_scene, np.full(4000, 5.0), model, seed=2)  # far wall, 5 m / cos 5°
    true = 5.0 / math.cos(math.radians(5.0))
    ok = rd.labels == Label.VALID
    assert ok.mean() > 0.99
    err = rd.ranges[ok] - true
    expected = float(model.sigma(true, 0.5))
    assert abs(err.mean()) < 0.1 * expected
    assert err.std() == pytest.approx(expected, rel=0.08)
    np.testing.assert_allclose(rd.true_range, true, atol=1e-5)


def test_impulse_noise_rate_and_values(edge_scene) -> None:
    model = BeamModel(impulse_rate=0.05)
    rd = _simulate(edge_scene, np.full(20000, 5.0), model, seed=4)
    imp = rd.labels == Label.IMPULSE
    assert imp.mean() == pytest.approx(0.05, abs=0.006)
    assert (rd.ranges[imp] >= model.min_range_m - 0.005).all()
    assert (rd.ranges[imp] <= rd.true_range[imp] + 0.005).all()
    assert (rd.codes[imp] == 0).all()


def test_dropouts_and_their_codes(edge_scene) -> None:
    model = BeamModel(impulse_rate=0.0)
    # nothing there: no echo
    up = simulate_readings(
        edge_scene,
        *_horizontal([180.0]),
        np.zeros(1),
        model,
        np.zeros((1, N_UNIFORMS)),
        np.zeros(1),
    )
    assert up.labels[0] == Label.DROPOUT and up.codes[0] == NO_ECHO and np.isnan(up.ranges[0])
    # too little reflectivity for the range: the 1 % target at 4.7 m drops, the 50 % wall at
    # 5.1 m does not (with a detection range of 4 m at 10 %)
    weak = BeamModel(impulse_rate=0.0, range_10pct_m=4.0)
    dark = _simulate(edge_scene, np.full(500, math.degrees(math.atan2(2.5, 3.95))), weak, seed=1)
    bright = _simulate(edge_scene, np.full(500, 10.0), weak, seed=1)
    assert np.nanmax(dark.true_range) == pytest.approx(math.hypot(2.5, 3.95), abs=1e-3)
    assert (dark.labels == Label.DROPOUT).mean() > 0.95 and (
        dark.codes[dark.labels == Label.DROPOUT] == NO_ECHO
    ).all()
    assert (bright.labels == Label.DROPOUT).mean() < 0.05
    # grazing incidence on the ground: beams 3 deg below the horizon meet it at 87 deg
    o, d, e1, e2 = _horizontal(np.zeros(300), z=-0.9)
    o[:, 1] = 1.0  # clear of the panel; the ground (z = -1) is 1.9 m ahead
    d = np.tile([math.cos(math.radians(3)), 0.0, -math.sin(math.radians(3))], (300, 1))
    e2 = np.tile([math.sin(math.radians(3)), 0.0, math.cos(math.radians(3))], (300, 1))
    rng = np.random.default_rng(0)
    graze = simulate_readings(
        edge_scene,
        o,
        d,
        e1,
        e2,
        np.zeros(300),
        model,
        rng.random((300, N_UNIFORMS)),
        rng.standard_normal(300),
    )
    assert (graze.labels == Label.DROPOUT).mean() > 0.95
    # beyond the maximum range of the mm mode (8.182 m): above maximum
    wall_10m = scene_from_mapping(
        {"name": "w", "ground": {"extent": [-1.0, 12.0, -2.0, 2.0], "height": -1.0},
         "objects": [{"kind": "wall", "start": [10.0, -2.0], "end": [10.0, 2.0], "height": 3.0}]}
    )  # fmt: skip
    far = _simulate(wall_10m, np.full(100, 1.0), BeamModel(units="mm", impulse_rate=0.0), seed=3)
    assert (far.codes == ABOVE_MAX).all() and (far.labels == Label.DROPOUT).all()
    assert (far.true_range > 8.183).all()
    # dazzle and random dropouts at their rates
    daz = _simulate(
        edge_scene,
        np.full(10000, 5.0),
        BeamModel(impulse_rate=0.0, dazzle_rate=0.03, dropout_rate=0.02),
        seed=5,
    )
    assert (daz.codes == DAZZLE).mean() == pytest.approx(0.03 * 0.98, abs=0.006)
    assert (daz.codes == NO_ECHO).mean() == pytest.approx(0.02, abs=0.005)
    assert ((daz.codes != 0) == np.isnan(daz.ranges)).all()


def test_beam_model_config_errors() -> None:
    from workbench.schema import ConfigError, from_mapping

    with pytest.raises(
        ConfigError,
        match=r"scene\.toml: lidar\.impulse_rate: out of range: got 2\.0, must be <= 1\.0",
    ):
        from_mapping({"impulse_rate": 2.0}, BeamModel, source="scene.toml", prefix="lidar")
    with pytest.raises(ConfigError, match=r"lidar\.footprint: unknown key"):
        from_mapping({"footprint": 2}, BeamModel, source="scene.toml", prefix="lidar")
