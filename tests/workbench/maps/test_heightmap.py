"""Height map (eq. 7): cells, quanta, aggregates, growth, ticks: known answers and oracles."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from workbench.maps.heightmap import QUANTISE_EPS, HeightMap, cell_index, quantise

# -- eq. (7) ----------------------------------------------------------------------------------


def test_cell_index_floor_on_hand_placed_points_including_negative():
    # cell 3 cm: x = 0.01 → 0; −0.01 → −1 (C truncation would give 0); −0.03 → −1; −0.031 → −2
    x = np.array([0.01, -0.01, -0.029, -0.031, 0.045, 0.061, -0.095])
    y = np.array([-0.001, 0.0, 0.029, -0.06 - 1e-9, -1.0, 2.0, 0.0])
    m, n = cell_index(x, y, 0.03)
    assert m.tolist() == [0, -1, -1, -2, 1, 2, -4]
    assert n.tolist() == [-1, 0, 0, -3, -34, 66, 0]
    assert m.dtype == np.int64
    # with an origin the index counts from that corner
    m, n = cell_index([1.0], [-1.0], 0.03, origin=(0.985, -1.015))
    assert (m.tolist(), n.tolist()) == ([0], [0])


def test_cell_index_rejects_nan_and_bad_cell():
    with pytest.raises(ValueError, match="must be finite"):
        cell_index([np.nan], [0.0], 0.03)
    with pytest.raises(ValueError, match=r"cell must be > 0 m, got 0"):
        cell_index([0.0], [0.0], 0)


def test_quantise_floor():
    q = quantise([0.0, 0.019, 0.02, 0.05, -0.001, -0.02, -0.021, np.nan], 0.02)
    assert q[:-1].tolist() == [0, 0, 1, 2, -1, -1, -2]
    assert np.isnan(q[-1])
    with pytest.raises(ValueError, match=r"quantum must be > 0 m, got -1"):
        quantise([0.0], -1)


def test_quantise_is_exact_at_multiples_of_the_quantum_negative_and_positive():
    # issue 12: ⌊−0.14/0.02⌋ = ⌊−7.000000000000001⌋ gave −8, ⌊0.06/0.02⌋ = ⌊2.9999999999999996⌋ 2
    assert quantise([-0.14, 0.14, -0.06, 0.06, -0.1, 0.1, 0.0], 0.02).tolist() == [
        -7,
        7,
        -3,
        3,
        -5,
        5,
        0,
    ]
    # against integer arithmetic: whole centimetres at 2 cm, whole millimetres at 2 cm and 5 mm
    cm = np.arange(-1000, 1001)
    assert np.array_equal(quantise(cm / 100, 0.02), cm // 2)
    mm = np.arange(-20000, 20001)
    assert np.array_equal(quantise(mm / 1000, 0.02), mm // 20)
    assert np.array_equal(quantise(mm / 1000, 0.005), mm // 5)
    # a micrometre below a multiple is below it: the tolerance is far under any resolution
    assert quantise([-0.14 - 1e-6, 0.06 - 1e-6, 0.02 - 1e-6], 0.02).tolist() == [-8, 2, 0]
    assert QUANTISE_EPS * 0.02 < 1e-9


# -- the map ----------------------------------------------------------------------------------


def _pts(*rows):
    return np.array(rows, dtype=np.float64)


@pytest.mark.parametrize(("aggregate", "expected"), [("max", 0.30), ("mean", 0.20), ("last", 0.10)])
def test_aggregates_hits_and_last_hit(aggregate, expected):
    hm = HeightMap(aggregate=aggregate)
    xyz = _pts([0.01, 0.01, 0.20], [0.02, 0.02, 0.30], [0.005, 0.025, 0.10], [1.0, 1.0, 0.5])
    t = np.array([0.0, 0.1, 0.2, 0.05])
    cells = hm.add_points(xyz, t)
    assert sorted(zip(*hm.grid.cells(cells), strict=True)) == [(0, 0), (33, 33)]
    layers = hm.to_layers()
    assert layers.shape == (34, 34)
    assert layers.layers["height"][0, 0] == pytest.approx(expected)
    assert layers.layers["height"][33, 33] == 0.5
    assert layers.layers["hits"][0, 0] == 3 and layers.layers["hits"][33, 33] == 1
    assert layers.layers["last_hit"][0, 0] == 0.2
    # everything else is explicitly unknown, not 0
    assert layers.layers["unknown"].sum() == 34 * 34 - 2
    assert np.isnan(layers.layers["height"][1, 0]) and np.isnan(layers.layers["last_hit"][1, 0])
    assert np.array_equal(layers.origin, [0.0, 0.0])


def test_last_is_by_data_time_and_ties_keep_input_order():
    hm = HeightMap(aggregate="last")
    hm.add_points(_pts([0, 0, 0.3], [0, 0, 0.1], [0, 0, 0.2]), np.array([2.0, 1.0, 2.0]))
    assert hm.heights_at(hm.grid.keys([0], [0]))[0] == 0.2


def test_nan_points_are_skipped():
    hm = HeightMap()
    cells = hm.add_points(_pts([np.nan, 0, 0], [0.1, 0.1, 0.1]), [0.0, 0.0])
    assert cells.size == 1 and hm.n_points == 1


def test_growth_without_clipping_far_apart_negative_and_positive():
    hm = HeightMap(tile=64)
    xyz = _pts([-1234.56, -789.01, 0.4], [987.65, 1500.2, -0.2], [0.0, 0.0, 0.1])
    hm.add_points(xyz, [0.0, 1.0, 2.0])
    # only the tiles holding data exist: memory is bounded by the area seen
    assert hm.grid.n_tiles == 3
    per_tile = 64 * 64 * (8 + 4 + 8)
    assert 3 * per_tile <= hm.nbytes <= 2 * 3 * per_tile
    for x, y, z in xyz:
        win = hm.window(x, y, 2)
        assert win.shape == (4, 4)
        assert win.layers["height"][2, 2] == z  # the centre cell holds the point
        assert win.origin[0] <= x < win.origin[0] + 4 * 0.03
        assert win.origin[1] <= y < win.origin[1] + 4 * 0.03
    m, n = hm.cell_of(-1234.56, -789.01)
    assert (int(m), int(n)) == (math.floor(-1234.56 / 0.03), math.floor(-789.01 / 0.03))
    # the whole map is its three one-cell regions, not the box over them
    whole = hm.to_layers(max_cells=1000)
    regions = whole.all_regions()
    assert [r.shape for r in regions] == [(1, 1)] * 3 and whole.n_cells == 3
    assert sorted(float(r.layers["height"][0, 0]) for r in regions) == [-0.2, 0.1, 0.4]
    for r in regions:
        x, y = r.cell_centres()
        assert float(r.layers["height"][0, 0]) == hm.window(x[0], y[0], 1).layers["height"][1, 1]
    # an explicit box over all of them is still refused
    with pytest.raises(ValueError, match="more than max_cells"):
        hm.to_layers(hm.bounds(), max_cells=1000)


def test_far_beyond_the_grid_is_an_error():
    hm = HeightMap(tile=4)
    with pytest.raises(ValueError, match=r"beyond ±4194304 cells"):
        hm.add_points(_pts([1e6, 0, 0]), [0.0])


def test_revisit_restarts_max_so_a_walked_away_pedestrian_leaves_no_ghost():
    hm = HeightMap(aggregate="max", revisit_gap=1.0)
    key = hm.grid.keys([0], [0])
    hm.add_points(_pts([0.01, 0.01, 1.7], [0.01, 0.01, 1.6]), [10.0, 10.5])
    assert hm.heights_at(key)[0] == 1.7
    hm.add_points(_pts([0.01, 0.01, 0.01]), [11.0])  # same visit (0.5 s later): max holds
    assert hm.heights_at(key)[0] == 1.7
    hm.add_points(_pts([0.01, 0.01, 0.0], [0.01, 0.01, 0.02]), [20.0, 20.1])  # a new visit
    assert hm.heights_at(key)[0] == 0.02
    assert hm.grid.gather("hits", key)[0] == 5
    forever = HeightMap(aggregate="max", revisit_gap=math.inf)
    forever.add_points(_pts([0, 0, 1.7]), [0.0])
    forever.add_points(_pts([0, 0, 0.0]), [100.0])
    assert forever.heights_at(key)[0] == 1.7


def _reference(points, times, aggregate, gap):
    """Slow, obviously-correct per-point version of HeightMap.add_points (one call)."""
    state = {}
    order = sorted(range(len(times)), key=lambda i: times[i])  # stable: ties in input order
    for i in order:
        x, y, z = points[i]
        c = (math.floor(x / 0.03), math.floor(y / 0.03))
        if c not in state:
            state[c] = {"vals": [z], "last": times[i], "hits": 1}
            continue
        s = state[c]
        if times[i] - s["last"] > gap:
            s["vals"] = []
        s["vals"].append(z)
        s["last"] = max(s["last"], times[i])
        s["hits"] += 1
    out = {}
    for c, s in state.items():
        v = s["vals"]
        h = {"max": max(v), "mean": sum(v) / len(v), "last": v[-1]}[aggregate]
        out[c] = (h, s["hits"], s["last"])
    return out


@settings(max_examples=40, deadline=None)
@given(
    seed=st.integers(0, 2**31),
    n=st.integers(1, 60),
    aggregate=st.sampled_from(["max", "mean", "last"]),
    chunks=st.integers(1, 4),
)
def test_add_points_equals_slow_reference_in_any_chunking(seed, n, aggregate, chunks):
    gen = np.random.default_rng(seed)
    xyz = np.column_stack(
        [gen.uniform(-0.1, 0.1, n), gen.uniform(-0.1, 0.1, n), gen.normal(0, 0.1, n)]
    )
    t = np.sort(gen.integers(0, 12, n).astype(float) * 0.25)
    ref = _reference(xyz.tolist(), t.tolist(), aggregate, 1.0)
    hm = HeightMap(aggregate=aggregate, revisit_gap=1.0, tile=4)
    cuts = np.linspace(0, n, chunks + 1).astype(int)
    for a, b in itertools.pairwise(cuts):
        hm.add_points(xyz[a:b], t[a:b])
    cells = list(ref)
    keys = hm.grid.keys([c[0] for c in cells], [c[1] for c in cells])
    got_h = hm.heights_at(keys)
    got_hits = hm.grid.gather("hits", keys)
    got_last = hm.grid.gather("last_hit", keys)
    for i, c in enumerate(cells):
        # 'mean' sums whole micrometres (exact in any order)
        assert got_h[i] == pytest.approx(ref[c][0], abs=1e-12 if aggregate != "mean" else 5e-7)
        assert got_hits[i] == ref[c][1]
        assert got_last[i] == ref[c][2]
    assert hm.to_layers().layers["unknown"].size - hm.to_layers().layers["unknown"].sum() == len(
        ref
    )


@pytest.mark.parametrize(
    ("aggregate", "min_hits"), [("max", 1), ("mean", 1), ("last", 1), ("max", 3)]
)
def test_ticked_history_equals_adding_tick_by_tick(aggregate, min_hits):
    gen = np.random.default_rng(5)
    n = 400
    xyz = np.column_stack(
        [gen.uniform(-0.2, 0.2, n), gen.uniform(-0.2, 0.2, n), gen.normal(0, 0.1, n)]
    )
    t = np.sort(gen.uniform(0, 6, n))
    ticks = np.floor(t / 0.5).astype(np.int64)
    one = HeightMap(aggregate=aggregate, tile=4, min_hits=min_hits)
    pre = HeightMap(aggregate=aggregate, tile=4, min_hits=min_hits)
    pre.add_points(xyz[:50], t[:50])
    one.add_points(xyz[:50], t[:50])
    hist = one.add_points_ticked(xyz[50:], t[50:], ticks[50:])
    probe_m, probe_n = np.meshgrid(np.arange(-8, 8), np.arange(-8, 8))
    probe = one.grid.keys(probe_m.ravel(), probe_n.ravel())
    for k in np.unique(ticks[50:]):
        sel = np.flatnonzero(ticks[50:] == k) + 50
        pre.add_points(xyz[sel], t[sel])
        want = pre.grid.gather(pre.surface_field, probe)
        got = hist.at(probe, np.full(probe.shape, k), one.grid.gather(one.surface_field, probe))
        assert np.array_equal(got, want, equal_nan=True), k
    # a tick before all of them gives the heights before the update
    got = hist.at(probe, np.full(probe.shape, -5), one.grid.gather(one.surface_field, probe))
    first = HeightMap(aggregate=aggregate, tile=4, min_hits=min_hits)
    first.add_points(xyz[:50], t[:50])
    assert np.array_equal(got, first.grid.gather(first.surface_field, probe), equal_nan=True)
    # replaying the ticks on the pool gives the same heights after each tick
    nb = one.grid.neighbour_index(hist.cells[hist.group_cell], np.array([0]), np.array([0]))
    replayed = hist.replay(one.grid.data[one.surface_field], nb)[:, 0]
    assert np.array_equal(replayed, hist.group_height, equal_nan=True)
    # and the final state equals the one-by-one map's
    for name in (one.surface_field, "height", "hits", "last_hit"):
        assert np.array_equal(
            one.grid.gather(name, probe), pre.grid.gather(name, probe), equal_nan=True
        )


def test_window_equals_the_same_cells_of_the_whole_map():
    gen = np.random.default_rng(3)
    xyz = np.column_stack(
        [gen.uniform(-1, 1, 3000), gen.uniform(-1, 1, 3000), gen.normal(0, 0.05, 3000)]
    )
    hm = HeightMap(tile=16)
    hm.add_points(xyz, np.zeros(3000))
    full = hm.to_layers()
    m0, _, n0, _ = full.meta["cell_bounds"]
    win = hm.window(0.2, -0.3, 10)
    mc, nc = hm.cell_of(0.2, -0.3)
    sl = np.s_[int(mc) - 10 - m0 : int(mc) + 10 - m0, int(nc) - 10 - n0 : int(nc) + 10 - n0]
    for name in ("height", "height_smoothed", "hits", "unknown"):
        assert np.array_equal(win.layers[name], full.layers[name][sl], equal_nan=True), name
