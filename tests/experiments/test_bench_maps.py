"""The rows `make bench` compares our maps with: the users' pipelines compute the same map as
each other (and the geometry's points), the floor is a map-sized pass, the versus table."""

from __future__ import annotations

import numpy as np

from experiments import bench
from experiments.bench_maps import (
    _turret_matrices,
    _user_grid_sobel,
    measure_interleaved,
    numpy_floor,
    user_numpy_map,
    user_open3d_map,
)
from tests.workbench.maps.synth import drive_log
from workbench.geometry import Mount, scan_to_world, tilt_to_robot_matrix


def test_the_users_pipelines_agree_with_each_other_and_the_geometry() -> None:
    block = drive_log(n_scans=60, boxes=[(0.9, -0.5, 1.6, 0.5, 0.2)], seed=2)
    block = block.replace(pan=np.linspace(-0.3, 0.3, 60))  # a panning turret
    mount = Mount()
    plain = user_numpy_map(block, mount)
    assert plain.any()  # the box's edges are obstacles
    assert np.array_equal(user_open3d_map(block, mount), plain)
    assert np.array_equal(user_open3d_map(block, mount, batched=True), plain)
    # no deskew: the points of `scan_to_world` with every beam at its scan's time
    world = scan_to_world(block.replace(beam_time=None), mount)[np.isfinite(block.ranges)]
    assert np.array_equal(_user_grid_sobel(world, 0.03), plain)
    assert numpy_floor(block, mount).shape == plain.shape


def test_turret_matrices_are_eq_2_per_scan() -> None:
    pan, tilt = np.array([0.3, -1.2, 0.0]), np.array([-0.5, 0.2, -0.785])
    got = _turret_matrices(pan, tilt, Mount())
    for i in range(3):
        assert np.allclose(got[i], tilt_to_robot_matrix(pan[i], tilt[i], Mount()), atol=1e-15)


def test_interleaved_medians_and_the_versus_table() -> None:
    calls = []
    sec, loads = measure_interleaved(
        {"a": lambda: calls.append("a"), "b": lambda: calls.append("b")}, 3
    )
    assert calls == ["a", "b"] * 4  # one untimed round, then turns
    assert set(sec) == {"a", "b"} and len(loads) == 3 and len(loads[0]) == 3
    rows = [
        {"name": "ours", "value": 3750.0, "unit": "scans/s", "x_sensor": 100.0,
         "vs": {"user numpy": 1.5, "floor": 0.25}, "load_average": [[2.5, 1, 1], [3.0, 1, 1]]},
        {"name": "other", "value": 1.0, "unit": "MB"},
    ]  # fmt: skip
    table = bench.format_versus(rows).splitlines()
    assert [c.strip() for c in table[0].split("|")[1:-1]] == [
        "name", "median", "× sensor rate", "× user numpy", "× floor", "load",
    ]  # fmt: skip
    assert [c.strip() for c in table[2].split("|")[1:-1]] == [
        "ours", "3750 scans/s", "100×", "1.5×", "0.25×", "2.5–3.0",
    ]  # fmt: skip
    assert len(table) == 3 and bench.format_versus(rows[1:]) == ""
