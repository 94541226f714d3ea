"""The DAF's compiled kernels against their numpy references: Δρ_min bit for bit, every decision
the same (ties on integer codes and in metres, NaN, borders, per-scan speeds, σ tables,
streaming)."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from tests.conftest import make_block
from workbench.filters import _daf_kernels
from workbench.filters.daf import (
    DynamicAdaptiveFilter,
    daf,
    daf_reference,
    neighbour_dmin,
    neighbour_dmin_reference,
)
from workbench.filters.sigma import SigmaTable

SHAPES = [(1, 1), (1, 5), (5, 1), (2, 2), (2, 3), (3, 2), (3, 3), (7, 11), (0, 3), (3, 0)]


def _image(shape: tuple[int, int], seed: int, *, quantum: float = 0.01) -> np.ndarray:
    """Quantised ranges (many exact ties at one quantum), a few NaN."""
    gen = np.random.default_rng(seed)
    r = np.round(gen.uniform(1.0, 1.1, shape) / quantum) * quantum
    r[gen.random(shape) < 0.15] = np.nan
    return r


@pytest.mark.parametrize("shape", SHAPES)
@pytest.mark.parametrize("neighbourhood", [4, 8])
def test_dmin_kernel_is_the_reference_bit_for_bit(shape, neighbourhood) -> None:
    for seed in range(3):
        r = _image(shape, seed)
        got = neighbour_dmin(r, neighbourhood=neighbourhood)
        want = neighbour_dmin_reference(r, neighbourhood=neighbourhood)
        assert got.dtype == want.dtype and got.shape == want.shape
        np.testing.assert_array_equal(got.view(np.uint64), want.view(np.uint64))


@given(
    arrays(
        np.float64,
        st.tuples(st.integers(1, 6), st.integers(1, 6)),
        elements=st.one_of(
            st.just(np.nan),
            st.just(np.inf),
            st.sampled_from([1.23, 1.24, 1.25, 0.0, -0.0]),
            st.floats(-100, 100),
        ),
    ),
    st.sampled_from([0.0, 0.01, 0.02, 0.5]),
    st.sampled_from([4, 8]),
)
@settings(max_examples=200, deadline=None)
def test_kernels_agree_on_anything(r, sigma, neighbourhood) -> None:
    with np.errstate(invalid="ignore"):  # inf − inf in the reference
        _agree(r, sigma, neighbourhood)


def _agree(r, sigma, neighbourhood) -> None:
    np.testing.assert_array_equal(
        neighbour_dmin(r, neighbourhood=neighbourhood),
        neighbour_dmin_reference(r, neighbourhood=neighbourhood),
    )
    np.testing.assert_array_equal(
        daf(r, sigma=sigma, neighbourhood=neighbourhood),
        daf_reference(r, sigma=sigma, neighbourhood=neighbourhood),
    )


def _code_block(n_scans: int, units: str, seed: int):
    """A block of integer codes (cm or mm) with its ranges: decided on the codes."""
    per = {"cm": 100, "mm": 1000}[units]
    block = make_block(n_scans, 361, seed=seed)
    gen = np.random.default_rng(seed)
    codes = (200 * per // 100 + gen.integers(0, 3 * per // 100, block.ranges.shape)).astype(
        np.uint16
    )
    ranges = codes / per
    ranges[gen.random(ranges.shape) < 0.05] = np.nan
    codes[np.isnan(ranges)] = 8191
    return block.replace(ranges=ranges, codes=codes, meta={**block.meta, "units": units})


@pytest.mark.parametrize("units", ["cm", "mm"])
@pytest.mark.parametrize("neighbourhood", [4, 8])
def test_decisions_on_codes_are_the_reference(units: str, neighbourhood: int) -> None:
    block = _code_block(40, units, seed=3)
    for params in (
        {"sigma": 0.01},
        {"sigma": 0.0},
        {"sigma": 0.01, "v_target": 0.25, "period": 0.04},
        {"sigma": 0.01, "v_robot": np.linspace(0.0, 0.5, 40)},
        {"sigma": SigmaTable(edges=(0.0, 2.1, 10.0), sigma=(0.01, 0.02))},
        {
            "sigma": SigmaTable(edges=(0.0, 2.01, 2.02, 10.0), sigma=(0.02, 0.0, 0.01)),
            "v_target": 0.125,
            "v_robot": np.linspace(0.0, 0.25, 40),
        },
    ):
        got = daf(block, neighbourhood=neighbourhood, **params)
        want = daf_reference(block, neighbourhood=neighbourhood, **params)
        np.testing.assert_array_equal(got, want)
        assert 0 < got.sum() < got.size  # the thresholds cut through these images


@given(
    arrays(
        np.float64,
        st.tuples(st.integers(1, 6), st.integers(1, 6)),
        elements=st.one_of(st.just(np.nan), st.sampled_from([1.23, 1.24, 1.25, 1.3, 2.0, 4.0])),
    ),
    st.sampled_from([0.0, 0.25, 1.0]),
    st.sampled_from([4, 8]),
)
@settings(max_examples=150, deadline=None)
def test_a_sigma_table_with_velocity_is_the_reference(r, v_target, neighbourhood) -> None:
    """Ranges on the band edges and Δρ at the bounds: the band lookup and the ties agree."""
    table = SigmaTable(edges=(0.0, 1.24, 1.3, 4.0, 81.92), sigma=(0.01, 0.0, 0.05, 0.02))
    params = {"sigma": table, "v_target": v_target, "v_robot": 0.25, "period": 0.04}
    np.testing.assert_array_equal(
        daf(r, neighbourhood=neighbourhood, **params),
        daf_reference(r, neighbourhood=neighbourhood, **params),
    )


def test_a_sigma_table_is_decided_by_the_kernel_alone(monkeypatch: pytest.MonkeyPatch) -> None:
    """The default chain's σ(ρ) table and velocity term take the compiled pass, as a static δ
    does (issue 25 item 2): the numpy Δρ_min and eq. (10) are not called."""
    from workbench.filters import daf as daf_module

    block = _code_block(12, "cm", seed=4)
    table = SigmaTable(edges=(0.0, 2.0, 4.0, 8.0, 81.92), sigma=(0.01, 0.012, 0.015, 0.025))
    want = daf_reference(block, sigma=table, v_target=1.0, v_robot=0.25)
    want_metres = daf_reference(block.ranges, sigma=table, v_robot=0.25)

    def refused(*args, **kwargs):
        raise AssertionError("the numpy reference ran on the compiled path")

    monkeypatch.setattr(daf_module, "_decide", refused)
    monkeypatch.setattr(daf_module, "neighbour_dmin_reference", refused)
    np.testing.assert_array_equal(daf(block, sigma=table, v_target=1.0, v_robot=0.25), want)
    np.testing.assert_array_equal(daf(block.ranges, sigma=table, v_robot=0.25), want_metres)


def test_ties_in_metres_are_kept_by_both() -> None:
    r = np.array([[1.23, 1.24, 1.26], [1.23, 1.24, 1.30]])
    want = daf_reference(r, sigma=0.01)
    np.testing.assert_array_equal(daf(r, sigma=0.01), want)
    assert want[0, 0] and want[0, 1] and not want[1, 2]


def test_a_pose_block_is_the_reference() -> None:
    block = make_block(30, 361, seed=8, full=True)
    np.testing.assert_array_equal(
        daf(block, sigma=0.02, v_robot="pose"), daf_reference(block, sigma=0.02, v_robot="pose")
    )


def test_streaming_with_and_without_kernels(monkeypatch: pytest.MonkeyPatch) -> None:
    block = _code_block(25, "cm", seed=5)

    def stream() -> np.ndarray:
        f = DynamicAdaptiveFilter(sigma=0.01, v_target=0.5)
        outs = [f.push(block.scans(slice(i, i + 3))) for i in range(0, 25, 3)]
        outs.append(f.flush())
        return np.concatenate([o.keep for o in outs if o is not None])

    fast = stream()
    monkeypatch.setenv(_daf_kernels.ENV, "0")
    assert not _daf_kernels.enabled()
    np.testing.assert_array_equal(fast, stream())
    np.testing.assert_array_equal(fast, daf_reference(block, sigma=0.01, v_target=0.5))


def test_non_contiguous_input_and_errors() -> None:
    r = _image((12, 30), 4)[::2, ::3]
    np.testing.assert_array_equal(neighbour_dmin(r), neighbour_dmin_reference(r))
    with pytest.raises(ValueError, match=r"ranges must be \(n_scans, n_beams\)"):
        neighbour_dmin(np.ones(3))
    with pytest.raises(ValueError, match="neighbourhood must be 4 or 8, got 6"):
        neighbour_dmin(np.ones((2, 2)), neighbourhood=6)


def test_compile_all_reports_its_time() -> None:
    assert _daf_kernels.compile_all() >= 0.0
