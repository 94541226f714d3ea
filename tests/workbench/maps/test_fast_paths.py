"""Oracles for the map pipeline's fast paths: each equals the slower, obviously-correct form it
replaced, on random data."""

from __future__ import annotations

import numpy as np
import pytest

from drivers.lms2xx.timing import beam_layout
from workbench.geometry import Mount, apply_pose, pose_matrix, robot_to_world
from workbench.maps.deskew import _pose_apply, deskewed_points
from workbench.maps.gradient import gradient_at, is_obstacle
from workbench.maps.heightmap import HeightMap, _running_max
from workbench.maps.history import _stable_order
from workbench.maps.smoothing import gaussian_kernel


@pytest.mark.parametrize("level", [True, False])
def test_apply_pose_equals_the_matrix_of_eq_5(level):
    gen = np.random.default_rng(10)
    n, b = 40, 30
    pts = gen.normal(0.0, 3.0, (n, b, 3))
    pts[0, 0] = np.nan
    pose = np.zeros((n, 6))
    pose[:, :3] = gen.normal(0.0, 50.0, (n, 3))
    pose[:, 3] = gen.uniform(-np.pi, np.pi, n)
    if not level:
        pose[:, 4:] = gen.normal(0.0, 0.1, (n, 2))
    m = pose_matrix(pose)[:, None]  # the 4 × 4 of eq. (5), per scan
    want = (m[..., :3, :3] @ pts[..., None])[..., 0] + m[..., :3, 3]
    got = robot_to_world(pts, pose)
    assert got.shape == (n, b, 3)
    assert np.allclose(got, want, rtol=0, atol=1e-12, equal_nan=True)
    per_scan = [pose[:, None, c] for c in range(6)]
    assert np.array_equal(apply_pose(pts, *per_scan), got, equal_nan=True)
    one = robot_to_world(pts[3], pose[3])  # a (6,) pose for (b, 3) points
    assert np.array_equal(one, got[3])
    if level:  # the level form skips the vanishing terms: the same values
        assert np.array_equal(apply_pose(pts, *per_scan[:4]), got, equal_nan=True)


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
    # per-scan poses picked by rows: the same numbers
    rows = gen.integers(0, 50, k)
    by_row = _pose_apply(robot, pose1[:50], pose2[:50], w, rows)
    assert np.array_equal(by_row, _pose_apply(robot, pose1[rows], pose2[rows], w))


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


@pytest.mark.parametrize("min_hits", [1, 2])
def test_replay_per_cell_of_selected_groups_equals_the_history_lookup(min_hits):
    gen = np.random.default_rng(13)
    n = 3000
    xyz = np.column_stack(
        [gen.uniform(-0.5, 0.5, n), gen.uniform(-0.5, 0.5, n), gen.normal(0, 0.1, n)]
    )
    t = np.sort(gen.uniform(0, 4, n))
    hm = HeightMap(tile=8, min_hits=min_hits)
    hm.add_points(xyz[:500], t[:500])
    hist = hm.add_points_ticked(xyz[500:], t[500:], np.floor(t[500:] / 0.04).astype(np.int64))
    off = np.arange(5) - 2
    dm, dn = np.repeat(off, 5), np.tile(off, 5)
    select = gen.random(hist.group_cell.size) < 0.6
    pool = hm.grid.data[hm.surface_field]
    final = pool.copy()
    got = hist.replay(
        pool, hm.grid.neighbour_index(hist.cells, dm, dn), per_cell=True, select=select
    )
    assert np.array_equal(pool, final, equal_nan=True)  # the pool ends as it was
    # the slow form: every neighbour's height after the group's tick, looked up one by one
    m, n_ = hm.grid.cells(hist.cells[hist.group_cell[select]])
    keys = hm.grid.keys(m[:, None] + dm, n_[:, None] + dn)
    ticks = np.broadcast_to(hist.group_tick[select][:, None], keys.shape)
    want = hist.at(keys, ticks, hm.grid.gather(hm.surface_field, keys))
    assert got.shape == (int(select.sum()), 25)
    assert np.array_equal(got, want, equal_nan=True)
    per_group = hist.replay(
        pool, hm.grid.neighbour_index(hist.cells[hist.group_cell], dm, dn), select=select
    )
    assert np.array_equal(per_group, got, equal_nan=True)


def _gradient_at_tap_by_tap(patches, *, radius, k, min_weight):
    """The metric gradient_at as first written: the gap filling tap by tap at each hole."""
    u, size, _ = patches.shape
    r = radius
    flat = patches.reshape(u, size * size)
    pos = ((np.arange(3)[:, None] + r) * size + np.arange(3)[None, :] + r).ravel()
    inner = flat[:, pos].copy()
    centre = inner[:, 4:5].copy()
    holes_u, holes_p = np.nonzero(np.isnan(inner))
    w = gaussian_kernel(r, k).ravel()
    taps = ((np.arange(2 * r + 1)[:, None] - r) * size + np.arange(2 * r + 1) - r).ravel()
    base = holes_u * (size * size) + pos[holes_p]
    num = np.zeros(holes_u.size)
    den = np.zeros(holes_u.size)
    values = patches.reshape(-1)
    for tap, weight in zip(taps.tolist(), w.tolist(), strict=True):
        v = values[base + tap]
        known = ~np.isnan(v)
        num += np.where(known, v, 0.0) * weight
        den += known * weight
    fill = np.full(num.shape, np.nan)
    np.divide(num, den, out=fill, where=(den >= min_weight * w.sum()) & (den > 0))
    inner[holes_u, holes_p] = fill
    with np.errstate(invalid="ignore"):
        g = np.fmax.reduce(np.abs(inner - centre), axis=1)
    g[np.isnan(centre[:, 0])] = np.nan
    return g


@pytest.mark.parametrize(
    ("radius", "k", "min_weight", "unknown"),
    [(1, 1.0, 0.4, 0.5), (1, 0.3, 0.2, 0.3), (1, 2.0, 0.6, 0.8), (2, 1.0, 0.4, 0.5)],
)
def test_gradient_at_gap_filling_equals_the_tap_by_tap_form(radius, k, min_weight, unknown):
    gen = np.random.default_rng(14)
    size = 2 * radius + 3
    patches = gen.normal(0.0, 0.03, (5000, size, size))
    patches[gen.random(patches.shape) < unknown] = np.nan
    patches[:50] = np.nan  # wholly unknown patches
    patches[50:100] = gen.normal(0.0, 0.03, (50, size, size))  # no holes
    got = gradient_at(patches, radius=radius, k=k, min_weight=min_weight)
    want = _gradient_at_tap_by_tap(patches, radius=radius, k=k, min_weight=min_weight)
    assert np.array_equal(np.isnan(got), np.isnan(want))
    assert np.allclose(got, want, rtol=0, atol=1e-15, equal_nan=True)
    assert np.array_equal(is_obstacle(got, 0.04), is_obstacle(want, 0.04))
    assert np.isfinite(got).sum() > 1000


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_running_max_equals_the_rank_form(seed):
    gen = np.random.default_rng(seed)
    lengths = gen.integers(1, [2, 9, 300][seed], 400)
    run = np.repeat(np.arange(lengths.size), lengths) * 3  # labels need not be consecutive
    values = np.round(gen.normal(0.0, 1.0, run.size), 2)  # ties too
    # the rank form it replaced: ranks offset by run, accumulated
    n = values.size
    by_z = np.argsort(values, kind="stable")
    rank = np.empty(n, np.int64)
    rank[by_z] = np.arange(n)
    want = values[by_z][np.maximum.accumulate(run * n + rank) - run * n]
    got = _running_max(values, run)
    assert np.array_equal(got, want)
    for label in np.unique(run)[:20]:  # and by definition
        sel = run == label
        assert np.array_equal(got[sel], np.maximum.accumulate(values[sel]))


@pytest.mark.parametrize("span", [1, 100, 32_767, 32_768, 10**9])
def test_stable_order_equals_a_stable_argsort(span):
    gen = np.random.default_rng(span % 1000)
    ticks = gen.integers(-5, span - 5, 5000, endpoint=True).astype(np.int64)
    ticks[:2] = -5, span - 5  # the whole span
    assert np.array_equal(_stable_order(ticks), np.argsort(ticks, kind="stable"))
    assert _stable_order(np.empty(0, np.int64)).size == 0
