"""Known answers for eq. (1)–(6) and their matrix forms."""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import make_block
from workbench.geometry import (
    Mount,
    ground_ranges,
    height_error,
    pose_matrix,
    robot_to_world,
    scan_to_robot,
    scan_to_world,
    tilt_to_robot_matrix,
)
from workbench.scan import ScanBlock


def test_centre_beam_at_minus_45_meets_flat_ground_where_the_mount_predicts(mount: Mount) -> None:
    tilt = np.deg2rad(-45.0)
    gp = -tilt
    # z = 0  <=>  rho = (d0 + d1 cos gp - d2 sin gp) / sin gp
    rho = (mount.d0 + mount.d1 * np.cos(gp) - mount.d2 * np.sin(gp)) / np.sin(gp)
    pts = scan_to_robot(np.array([[rho]]), np.array([0.0]), 0.0, tilt, mount)
    assert pts[0, 0, 2] == pytest.approx(0.0, abs=1e-12)
    # ahead of the robot, on its axis: x = rho cos gp + d2 cos gp + d1 sin gp
    assert pts[0, 0, 0] == pytest.approx((rho + mount.d2) * np.cos(gp) + mount.d1 * np.sin(gp))
    assert pts[0, 0, 1] == pytest.approx(0.0, abs=1e-12)
    assert ground_ranges(np.array([0.0]), tilt, mount)[0] == pytest.approx(rho)
    # with the paper's mount and our d0 = 0.80 m that is 1.08 m of range
    assert rho == pytest.approx(1.0814, abs=1e-3)


def test_negative_tilt_looks_down_and_positive_looks_up(mount: Mount) -> None:
    down = scan_to_robot(np.array([[5.0]]), np.array([0.0]), 0.0, np.deg2rad(-10), mount)
    up = scan_to_robot(np.array([[5.0]]), np.array([0.0]), 0.0, np.deg2rad(10), mount)
    assert down[0, 0, 2] < mount.d0 < up[0, 0, 2]


def test_pan_plus_90_turns_x_into_y() -> None:
    flat = Mount(d0=0.0, d1=0.0, d2=0.0)
    ahead = scan_to_robot(np.array([[3.0]]), np.array([0.0]), 0.0, 0.0, flat)[0, 0]
    turned = scan_to_robot(np.array([[3.0]]), np.array([0.0]), np.pi / 2, 0.0, flat)[0, 0]
    np.testing.assert_allclose(ahead, [3.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(turned, [0.0, 3.0, 0.0], atol=1e-12)


def test_beam_angle_positive_is_to_the_left() -> None:
    flat = Mount(d0=0.0, d1=0.0, d2=0.0)
    left = scan_to_robot(np.array([[2.0]]), np.array([np.pi / 2]), 0.0, 0.0, flat)[0, 0]
    np.testing.assert_allclose(left, [0.0, 2.0, 0.0], atol=1e-12)


def test_eq3_equals_the_product_of_the_homogeneous_matrices_of_eq2(
    rng: np.random.Generator,
) -> None:
    mount = Mount(d0=rng.uniform(0, 1), d1=rng.uniform(-0.1, 0.1), d2=rng.uniform(-0.1, 0.1))
    for _ in range(50):
        rho, lam = rng.uniform(0.1, 80), rng.uniform(-np.pi / 2, np.pi / 2)
        pan, tilt = rng.uniform(-np.pi, np.pi), rng.uniform(-np.pi / 2, np.pi / 2)
        u = np.array([rho * np.cos(lam), rho * np.sin(lam), 0.0, 1.0])  # eq. (1)
        expected = (tilt_to_robot_matrix(pan, tilt, mount) @ u)[:3]
        got = scan_to_robot(np.array([[rho]]), np.array([lam]), pan, tilt, mount)[0, 0]
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)


def _rot(axis: str, angle: float) -> np.ndarray:
    c, s = np.cos(angle), np.sin(angle)
    m = np.eye(4)
    i, j = {"x": (1, 2), "y": (2, 0), "z": (0, 1)}[axis]
    m[i, i], m[i, j], m[j, i], m[j, j] = c, -s, s, c
    return m


def test_eq5_equals_trans_rotz_roty_minus_pitch_rotx_corrected_roll(
    rng: np.random.Generator,
) -> None:
    for _ in range(50):
        x, y, z = rng.normal(0, 10, 3)
        heading, pitch, roll = (
            rng.uniform(-np.pi, np.pi),
            rng.uniform(-0.4, 0.4),
            rng.uniform(-0.4, 0.4),
        )
        roll_c = np.arcsin(np.sin(roll) / np.cos(pitch))  # eq. (6)
        trans = np.eye(4)
        trans[:3, 3] = (x, y, z)
        expected = trans @ _rot("z", heading) @ _rot("y", -pitch) @ _rot("x", roll_c)
        got = pose_matrix(np.array([x, y, z, heading, pitch, roll]))
        np.testing.assert_allclose(got, expected, atol=1e-12)
        p = rng.normal(0, 5, 3)
        np.testing.assert_allclose(
            robot_to_world(p, np.array([x, y, z, heading, pitch, roll])),
            (expected @ [*p, 1])[:3],
            atol=1e-10,
        )


def test_nose_up_pitch_raises_points_ahead() -> None:
    p = robot_to_world(np.array([1.0, 0.0, 0.0]), np.array([0, 0, 0, 0, np.deg2rad(10), 0]))
    assert p[2] == pytest.approx(np.sin(np.deg2rad(10)))


def test_impossible_inclinometer_pair_is_refused() -> None:
    with pytest.raises(ValueError, match=r"eq\. \(6\).*not a physical inclinometer pair"):
        pose_matrix(np.array([0, 0, 0, 0, np.deg2rad(80), np.deg2rad(30)]))


def test_nan_ranges_give_nan_points_never_zero(mount: Mount) -> None:
    ranges = np.array([[1.0, np.nan, 2.0]])
    pts = scan_to_robot(ranges, np.deg2rad([-1, 0, 1]), 0.0, -0.5, mount)
    assert np.isnan(pts[0, 1]).all()
    assert np.isfinite(pts[0, [0, 2]]).all()


def test_per_beam_turret_angles_match_per_scan_when_constant(mount: Mount) -> None:
    block = make_block(4, 11, seed=3)
    per_scan = scan_to_robot(block.ranges, block.angles, block.pan, block.tilt, mount)
    per_beam = scan_to_robot(
        block.ranges,
        block.angles,
        np.repeat(block.pan[:, None], 11, 1),
        np.repeat(block.tilt[:, None], 11, 1),
        mount,
    )
    np.testing.assert_array_equal(per_scan, per_beam)


def test_scan_to_world_deskews_each_beam_at_its_own_time(mount: Mount) -> None:
    # turret panning at 16 deg/s: the last beam of a scan sees the pan of t + beam_time
    n, b = 6, 5
    t = np.arange(n) / 37.5
    rate = np.deg2rad(16.0)
    block = ScanBlock(
        t=t,
        ranges=np.full((n, b), 4.0),
        angles=np.zeros(b),
        pan=rate * t,
        tilt=np.zeros(n),
        beam_time=np.linspace(0, 0.02, b),
    )
    pts = scan_to_world(block, mount)
    expected_pan = rate * block.beam_times()
    got_pan = np.arctan2(pts[..., 1], pts[..., 0])
    np.testing.assert_allclose(got_pan, expected_pan, atol=1e-12)


def test_scan_to_world_applies_the_robot_pose(mount: Mount) -> None:
    block = make_block(3, 7, seed=1)
    pose = np.tile([10.0, -2.0, 0.3, np.pi / 2, 0.0, 0.0], (3, 1))
    moved = scan_to_world(block.replace(pose=pose), mount)
    robot = scan_to_robot(block.ranges, block.angles, block.pan, block.tilt, mount)
    expected = np.stack([10.0 - robot[..., 1], -2.0 + robot[..., 0], 0.3 + robot[..., 2]], axis=-1)
    np.testing.assert_allclose(moved, expected, atol=1e-12)


#: Δρ, Δλ, Δγp for which eq. (4) gives the paper's ≤ 2.2 cm at tilt −45° (documented in docs/formats.md)
D_RANGE, D_ANGLE, D_TILT = 0.03, np.deg2rad(0.01), np.deg2rad(0.01)


def test_eq4_bound_is_at_most_2_2_cm_over_the_ground_looking_beams(mount: Mount) -> None:
    angles = np.deg2rad(np.arange(-60.0, 60.01, 0.5))
    rho = ground_ranges(angles, np.deg2rad(-45.0), mount)
    dz = height_error(
        rho[None, :],
        angles,
        np.deg2rad(-45.0),
        d_range=D_RANGE,
        d_angle=D_ANGLE,
        d_tilt=D_TILT,
        mount=mount,
    )
    assert np.nanmax(dz) <= 0.022
    assert np.nanmax(dz) == pytest.approx(0.0214, abs=5e-4)  # the range term dominates at λ = 0


def test_eq4_matches_finite_differences_of_eq3(mount: Mount) -> None:
    rho, lam, tilt = 3.0, np.deg2rad(20), np.deg2rad(-30)
    h = 1e-6

    def z(r: float, la: float, ti: float) -> float:
        return scan_to_robot(np.array([[r]]), np.array([la]), 0.0, ti, mount)[0, 0, 2]

    for k, (dr, dl, dt) in enumerate([(1, 0, 0), (0, 1, 0), (0, 0, 1)]):
        # a unit error in one variable only: the bound equals |∂z/∂x|
        got = height_error(
            np.array([[rho]]), np.array([lam]), tilt, d_range=dr, d_angle=dl, d_tilt=dt, mount=mount
        )
        # d/dγp = -d/dtilt
        num = abs(
            z(rho + h * dr, lam + h * dl, tilt + h * dt)
            - z(rho - h * dr, lam - h * dl, tilt - h * dt)
        ) / (2 * h)
        assert got[0, 0] == pytest.approx(num, rel=1e-5), k
