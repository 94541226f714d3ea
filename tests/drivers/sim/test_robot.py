"""The simulated robot: path timing, attitude from the ground, odometry noise."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drivers.sim.robot import OdometryConfig, PathConfig, Robot, load_path
from drivers.sim.scene import scene_from_mapping
from workbench.geometry import pose_matrix
from workbench.resources import CONFIG_DIR
from workbench.schema import ConfigError

EXACT = OdometryConfig(model="none")


def test_straight_run_known_answers() -> None:
    bot = Robot(
        PathConfig(start=(1.0, 2.0), heading_deg=90.0, distance_m=3.0, odometry=EXACT), speed=0.25
    )
    assert bot.duration == pytest.approx(12.0) and bot.length == pytest.approx(3.0)
    pose = bot.true_pose(np.array([-1.0, 0.0, 4.0, 12.0, 20.0]))
    np.testing.assert_allclose(pose[:, 0], 1.0, atol=1e-12)
    np.testing.assert_allclose(pose[:, 1], [2.0, 2.0, 3.0, 5.0, 5.0])
    np.testing.assert_allclose(pose[:, 3], math.pi / 2)
    np.testing.assert_allclose(pose[:, [2, 4, 5]], 0.0)
    np.testing.assert_allclose(bot.speed_at(np.array([1.0, 13.0])), [0.25, 0.0])


def test_waypoints_turn_on_the_spot() -> None:
    path = PathConfig(
        waypoints=((0.0, 0.0), (2.0, 0.0), (2.0, 1.0)), turn_rate_deg_s=45.0, odometry=EXACT
    )
    bot = Robot(path, speed=0.5)
    # 4 s along x, 2 s turning 90 deg at 45 deg/s, 2 s along y
    assert bot.duration == pytest.approx(8.0)
    pose = bot.true_pose(np.array([4.0, 5.0, 6.0, 7.0]))
    np.testing.assert_allclose(pose[:, :2], [[2, 0], [2, 0], [2, 0], [2, 0.5]], atol=1e-12)
    np.testing.assert_allclose(np.degrees(pose[:, 3]), [0.0, 45.0, 90.0, 90.0])


def test_attitude_from_the_ground_matches_eq_5_and_6() -> None:
    # a tilted plane z = 0.10 x + 0.05 y: the robot's z axis must be the plane's normal
    scene = scene_from_mapping(
        {"name": "slope", "ground": {"kind": "heightfield", "extent": [-5.0, 5.0, -5.0, 5.0],
                                     "formula": "0.10*x + 0.05*y", "cell_m": 0.25}}
    )  # fmt: skip
    for heading in (0.0, 30.0, 135.0, -100.0):
        bot = Robot(
            PathConfig(start=(0.5, -0.5), heading_deg=heading, distance_m=1.0, odometry=EXACT),
            scene,
        )
        pose = bot.true_pose(np.array([1.0]))[0]
        assert pose[2] == pytest.approx(0.10 * pose[0] + 0.05 * pose[1], abs=1e-4)
        m = pose_matrix(pose)
        normal = np.array([-0.10, -0.05, 1.0]) / np.linalg.norm([-0.10, -0.05, 1.0])
        np.testing.assert_allclose(m[:3, 2], normal, atol=1e-6)
        forward = np.array([math.cos(math.radians(heading)), math.sin(math.radians(heading))])
        assert math.degrees(pose[4]) == pytest.approx(
            math.degrees(math.atan(0.10 * forward[0] + 0.05 * forward[1])), abs=1e-3
        )


def test_climbing_the_ramp() -> None:
    scene = scene_from_mapping(
        {"name": "r", "ground": {"extent": [-5.0, 5.0, -5.0, 5.0]},
         "objects": [{"kind": "ramp", "center": [1.0, 0.0], "size": [3.0, 1.0, 0.3]}]}
    )  # fmt: skip
    bot = Robot(PathConfig(start=(-2.0, 0.0), distance_m=4.0, odometry=EXACT), scene, speed=0.5)
    pose = bot.true_pose(np.array([0.0, 6.0]))  # on the flat; all four wheels on the slope
    assert pose[0, 4] == pytest.approx(0.0, abs=1e-9)
    assert pose[1, 4] == pytest.approx(math.atan(0.3 / 3.0), abs=1e-4)
    assert pose[1, 2] == pytest.approx(0.1 * (1.0 + 0.5), abs=1e-4)  # x = 1 m, 1.5 m up the slope
    assert pose[1, 5] == pytest.approx(0.0, abs=1e-6)


def test_odometry_noise_is_seeded_and_drifts() -> None:
    path = load_path(CONFIG_DIR / "paths" / "yard.toml")
    a = Robot(path, seed=1)
    b = Robot(path, seed=1)
    c = Robot(path, seed=2)
    t = np.linspace(0.0, a.duration, 200)
    np.testing.assert_array_equal(a.odometry_pose(t), b.odometry_pose(t))
    assert not np.array_equal(a.odometry_pose(t), c.odometry_pose(t))
    err = np.linalg.norm(a.odometry_pose(t)[:, :2] - a.true_pose(t)[:, :2], axis=1)
    assert err[0] == 0.0 and 0.0 < err[-1] < 0.2  # 13 m at 0.5 % scale error: ~ 7 cm
    exact = Robot(PathConfig(**{**path.__dict__, "odometry": EXACT}))
    np.testing.assert_array_equal(exact.odometry_pose(t), exact.true_pose(t))


def test_path_config_errors(tmp_path) -> None:
    bad = tmp_path / "p.toml"
    bad.write_text("waypoints = [[0.0, 0.0], [0.0, 0.0]]\n")
    with pytest.raises(ConfigError, match=r"p\.toml: waypoints: consecutive waypoints must differ"):
        load_path(bad)
    bad.write_text("speed_m_s = 3.0\n")
    with pytest.raises(
        ConfigError, match=r"p\.toml: speed_m_s: out of range: got 3\.0, must be <= 1\.5"
    ):
        load_path(bad)
    bad.write_text("[odometry]\nmodel = 'perfect'\n")
    with pytest.raises(
        ConfigError, match=r"p\.toml: odometry\.model: expected one of 'none', 'gaussian'"
    ):
        load_path(bad)
