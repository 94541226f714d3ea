"""sor / ror against Open3D's own output; the CAS-style filter against its rules and a slow loop."""

from __future__ import annotations

import itertools

import numpy as np
import pytest
from scipy.spatial import cKDTree

from tests.workbench.filters.helpers import ground_block
from workbench.filters.cas import CasParams, cas_fill, cas_filter, cas_points
from workbench.filters.ror import open3d_ror, ror_filter
from workbench.filters.sor import open3d_sor, sor_filter
from workbench.geometry import Mount, scan_to_world


def _points(block, mount):
    pts = scan_to_world(block, mount).reshape(-1, 3)
    finite = np.isfinite(block.ranges).ravel()
    return pts[finite], finite


def test_sor_and_ror_map_open3d_output_back_to_readings(mount: Mount) -> None:
    import open3d as o3d

    block = ground_block(12, 41, seed=1, spikes=0.05)
    block.ranges[3, 5] = np.nan
    pts, finite = _points(block, mount)
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
    for nb, ratio in [(5, 0.5), (20, 2.0)]:
        _, index = pcd.remove_statistical_outlier(nb_neighbors=nb, std_ratio=ratio)
        want = np.zeros(finite.size, bool)
        want[np.flatnonzero(finite)[np.asarray(index)]] = True
        got = sor_filter(block, mount=mount, nb_neighbors=nb, std_ratio=ratio)
        np.testing.assert_array_equal(got.ravel(), want)
    for nb, radius in [(2, 0.05), (16, 0.2)]:
        _, index = pcd.remove_radius_outlier(nb_points=nb, radius=radius)
        want = np.zeros(finite.size, bool)
        want[np.flatnonzero(finite)[np.asarray(index)]] = True
        got = ror_filter(block, mount=mount, nb_points=nb, radius=radius)
        np.testing.assert_array_equal(got.ravel(), want)
    assert not sor_filter(block, mount=mount)[3, 5] and not ror_filter(block, mount=mount)[3, 5]


@pytest.mark.parametrize(("nb", "ratio"), list(itertools.product((2, 8, 30), (0.5, 2.0))))
def test_open3d_sor_semantics_match_the_reference(nb: int, ratio: float) -> None:
    # reference/filters.md §3.6: the KNN includes the query point; Bessel-corrected std
    gen = np.random.default_rng(nb)
    pts = gen.normal(size=(400, 3))
    pts[:8] *= 6.0
    d, _ = cKDTree(pts).query(pts, k=nb)
    avg = d.mean(axis=1)
    want = (avg > 0) & (avg < avg[avg > 0].mean() + ratio * avg[avg > 0].std(ddof=1))
    np.testing.assert_array_equal(open3d_sor(pts, nb_neighbors=nb, std_ratio=ratio), want)


@pytest.mark.parametrize(("nb", "radius"), list(itertools.product((1, 4), (0.2, 0.5))))
def test_open3d_ror_semantics_match_the_reference(nb: int, radius: float) -> None:
    gen = np.random.default_rng(nb)
    pts = gen.normal(size=(400, 3))
    counts = np.array([len(n) for n in cKDTree(pts).query_ball_point(pts, radius)])  # self included
    np.testing.assert_array_equal(open3d_ror(pts, nb_points=nb, radius=radius), counts > nb)


def test_cloud_filters_on_windows_see_only_their_window_and_margin(mount: Mount) -> None:
    block = ground_block(10, 31, seed=2)
    got = sor_filter(block, mount=mount, nb_neighbors=6, std_ratio=1.0, window=4, margin=1)
    for start, lo, hi in [(0, 0, 5), (4, 3, 9), (8, 7, 10)]:
        part = sor_filter(block.scans(slice(lo, hi)), mount=mount, nb_neighbors=6, std_ratio=1.0)
        np.testing.assert_array_equal(got[start : start + 4], part[start - lo : start - lo + 4])
    assert not open3d_sor(np.zeros((0, 3)), nb_neighbors=3, std_ratio=1.0).size


# -- CAS-style ---------------------------------------------------------------------------------------


def _cells(cells, z, scans, cell=0.05, gen=None):
    pts, idx = [], []
    for (cx, cy), zz in zip(cells, z, strict=True):
        for s in scans:
            pts.append(((cx + 0.5) * cell, (cy + 0.5) * cell, zz))
            idx.append(s)
    return pts, idx


def test_cas_rules_on_hand_made_cells() -> None:
    ground = [(x, y) for x in range(10) for y in range(10)]
    pts, idx = _cells(ground, [0.0] * 100, range(3))
    groups = {
        "lonely": _cells([(20, 20)], [0.0], [0]),  # one scan: fails motion continuity
        "floating": _cells([(10, 5)], [0.5], range(3)),  # certain, beside ground, 0.5 m up
        "step": _cells([(10, 6)], [0.01], range(2)),  # certain, consistent
        "island": _cells([(30, 30)], [0.0], range(3)),  # certain, no certain neighbours
    }
    spans = {}
    for name, (p, i) in groups.items():
        spans[name] = slice(len(pts), len(pts) + len(p))
        pts += p
        idx += i
    keep = cas_points(np.array(pts), np.array(idx), CasParams())
    assert keep[:300].all()
    assert not keep[spans["lonely"]].any()
    assert not keep[spans["floating"]].any()
    assert keep[spans["step"]].all()
    assert not keep[spans["island"]].any()
    # relax the rules one by one
    assert keep[spans["lonely"]].sum() == 0
    lonely = cas_points(np.array(pts), np.array(idx), CasParams(c_min=1))[spans["lonely"]]
    assert not lonely.any()  # still no support
    island = cas_points(np.array(pts), np.array(idx), CasParams(min_neighbours=0))[spans["island"]]
    assert island.all()
    floating = cas_points(np.array(pts), np.array(idx), CasParams(sigma_z=0.2))[spans["floating"]]
    assert floating.all()


def slow_cas(points, scans, p: CasParams):
    cells = {}
    for k, (x, y, _z) in enumerate(points):
        key = (int(np.floor(x / p.cell)), int(np.floor(y / p.cell)))
        cells.setdefault(key, []).append(k)
    info = {}
    stat = max if p.statistic == "max" else np.mean
    for key, members in cells.items():
        info[key] = (len({scans[k] for k in members}), stat([points[k][2] for k in members]))
    keep = np.zeros(len(points), bool)
    steps = range(-p.neighbourhood, p.neighbourhood + 1)
    for key, members in cells.items():
        c, h = info[key]
        nbh = [
            info[(key[0] + dx, key[1] + dy)][1]
            for dx in steps
            for dy in steps
            if (dx or dy)
            and (key[0] + dx, key[1] + dy) in info
            and info[(key[0] + dx, key[1] + dy)][0] >= p.c_min
        ]
        ok = c >= p.c_min and len(nbh) >= p.min_neighbours
        if ok and nbh:
            ok = abs(h - np.median(nbh)) <= p.height_tolerance
        for k in members:
            keep[k] = ok
    return keep


@pytest.mark.parametrize("seed", range(3))
def test_cas_equals_a_slow_loop(seed: int) -> None:
    gen = np.random.default_rng(seed)
    pts = np.column_stack([gen.uniform(-0.3, 0.3, (600, 2)), gen.normal(0, 0.02, 600)])
    scans = gen.integers(0, 6, 600)
    grid = itertools.product((1, 2, 3), (1, 2, 4), (0.005, 0.02), ("max", "mean"), (1, 2))
    for c_min, nb, sz, stat, hood in grid:
        p = CasParams(
            c_min=c_min, min_neighbours=nb, sigma_z=sz, statistic=stat, neighbourhood=hood
        )
        np.testing.assert_array_equal(cas_points(pts, scans, p), slow_cas(pts, scans, p))


def test_cas_tests_the_cells_maximum_as_the_map_keeps_it() -> None:
    # a 10 x 10 patch of ground hit in 4 scans; one cell also holds a return 0.5 m up: with
    # Δh = 0.15 m its maximum (0.5 m) fails the continuity test, its mean (0.1 m) passes
    ground = [(x, y) for x in range(10) for y in range(10)]
    pts, idx = _cells(ground, [0.0] * 100, range(4))
    pts.append(((4 + 0.5) * 0.05, (4 + 0.5) * 0.05, 0.5))
    idx.append(0)
    pts, idx = np.array(pts), np.array(idx)
    spike_cell = np.floor(pts[:, :2] / 0.05).astype(int).tolist()
    in_cell = np.array([c == [4, 4] for c in spike_cell])
    by_max = cas_points(pts, idx, CasParams(delta_h=0.15))
    by_mean = cas_points(pts, idx, CasParams(statistic="mean", delta_h=0.15))
    assert not by_max[in_cell].any() and by_max[~in_cell].all()
    assert by_mean.all()  # mean 0.1 m: within 0.15 m of the ground, the spike survives


def test_cas_keeps_driven_ground_and_drops_spikes(mount: Mount) -> None:
    block = ground_block(60, 61, seed=3, spikes=0.03)
    keep = cas_filter(block, mount=mount)
    valid = block.labels == 0
    assert keep[valid].mean() > 0.9
    # most spikes are dropped; the rest fell into cells the ground fills (cells are judged,
    # not readings: the documented weakness)
    assert keep[~valid].mean() < 0.3


def test_cas_fill_fills_cells_with_five_known_neighbours() -> None:
    h = np.array([[1.0, 2.0, 3.0], [4.0, np.nan, 6.0], [np.nan, np.nan, np.nan]])
    out = cas_fill(h)
    assert out[1, 1] == pytest.approx(3.0)  # median of 1, 2, 3, 4, 6
    assert np.isnan(out[2]).all()  # at most 3 known neighbours
    np.testing.assert_array_equal(out[:2, [0, 2]], h[:2, [0, 2]])
