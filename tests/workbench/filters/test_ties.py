"""Ties on quantised ranges (issue 12): every range threshold decides as a plain integer loop on
the sensor's codes does, on cm and on mm data built to sit exactly on the thresholds — decided on
the codes (a block with codes and units), in metres (a bare array), and streamed."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from tests.workbench.filters.helpers import ground_block
from workbench.filters import get
from workbench.filters.cas import CasParams, cas_points
from workbench.filters.daf import daf
from workbench.filters.exact import (
    CODE_TOLERANCE,
    METRES,
    RANGE_TOLERANCE,
    decision_ranges,
)
from workbench.filters.median import median_filter
from workbench.filters.shadow import shadow_filter
from workbench.filters.speckle import speckle_filter
from workbench.filters.temporal_median import temporal_median_filter
from workbench.geometry import Mount
from workbench.scan import ScanBlock

#: codes per metre, and the step (in codes) the tie images are built from: 1 cm in both units
UNITS = {"cm": (100, 1), "mm": (1000, 10)}


def code_block(codes: np.ndarray, units: str) -> ScanBlock:
    """A block as the LMS decoder makes it: ranges = value / 100.0 (cm) or / 1000.0 (mm), NaN
    where the code is 0 (no echo), the raw values as `codes`, the units in `meta`."""
    per_metre = float(UNITS[units][0])
    codes = np.asarray(codes, dtype=np.int64)
    ranges = np.where(codes > 0, codes / per_metre, np.nan)
    n, b = codes.shape
    return ScanBlock(
        t=np.arange(n) * 0.04,
        ranges=ranges,
        angles=np.deg2rad(np.linspace(-30.0, 30.0, b)),
        pan=np.zeros(n),
        tilt=np.zeros(n),
        codes=codes.astype(np.uint16),
        meta={"units": units},
    )


def tie_codes(units: str, seed: int, shape=(12, 17), base: int = 250) -> np.ndarray:
    """An image of integer codes whose neighbours differ by 0, 1 or 2 steps of 1 cm (and one
    code more or less in mm): ties at δ = 1 cm everywhere; a few spikes and dropouts (0)."""
    gen = np.random.default_rng(seed)
    step = UNITS[units][1]
    choices = [0, step, 2 * step] + ([step - 1, step + 1] if step > 1 else [])
    moves = gen.choice(choices, size=shape) * gen.choice([-1, 1], size=shape)
    codes = base * step + np.cumsum(moves, axis=1) + np.cumsum(moves[:, :1], axis=0)
    spikes = gen.random(shape) < 0.05
    codes[spikes] += gen.integers(5, 60, spikes.sum()) * step
    codes[gen.random(shape) < 0.05] = 0
    return codes


def _streamed(name: str, params: dict, block: ScanBlock, seed: int) -> np.ndarray:
    gen = np.random.default_rng(seed)
    n = block.n_scans
    cuts = np.sort(gen.choice(np.arange(1, n), size=3, replace=False)).tolist()
    stream = get(name).stream(params, mount=Mount())
    outs = [stream.push(block.scans(slice(a, b))) for a, b in itertools.pairwise([0, *cuts, n])]
    outs.append(stream.flush())
    return ScanBlock.concat([o for o in outs if o is not None]).keep


def check_all_ways(name: str, params: dict, block: ScanBlock, want: np.ndarray, fn) -> None:
    """The filter on codes, on bare metres, on the block without codes, and streamed, all equal
    to the integer reference `want`."""
    assert decision_ranges(block)[1].quantised
    np.testing.assert_array_equal(fn(block), want, err_msg="on the codes")
    plain = block.replace(codes=None)
    assert not decision_ranges(plain)[1].quantised
    np.testing.assert_array_equal(fn(plain), want, err_msg="in metres")
    np.testing.assert_array_equal(get(name).batch(block, params), want, err_msg="registry")
    for seed in range(2):
        np.testing.assert_array_equal(_streamed(name, params, block, seed), want, err_msg="stream")


# -- the helper ----------------------------------------------------------------------------------


def test_the_issue_example_is_kept() -> None:
    assert 1.24 - 1.23 > 0.01  # the float trap
    assert daf([[1.23, 1.24]], sigma=0.01).all()
    assert daf(code_block([[123, 124]], "cm"), sigma=0.01).all()
    assert not daf(code_block([[123, 125]], "cm"), sigma=0.01).any()
    assert daf(code_block([[1230, 1240]], "mm"), sigma=0.01).all()
    assert not daf(code_block([[1230, 1241]], "mm"), sigma=0.01).any()


def test_tolerances_are_far_below_the_resolution_and_far_above_float_error() -> None:
    assert RANGE_TOLERANCE <= 1e-3 / 1e5  # 1 mm, the finest LMS unit
    assert CODE_TOLERANCE * 1e-3 <= RANGE_TOLERANCE  # in mm codes
    worst = max(abs((a + 1) / 100 - a / 100 - 0.01) for a in range(8192))
    assert worst < RANGE_TOLERANCE / 1e3
    assert METRES.le(1.24 - 1.23, 0.01) and not METRES.gt(1.24 - 1.23, 0.01)
    assert not METRES.le(0.01 + 2e-9, 0.01)


def test_codes_that_are_not_the_readings_are_not_used() -> None:
    block = code_block([[123, 124, 125]], "cm")
    # the simulator's convention before: codes only for the special values (0 elsewhere)
    assert not decision_ranges(block.replace(codes=np.zeros((1, 3), np.uint16)))[1].quantised
    assert not decision_ranges(block.replace(meta={}))[1].quantised
    assert not decision_ranges(block.replace(meta={"units": "m (codes: cm)"}))[1].quantised
    image, scale = decision_ranges(block)
    assert scale.per_metre == 100.0 and image.tolist() == [[123.0, 124.0, 125.0]]
    edited = block.replace(ranges=np.array([[1.23, 1.24, 1.2501]]))
    assert not decision_ranges(edited)[1].quantised
    no_echo = code_block([[0, 124]], "cm")  # the code of a reading without echo is not read
    assert decision_ranges(no_echo.replace(codes=np.array([[8191, 124]], np.uint16)))[1].quantised
    empty = code_block(np.zeros((0, 3), np.int64), "cm")
    assert decision_ranges(empty)[1].quantised and daf(empty, sigma=0.01).shape == (0, 3)


# -- DAF (eq. 9-10) ----------------------------------------------------------------------------------


def ref_daf(codes: np.ndarray, delta: int) -> np.ndarray:
    n, b = codes.shape
    keep = np.zeros((n, b), bool)
    for i in range(n):
        for j in range(b):
            if codes[i, j] == 0:
                continue
            diffs = [
                abs(int(codes[i + di, j + dj]) - int(codes[i, j]))
                for di, dj in ((-1, 0), (1, 0), (0, -1), (0, 1))
                if 0 <= i + di < n and 0 <= j + dj < b and codes[i + di, j + dj] != 0
            ]
            keep[i, j] = bool(diffs) and min(diffs) <= delta
    return keep


@pytest.mark.parametrize("units", ["cm", "mm"])
@pytest.mark.parametrize("seed", range(3))
def test_daf_equals_an_integer_loop(units: str, seed: int) -> None:
    codes = tie_codes(units, seed)
    block = code_block(codes, units)
    step = UNITS[units][1]
    # δ = σ = 1 cm, and δ = 1 cm + (0.2 + 0.05) m/s · 0.04 s = 2 cm
    for params, delta in (
        ({"sigma": 0.01}, step),
        ({"sigma": 0.01, "v_target": 0.2, "v_robot": 0.05}, 2 * step),
    ):
        want = ref_daf(codes, delta)
        assert 0 < want.sum() < want.size

        def fn(b, params=params):
            return daf(b, **params)

        check_all_ways("daf", params, block, want, fn)


# -- 3 x 3 median ----------------------------------------------------------------------------------


def ref_median(codes: np.ndarray, twice_limit: int) -> np.ndarray:
    """|c − median| <= limit in doubled integers (an even window's median is a half code, and
    so may be the limit): |2c − 2·median| <= 2·limit."""
    n, b = codes.shape
    keep = np.zeros((n, b), bool)
    for i in range(n):
        for j in range(b):
            if codes[i, j] == 0:
                continue
            window = sorted(
                int(codes[a, c])
                for a in range(max(0, i - 1), min(n, i + 2))
                for c in range(max(0, j - 1), min(b, j + 2))
                if codes[a, c] != 0
            )
            m = len(window)
            twice_median = window[(m - 1) // 2] + window[m // 2]
            keep[i, j] = abs(2 * int(codes[i, j]) - twice_median) <= twice_limit
    return keep


@pytest.mark.parametrize("units", ["cm", "mm"])
@pytest.mark.parametrize("seed", range(3))
def test_median_equals_an_integer_loop(units: str, seed: int) -> None:
    codes = tie_codes(units, seed)
    block = code_block(codes, units)
    step = UNITS[units][1]
    # k · σ = 1, 1.5 and 2 cm: deviations of whole and of half steps sit on the limit
    for k in (1.0, 1.5, 2.0):
        params = {"k": k, "sigma": 0.01}
        want = ref_median(codes, round(2 * k * step))
        assert 0 < want.sum() < want.size

        def fn(b, params=params):
            return median_filter(b, **params)

        check_all_ways("median", params, block, want, fn)


# -- temporal median -------------------------------------------------------------------------------


def ref_temporal_median(codes: np.ndarray, n_obs: int, limit: int) -> np.ndarray:
    n, b = codes.shape
    keep = np.zeros((n, b), bool)
    for i in range(n):
        for j in range(b):
            if codes[i, j] == 0:
                continue
            buf = sorted(
                int(codes[a, j]) for a in range(max(0, i - n_obs + 1), i + 1) if codes[a, j]
            )
            lower_median = buf[(len(buf) - 1) // 2]
            keep[i, j] = abs(int(codes[i, j]) - lower_median) <= limit
    return keep


@pytest.mark.parametrize("units", ["cm", "mm"])
@pytest.mark.parametrize("seed", range(3))
def test_temporal_median_equals_an_integer_loop(units: str, seed: int) -> None:
    # along each beam the readings change by 0, 1 or 2 cm from scan to scan
    codes = tie_codes(units, seed).T.copy()
    block = code_block(codes, units)
    step = UNITS[units][1]
    for n_obs, k in ((3, 1.0), (5, 2.0)):
        params = {"number_of_observations": n_obs, "k": k, "sigma": 0.01}
        want = ref_temporal_median(codes, n_obs, int(k * step))
        assert 0 < want.sum() < want.size

        def fn(b, params=params):
            return temporal_median_filter(b, **params)

        check_all_ways("temporal-median", params, block, want, fn)


# -- speckle (distance mode) -----------------------------------------------------------------------


def ref_speckle(codes: np.ndarray, d: int, window: int, max_range: int) -> np.ndarray:
    n, b = codes.shape
    keep = np.zeros((n, b), bool)
    for i in range(n):
        valid = [False] * b
        for s in range(b - window + 1):
            ok = codes[i, s] != 0 and all(
                codes[i, s + k] != 0 and abs(int(codes[i, s + k]) - int(codes[i, s])) <= d
                for k in range(1, window)
            )
            for k in range(window):
                valid[s + k] |= ok or int(codes[i, s + k]) > max_range
        keep[i] = [valid[j] and codes[i, j] != 0 for j in range(b)]
    return keep


@pytest.mark.parametrize("units", ["cm", "mm"])
@pytest.mark.parametrize("seed", range(3))
def test_speckle_equals_an_integer_loop(units: str, seed: int) -> None:
    codes = tie_codes(units, seed)
    block = code_block(codes, units)
    per_metre, step = UNITS[units]
    # max_range at a code that occurs: a reading exactly at max_range is filtered, not spared
    max_code = int(np.percentile(codes[codes > 0], 80))
    for window, d_cm in ((2, 1), (3, 2)):
        params = {
            "max_range": max_code / per_metre,
            "max_range_difference": d_cm / 100,
            "filter_window": window,
        }
        want = ref_speckle(codes, d_cm * step, window, max_code)
        assert 0 < want.sum() < want.size

        def fn(b, params=params):
            return speckle_filter(b, **params)

        check_all_ways("speckle", params, block, want, fn)


# -- shadow ------------------------------------------------------------------------------------------


def ref_shadow(codes: np.ndarray, angles: np.ndarray, neighbors: int) -> np.ndarray:
    """ROS ScanShadowsFilter (window 1, 10°/170°): the angle test on the codes (the test is
    scale-free), then every reading within `neighbors` beams strictly farther than a shadow
    start — in integer codes — is deleted."""
    tmin, tmax = np.tan(np.deg2rad(10.0)), -abs(np.tan(np.deg2rad(170.0)))
    n, b = codes.shape
    keep = codes != 0
    for i in range(n):
        start = []
        for j in range(b):
            s = False
            for y in (-1, 1):
                if codes[i, j] and 0 <= j + y < b and codes[i, j + y]:
                    r1, r2 = float(codes[i, j]), float(codes[i, j + y])
                    th = angles[j + y] - angles[j]
                    den = r1 - r2 * np.cos(th)
                    if den == 0:
                        continue
                    t = r2 * abs(np.sin(th)) / den
                    s |= tmax < t < tmin
            start.append(s)
        for j in range(b):
            for k in range(max(0, j - neighbors), min(b, j + neighbors + 1)):
                if start[k] and codes[i, j] and int(codes[i, k]) < int(codes[i, j]):
                    keep[i, j] = False
    return keep


@pytest.mark.parametrize("units", ["cm", "mm"])
@pytest.mark.parametrize("seed", range(3))
def test_shadow_equals_an_integer_loop(units: str, seed: int) -> None:
    gen = np.random.default_rng(seed)
    step = UNITS[units][1]
    n, b = 8, 40
    # a wall at 3 m behind a post at 1.5 m: depth edges; beside each edge readings at the
    # post's own range (ties: not farther, kept) and one code farther (deleted)
    codes = np.full((n, b), 300 * step)
    for i in range(n):
        lo = int(gen.integers(5, 25))
        codes[i, lo : lo + 6] = 150 * step
        codes[i, lo - 2] = 150 * step  # a tie beside the edge
        codes[i, lo + 8] = 150 * step + 1  # one code farther than the post
    codes[gen.random((n, b)) < 0.05] = 0
    block = code_block(codes, units)
    params = {"neighbors": 3}
    want = ref_shadow(codes, block.angles, 3)
    assert 0 < want.sum() < want.size

    def fn(b):
        return shadow_filter(b, **params)

    check_all_ways("shadow", params, block, want, fn)


# -- CAS-style heights -------------------------------------------------------------------------------


def ref_cas(cells, heights, scans, p: CasParams, dh: int) -> np.ndarray:
    """Integer heights (codes of 1 cm or 1 mm): cell max, certain-neighbour median (doubled),
    |2h − 2·median| <= 2·Δh."""
    by_cell = {}
    for k, c in enumerate(cells):
        by_cell.setdefault(c, []).append(k)
    info = {c: (len({scans[k] for k in m}), max(heights[k] for k in m)) for c, m in by_cell.items()}
    keep = np.zeros(len(cells), bool)
    for (cx, cy), members in by_cell.items():
        certainty, h = info[(cx, cy)]
        nbh = sorted(
            info[(cx + dx, cy + dy)][1]
            for dx in (-1, 0, 1)
            for dy in (-1, 0, 1)
            if (dx or dy) and (cx + dx, cy + dy) in info and info[(cx + dx, cy + dy)][0] >= p.c_min
        )
        ok = certainty >= p.c_min and len(nbh) >= p.min_neighbours
        if ok and nbh:
            m = len(nbh)
            ok = abs(2 * h - nbh[(m - 1) // 2] - nbh[m // 2]) <= 2 * dh
        for k in members:
            keep[k] = ok
    return keep


@pytest.mark.parametrize("units", ["cm", "mm"])
@pytest.mark.parametrize("seed", range(3))
def test_cas_heights_equal_an_integer_loop(units: str, seed: int) -> None:
    gen = np.random.default_rng(seed)
    per_metre, step = UNITS[units]
    # a 12 x 12 patch of 5 cm cells, heights in whole steps of 1 cm (3 cm = Δh: ties)
    cells, heights, scans = [], [], []
    for cx, cy in itertools.product(range(12), range(12)):
        level = int(gen.choice([0, 1, 2, 3, 4, 6])) * step
        for _ in range(int(gen.integers(1, 5))):
            cells.append((cx, cy))
            heights.append(level + int(gen.choice([0, 0, 0, step, 3 * step])))
            scans.append(int(gen.integers(0, 4)))
    cell = 0.05
    pts = np.array(
        [
            ((cx + 0.5) * cell, (cy + 0.5) * cell, h / per_metre)
            for (cx, cy), h in zip(cells, heights, strict=True)
        ]
    )
    for extra in ({}, {"c_min": 1, "min_neighbours": 3}):
        p = CasParams(cell=cell, delta_h=0.03, **extra)
        want = ref_cas(cells, heights, scans, p, 3 * step)
        assert 0 < want.sum() < want.size
        np.testing.assert_array_equal(cas_points(pts, np.array(scans), p), want)


# -- streaming on quantised data with codes ----------------------------------------------------------


@pytest.mark.parametrize("units", ["cm", "mm"])
@pytest.mark.parametrize(
    ("name", "params"),
    [
        ("daf", {"sigma": 0.01, "v_robot": "pose"}),
        ("median", {"k": 1.0}),
        ("temporal-median", {"k": 1.0}),
        ("speckle", {"max_range": 80.0, "max_range_difference": 0.01, "filter_window": 2}),
        ("shadow", {"neighbors": 3}),
        ("cas", {"window": 6, "margin": 2}),
    ],
    ids=str,
)
def test_streaming_equals_batch_on_codes(units: str, name: str, params: dict) -> None:
    per_metre = UNITS[units][0]
    block = ground_block(20, 41, seed=5, spikes=0.05)
    codes = np.rint(np.nan_to_num(block.ranges) * per_metre).astype(np.uint16)
    block = block.replace(
        ranges=np.where(codes > 0, codes / per_metre, np.nan), codes=codes, meta={"units": units}
    )
    assert decision_ranges(block)[1].quantised
    want = get(name).batch(block, params, mount=Mount())
    for seed in range(2):
        np.testing.assert_array_equal(_streamed(name, params, block, seed), want)
