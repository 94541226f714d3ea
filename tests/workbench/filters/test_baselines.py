"""The baselines against slow, obviously correct references over grids of parameters."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from workbench.filters import get
from workbench.filters.median import median3x3, median_filter
from workbench.filters.shadow import shadow_filter
from workbench.filters.sigma import SigmaTable
from workbench.filters.speckle import speckle_filter
from workbench.filters.temporal_median import temporal_median, temporal_median_filter
from workbench.scan import ScanBlock

nan = np.nan


def _block(ranges: np.ndarray, resolution_deg: float = 0.5) -> ScanBlock:
    n, b = ranges.shape
    angles = np.deg2rad(-90.0 + resolution_deg * np.arange(b))
    return ScanBlock(
        t=np.arange(n) * 0.04, ranges=ranges, angles=angles, pan=np.zeros(n), tilt=np.zeros(n)
    )


def _scene(seed: int, n: int = 6, b: int = 40) -> np.ndarray:
    """Piecewise-constant depth with steps (edges, shadows), noise, spikes and NaN."""
    gen = np.random.default_rng(seed)
    levels = gen.uniform(0.5, 6.0, 6)
    edges = np.sort(gen.integers(0, b, 5))
    base = levels[np.searchsorted(edges, np.arange(b), side="right")]
    r = base[None, :] + gen.normal(0, 0.01, (n, b))
    spikes = gen.random((n, b)) < 0.05
    r[spikes] = gen.uniform(0.3, 8.0, spikes.sum())
    r[gen.random((n, b)) < 0.08] = nan
    return r


# -- 3x3 median ----------------------------------------------------------------------------------


def slow_median3x3(r):
    n, b = r.shape
    out = np.full((n, b), nan)
    for i in range(n):
        for j in range(b):
            vals = [
                r[a, c]
                for a in range(i - 1, i + 2)
                for c in range(j - 1, j + 2)
                if 0 <= a < n and 0 <= c < b and np.isfinite(r[a, c])
            ]
            if vals:
                out[i, j] = np.median(vals)
    return out


@pytest.mark.parametrize("seed", range(3))
def test_median3x3_equals_a_slow_loop(seed: int) -> None:
    r = _scene(seed, 5, 12)
    np.testing.assert_allclose(median3x3(r), slow_median3x3(r), equal_nan=True)
    table = SigmaTable(edges=(0.0, 3.0, 10.0), sigma=(0.01, 0.05))
    med = slow_median3x3(r)
    for k, sigma in itertools.product((1.0, 3.0), (0.01, 0.2, table)):
        s = sigma(r) if isinstance(sigma, SigmaTable) else sigma
        want = np.isfinite(r) & (np.abs(r - med) <= k * s)
        np.testing.assert_array_equal(median_filter(r, k=k, sigma=sigma), want)


def test_median_removes_a_spike_and_keeps_an_edge() -> None:
    r = np.array([[2.0, 2.0, 4.0, 4.0]] * 3)
    assert median_filter(r, k=3.0, sigma=0.01).all()  # a clean step: every window agrees
    r[1, 0] = 9.0
    keep = median_filter(r, k=3.0, sigma=0.01)
    assert not keep[1, 0]
    assert keep[1, 1:].all() and keep[:, 2:].all()
    # at the top-left border the window has 6 readings {2, 2, 2, 4, 4, 9}: median 3, so the
    # 2.0 beside the step is lost too — the median's known weakness at edges
    assert not keep[0, 1]


# -- temporal median -----------------------------------------------------------------------------


def slow_temporal_median(r, n_obs):
    n, b = r.shape
    out = np.full((n, b), nan)
    for i in range(n):
        for j in range(b):
            vals = sorted(v for v in r[max(0, i - n_obs + 1) : i + 1, j] if np.isfinite(v))
            if vals:
                out[i, j] = vals[(len(vals) - 1) // 2]  # lower median (Wirth, n/2 - 1 if even)
    return out


@pytest.mark.parametrize("n_obs", [1, 2, 3, 5])
def test_temporal_median_equals_a_slow_loop(n_obs: int) -> None:
    r = _scene(n_obs, 12, 9)
    med = slow_temporal_median(r, n_obs)
    np.testing.assert_array_equal(temporal_median(r, number_of_observations=n_obs), med)
    for k in (1.0, 3.0):
        want = np.isfinite(r) & (np.abs(r - med) <= k * 0.02)
        got = temporal_median_filter(r, number_of_observations=n_obs, k=k, sigma=0.02)
        np.testing.assert_array_equal(got, want)


def test_temporal_median_is_the_lower_median() -> None:
    r = np.array([[1.0], [3.0], [2.0], [10.0]])
    np.testing.assert_array_equal(temporal_median(r, number_of_observations=4)[:, 0], [1, 1, 2, 2])


# -- shadow (ROS ScanShadowsFilter) ----------------------------------------------------------------


def slow_shadow(r, inc, min_angle, max_angle, window, neighbors, remove_start):
    """The ROS loop, one reading at a time (scan_shadow_detector.cpp + scan_shadows_filter)."""
    tmin = abs(np.tan(np.deg2rad(min_angle)))
    tmax = -abs(np.tan(np.deg2rad(max_angle)))
    n, b = r.shape
    deleted = np.zeros((n, b), bool)
    for s in range(n):
        for i in range(b):
            for y in range(-window, window + 1):
                j = i + y
                if j < 0 or j >= b or j == i:
                    continue
                with np.errstate(divide="ignore", invalid="ignore"):
                    t = r[s, j] * abs(np.sin(y * inc)) / (r[s, i] - r[s, j] * np.cos(y * inc))
                if t < tmin and t > tmax:
                    for k in range(max(0, i - neighbors), min(b - 1, i + neighbors) + 1):
                        if r[s, i] < r[s, k]:
                            deleted[s, k] = True
                    if remove_start:
                        deleted[s, i] = True
    return np.isfinite(r) & ~deleted


def test_shadow_known_answer() -> None:
    block = _block(np.array([[1.0, 1.0, 1.0, 3.0, 5.0, 5.0, 5.0]]))
    keep = shadow_filter(block, neighbors=1)
    np.testing.assert_array_equal(keep, [[1, 1, 1, 0, 0, 1, 1]])


@pytest.mark.parametrize("seed", range(2))
def test_shadow_equals_the_ros_loop_over_a_parameter_grid(seed: int) -> None:
    r = _scene(seed + 10, 3, 30)
    block = _block(r)
    inc = np.deg2rad(0.5)
    for min_a, max_a, window, nb, start in itertools.product(
        (5.0, 10.0, 30.0), (150.0, 170.0), (1, 3), (0, 2, 20), (False, True)
    ):
        got = shadow_filter(
            block,
            min_angle_deg=min_a,
            max_angle_deg=max_a,
            window=window,
            neighbors=nb,
            remove_shadow_start_point=start,
        )
        want = slow_shadow(r, inc, min_a, max_a, window, nb, start)
        np.testing.assert_array_equal(got, want, err_msg=f"{min_a} {max_a} {window} {nb} {start}")


# -- speckle (ROS LaserScanSpeckleFilter) -----------------------------------------------------------


def slow_speckle(r, inc, filter_type, max_range, d, w):
    """The ROS loops (speckle_filter.h), one scan and one window at a time."""
    n, b = r.shape
    keep = np.zeros((n, b), bool)
    for s in range(n):
        rr = r[s]
        valid = [False] * b
        for idx in range(b - w + 1):
            if filter_type == "distance":
                ok = not np.isnan(rr[idx])
                for k in range(1, w):
                    if idx + k < b and (np.isnan(rr[idx + k]) or abs(rr[idx + k] - rr[idx]) > d):
                        ok = False
            else:
                count = 0
                for y in range(-w, w + 1):
                    j = idx + y
                    if j < 0 or j >= b or j == idx or np.isnan(rr[j]):
                        continue
                    dist = np.sqrt(
                        rr[idx] ** 2 + rr[j] ** 2 - 2 * rr[idx] * rr[j] * np.cos(y * inc)
                    )
                    if dist <= d:
                        count += 1
                ok = count >= w
            for k in range(w):
                if idx + k < b:
                    valid[idx + k] = valid[idx + k] or ok or rr[idx + k] > max_range
        keep[s] = np.array(valid) & np.isfinite(rr)
    return keep


def test_speckle_known_answer() -> None:
    block = _block(np.array([[1.0, 1.01, 3.0, 1.02, 1.0, nan, 1.0]]))
    keep = speckle_filter(block, max_range=50.0, max_range_difference=0.1, filter_window=2)
    np.testing.assert_array_equal(keep, [[1, 1, 0, 1, 1, 0, 0]])
    # readings beyond max_range are never removed
    keep = speckle_filter(block, max_range=2.0, max_range_difference=0.1, filter_window=2)
    np.testing.assert_array_equal(keep, [[1, 1, 1, 1, 1, 0, 0]])


@pytest.mark.parametrize("filter_type", ["distance", "radius_outlier"])
def test_speckle_equals_the_ros_loop_over_a_parameter_grid(filter_type: str) -> None:
    r = _scene(3, 3, 25)
    block = _block(r)
    inc = np.deg2rad(0.5)
    for w, d, max_range in itertools.product((1, 2, 3, 4), (0.05, 0.4), (2.0, 100.0)):
        got = speckle_filter(
            block,
            filter_type=filter_type,
            max_range=max_range,
            max_range_difference=d,
            filter_window=w,
        )
        want = slow_speckle(r, inc, filter_type, max_range, d, w)
        np.testing.assert_array_equal(got, want, err_msg=f"{w} {d} {max_range}")


def test_speckle_rejects_a_window_wider_than_the_scan() -> None:
    with pytest.raises(ValueError, match=r"filter_window must be in 1 … n_beams \(3\), got 4"):
        speckle_filter(_block(np.ones((1, 3))), filter_window=4)
    with pytest.raises(ValueError, match="filter_type must be 'distance' or 'radius_outlier'"):
        speckle_filter(_block(np.ones((1, 3))), filter_type="median", filter_window=2)


# -- defaults are the reference's ----------------------------------------------------------------------


def test_defaults_follow_the_reference() -> None:
    shadow = get("shadow").params()
    assert (shadow.min_angle_deg, shadow.max_angle_deg, shadow.window, shadow.neighbors) == (
        10,
        170,
        1,
        20,
    )
    assert shadow.remove_shadow_start_point is False
    speckle = get("speckle").params()
    assert (
        speckle.filter_type,
        speckle.max_range,
        speckle.max_range_difference,
        speckle.filter_window,
    ) == (
        "distance",
        2.0,
        0.4,
        4,
    )
    assert get("temporal-median").params().number_of_observations == 5
    sor, ror = get("sor").params(), get("ror").params()
    assert (sor.nb_neighbors, sor.std_ratio, ror.nb_points, ror.radius) == (20, 2.0, 16, 0.05)
    cas = get("cas").params()
    assert (cas.cell, cas.c_min, cas.min_neighbours) == (0.05, 2, 2)
    assert cas.height_tolerance == pytest.approx(0.03)
