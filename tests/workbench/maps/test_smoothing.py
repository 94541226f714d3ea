"""Smoothing and gap filling (eq. 11): known answers, the paper's literal form, the fast form."""

from __future__ import annotations

import math

import numpy as np
import pytest

from workbench.maps.heightmap import HeightMap
from workbench.maps.smoothing import fill_gaps, fill_gaps_at, gaussian_kernel, patch_size, smooth

# -- the map ----------------------------------------------------------------------------------


def _pts(*rows):
    return np.array(rows, dtype=np.float64)


# -- eq. (11) ---------------------------------------------------------------------------------


def test_gaussian_kernel_r1_k1():
    w = gaussian_kernel(1, 1.0)
    e1, e2 = math.exp(-1), math.exp(-2)
    assert np.allclose(w, [[e2, e1, e2], [e1, 1, e1], [e2, e1, e2]])
    with pytest.raises(ValueError, match="radius must be an integer >= 1, got 0"):
        gaussian_kernel(0)
    with pytest.raises(ValueError, match="k must be > 0"):
        gaussian_kernel(1, 0.0)


def test_normalised_smoothing_of_a_field_with_a_hole_equals_the_hand_computation():
    e1, e2 = math.exp(-1), math.exp(-2)
    h = np.array(
        [
            [0.0, 0.0, 0.0, 0.0],
            [0.0, 0.1, np.nan, 0.0],
            [0.0, 0.0, 0.2, 0.0],
            [np.nan, np.nan, np.nan, np.nan],
        ]
    )
    s = smooth(h, radius=1, k=1.0, min_weight=0.4)
    # the hole at (1, 2): known neighbours (0,1)(0,2)(0,3)(1,1)(1,3)(2,1)(2,2)(2,3)
    num = e1 * 0.1 + e1 * 0.2  # (1,1) left and (2,2) below are direct neighbours
    den = 4 * e1 + 4 * e2
    assert s[1, 2] == pytest.approx(num / den)
    # a known cell: normalised over its known neighbours, (1,1) has all 8 known but (1,2)
    den11 = 1 + 3 * e1 + 4 * e2
    num11 = 0.1 + e2 * 0.2
    assert s[1, 1] == pytest.approx(num11 / den11)
    # corner (0,0): neighbours beyond the array are unknown
    assert s[0, 0] == pytest.approx((e2 * 0.1) / (1 + 2 * e1 + e2))
    # the bottom row is unknown: (3,1) sees row 2 only, (2,1) direct and (2,0), (2,2) diagonal
    w31 = e1 + 2 * e2
    assert w31 / (1 + 4 * e1 + 4 * e2) < 0.4
    assert np.isnan(s[3]).all()
    # with a lower threshold the row fills from above
    s2 = smooth(h, min_weight=0.2)
    assert s2[3, 1] == pytest.approx((e2 * 0.2) / w31)


def test_gap_between_two_known_rows_is_filled_and_far_unknown_stays_unknown():
    h = np.full((7, 5), np.nan)
    h[1] = 0.1
    h[3] = 0.3
    s = smooth(h)
    assert np.allclose(s[2, 1:4], 0.2)  # symmetric gap → mean of the rows
    assert np.isnan(s[5]).all() and np.isnan(s[6]).all()
    filled = fill_gaps(h, s)
    assert np.array_equal(filled[1], h[1]) and np.array_equal(filled[3], h[3])
    assert np.allclose(filled[2, 1:4], 0.2)


def _paper_literal(a, radius, k):
    """Eq. (11) as printed, with two loops: unknown and out-of-array cells are 0."""
    n_x, n_y = a.shape
    out = np.zeros_like(a)
    wsum = sum(
        math.exp(-k * (i * i + j * j))
        for i in range(-radius, radius + 1)
        for j in range(-radius, radius + 1)
    )
    for m in range(n_x):
        for n in range(n_y):
            acc = 0.0
            for i in range(-radius, radius + 1):
                for j in range(-radius, radius + 1):
                    if 0 <= m + i < n_x and 0 <= n + j < n_y and not math.isnan(a[m + i, n + j]):
                        acc += a[m + i, n + j] * math.exp(-k * (i * i + j * j))
            out[m, n] = acc / wsum
    return out


@pytest.mark.parametrize(("radius", "k"), [(1, 1.0), (2, 0.5), (1, 3.0)])
def test_paper_mode_equals_eq_11_literally(radius, k):
    gen = np.random.default_rng(11)
    a = gen.integers(-3, 8, (9, 7)).astype(float)
    a[gen.random(a.shape) < 0.2] = np.nan
    got = smooth(a, radius=radius, k=k, mode="paper")
    assert np.allclose(got, _paper_literal(a, radius, k), rtol=0, atol=1e-12)


def test_to_layers_paper_mode_smooths_the_quantised_heights():
    hm = HeightMap()
    hm.add_points(_pts([0.01, 0.01, 0.05], [0.04, 0.01, 0.01]), [0.0, 0.0])
    layers = hm.to_layers(mode="paper")
    a = np.array([[0.04], [0.0]])  # cells (0, 0) and (1, 0) quantised: 2 quanta, 0 quanta
    ref = _paper_literal(np.pad(a, 1), 1, 1.0)[1:-1, 1:-1]
    assert np.allclose(layers.layers["height_smoothed"], ref)


def test_smooth_rejects_bad_input():
    with pytest.raises(ValueError, match="2-D"):
        smooth(np.zeros(3))
    with pytest.raises(ValueError, match="mode must be 'normalised' or 'paper', got 'x'"):
        smooth(np.zeros((3, 3)), mode="x")
    with pytest.raises(ValueError, match=r"min_weight must be in \[0, 1\], got 1.5"):
        smooth(np.zeros((3, 3)), min_weight=1.5)
    with pytest.raises(ValueError, match="aggregate must be 'max', 'mean' or 'last', got 'min'"):
        HeightMap(aggregate="min")


# -- the gap filling at single cells against `smooth` ------------------------------------------


@pytest.mark.parametrize(
    ("radius", "k", "min_weight", "unknown"),
    [(1, 1.0, 0.4, 0.5), (1, 0.3, 0.2, 0.3), (1, 2.0, 0.3, 0.2), (2, 1.0, 0.4, 0.5)],
)
def test_fill_gaps_at_equals_fill_gaps_of_smooth_on_each_patch(radius, k, min_weight, unknown):
    gen = np.random.default_rng(21)
    r, size = radius, patch_size(radius)
    patches = gen.normal(0.0, 0.03, (1500, size, size))
    patches[gen.random(patches.shape) < unknown] = np.nan
    patches[:20] = np.nan  # wholly unknown
    got = fill_gaps_at(patches, radius=r, k=k, min_weight=min_weight)
    want = np.stack(
        [
            fill_gaps(p, smooth(p, radius=r, k=k, min_weight=min_weight))[r : r + 3, r : r + 3]
            for p in patches
        ]
    ).reshape(-1, 9)
    assert got.shape == (1500, 9)
    assert np.array_equal(np.isnan(got), np.isnan(want))
    assert np.allclose(got, want, rtol=0, atol=1e-15, equal_nan=True)
    inner = patches[:, r : r + 3, r : r + 3].reshape(-1, 9)
    known = np.isfinite(inner)
    assert np.array_equal(got[known], inner[known])  # known cells keep their own height
    assert (np.isfinite(got) & ~known).sum() > 1000  # and many holes were filled
    no_holes = np.nan_to_num(patches[20:40])
    assert np.array_equal(
        fill_gaps_at(no_holes, radius=r), no_holes[:, r : r + 3, r : r + 3].reshape(-1, 9)
    )


def test_fill_gaps_at_rejects_a_patch_of_the_wrong_size():
    with pytest.raises(ValueError, match=r"patches must be \(u, 7, 7\) for radius 2"):
        fill_gaps_at(np.zeros((2, 5, 5)), radius=2)
