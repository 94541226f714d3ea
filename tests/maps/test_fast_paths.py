"""Oracles for the map pipeline's fast paths: each equals the slower, obviously-correct form it
replaced, on random data."""

from __future__ import annotations

import numpy as np
import pytest

from drivers.lms2xx.timing import beam_layout
from workbench.geometry import Mount, robot_to_world
from workbench.pipeline import _pose_apply, deskewed_points


@pytest.mark.parametrize("level", [True, False])
def test_pose_apply_equals_robot_to_world_of_the_interpolated_pose(level):
    gen = np.random.default_rng(11)
    k = 2000
    robot = gen.normal(0.0, 3.0, (k, 3))
    pose1 = np.zeros((k, 6))
    pose1[:, :3] = gen.normal(0.0, 50.0, (k, 3))
    pose1[:, 3] = gen.uniform(-np.pi, np.pi, k)
    if not level:
        pose1[:, 4:] = gen.normal(0.0, 0.1, (k, 2))
    pose2 = pose1 + gen.normal(0.0, 0.01, (k, 6)) * (np.arange(6) < (4 if level else 6))
    w = gen.uniform(-0.2, 1.2, k)  # extrapolation too (the end of a stream)
    pose_b = pose1 * (1 - w[:, None]) + pose2 * w[:, None]
    want = robot_to_world(robot, pose_b)
    got = _pose_apply(robot, pose1, pose2, w)
    assert np.allclose(got, want, rtol=0, atol=1e-12)


def test_pose_apply_rejects_an_unphysical_inclinometer_pair():
    pose = np.array([[0.0, 0.0, 0.0, 0.0, 1.5, 1.2]])
    with pytest.raises(ValueError, match=r"eq. \(6\): \|sin\(roll\)/cos\(pitch\)\| > 1"):
        _pose_apply(np.ones((1, 3)), pose, pose, np.zeros(1))


@pytest.mark.parametrize("ends", ["middle", "last", "lone"])
def test_deskewed_points_of_selected_readings_equal_the_full_computation(ends):
    gen = np.random.default_rng(12)
    lay = beam_layout(180.0, 0.5)
    n = 1 if ends == "lone" else 9
    t = np.arange(n) * lay.scan_period + 4.0
    ranges = gen.uniform(0.5, 20.0, (n, lay.n_beams))
    ranges[gen.random(ranges.shape) < 0.1] = np.nan
    pan, tilt = gen.normal(0, 0.1, n), gen.normal(-0.7, 0.1, n)
    pose = gen.normal(0.0, 1.0, (n + 2, 6)) * [5, 5, 0.1, 3, 0.05, 0.05]
    nxt = ends == "middle"
    prv = ends != "lone"
    kw = {
        "t_next": t[-1] + lay.scan_period if nxt else None,
        "pan_next": 0.05 if nxt else None,
        "tilt_next": -0.6 if nxt else None,
        "pose_next": pose[n] if nxt else None,
        "t_prev": t[0] - lay.scan_period if prv else None,
        "pan_prev": 0.0 if prv else None,
        "tilt_prev": -0.7 if prv else None,
        "pose_prev": pose[n + 1] if prv else None,
        "mount": Mount(),
    }
    args = (ranges, lay.angles, lay.beam_time, t, pan, tilt, pose[:n])
    full = deskewed_points(*args, **kw)
    rows, beams = np.nonzero(np.isfinite(ranges) & (gen.random(ranges.shape) < 0.7))
    got = deskewed_points(*args, **kw, select=(rows, beams))
    assert got.shape == (rows.size, 3)
    assert np.array_equal(got, full[rows, beams])
    assert np.isnan(full[np.isnan(ranges)]).all()
