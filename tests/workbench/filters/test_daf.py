"""The DAF (PAPER §4): the worked example, hand-made range images, a slow oracle, streaming."""

from __future__ import annotations

import itertools
from decimal import Decimal

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from tests.conftest import make_block
from workbench.filters import get
from workbench.filters.chainfiles import resolve_sigma_file
from workbench.filters.daf import (
    DafParams,
    DynamicAdaptiveFilter,
    daf,
    neighbour_dmin,
    robot_speed,
    threshold,
)
from workbench.filters.sigma import SigmaTable
from workbench.scan import ScanBlock
from workbench.schema import ConfigError

nan = np.nan


# -- eq. (10) -------------------------------------------------------------------------------------


def test_worked_example_gives_8_cm() -> None:
    # PAPER §4: σ = 3 cm, pedestrians 100 cm/s, robot 25 cm/s, ρ = 400 cm -> δ = 8 cm
    assert threshold(4.0, sigma=0.03, v_target=1.0, v_robot=0.25) == pytest.approx(0.08)
    table = SigmaTable(edges=(0.0, 2.0, 10.0), sigma=(0.01, 0.03))
    assert threshold(4.0, sigma=table, v_target=1.0, v_robot=0.25) == pytest.approx(0.08)
    assert threshold(1.0, sigma=table, v_target=-1.0, v_robot=-0.25) == pytest.approx(0.06)


def test_threshold_per_scan_speed_broadcasts_over_beams() -> None:
    rho = np.full((2, 3), 4.0)
    d = threshold(rho, sigma=0.01, v_target=0.0, v_robot=np.array([0.0, 0.5]), period=0.1)
    np.testing.assert_allclose(d, [[0.01] * 3, [0.06] * 3])


# -- hand-made 3 x 4 range images -----------------------------------------------------------------


def test_isolated_spike_is_removed_and_its_neighbours_kept() -> None:
    r = np.full((3, 4), 2.0)
    r[1, 1] = 5.0
    keep = daf(r, sigma=0.01)
    expected = np.ones((3, 4), bool)
    expected[1, 1] = False
    np.testing.assert_array_equal(keep, expected)


def test_step_edge_is_kept() -> None:
    # a depth step between beams 1 and 2 seen in every scan: the same beam agrees over time
    r = np.array([[2.0, 2.0, 4.0, 4.0]] * 3)
    assert daf(r, sigma=0.01).all()


def test_nan_readings_are_never_neighbours_and_never_kept() -> None:
    r = np.array(
        [
            [nan, 2.000, nan, 3.0],
            [2.000, 2.005, 9.0, 3.0],
            [nan, nan, nan, 3.0],
        ]
    )
    keep = daf(r, sigma=0.01)
    expected = np.array(
        [
            [False, True, False, True],
            [True, True, False, True],  # 9.0: its only valid neighbours are 2.005 and 3.0
            [False, False, False, True],
        ]
    )
    np.testing.assert_array_equal(keep, expected)


def test_reading_with_no_valid_neighbour_is_not_kept() -> None:
    r = np.array([[nan, nan, nan, 2.0], [nan, 2.0, nan, 2.0], [nan, nan, nan, 2.0]])
    keep = daf(r, sigma=10.0)  # any δ: (1, 1) has nothing to compare with
    assert not keep[1, 1]
    assert keep[:, 3].all()


def test_image_borders_have_fewer_neighbours() -> None:
    r = np.array(
        [
            [1.0, 1.5, 2.0, 2.0],
            [1.7, 3.0, 3.0, 2.2],
            [4.0, 3.0, 3.0, 2.0],
        ]
    )
    keep = daf(r, sigma=0.01)
    # corner (0,0): neighbours (0,1) = 1.5, (1,0) = 1.7 only -> removed
    assert not keep[0, 0]
    # corner (0,3): neighbours (0,2) = 2.0 -> kept; corner (2,3): (2,2) = 3, (1,3) = 2.2 -> removed
    assert keep[0, 3] and not keep[2, 3]
    # corner (2,0): neighbours (1,0) = 1.7, (2,1) = 3.0 -> removed; the 3.0 block is kept
    assert not keep[2, 0]
    assert keep[1:, 1:3].all()
    # a single scan has beam neighbours only, a single beam scan neighbours only
    np.testing.assert_array_equal(daf(np.array([[1.0, 1.0, 5.0]]), sigma=0.01), [[1, 1, 0]])
    np.testing.assert_array_equal(daf(np.array([[1.0], [1.0], [5.0]]), sigma=0.01), [[1], [1], [0]])
    assert not daf(np.array([[1.0]]), sigma=1.0).any()


def test_threshold_is_inclusive() -> None:
    r = np.array([[2.0, 2.25]])  # exactly representable: Δρ = 0.25
    assert daf(r, sigma=0.25).all()
    assert not daf(r, sigma=0.2499).any()


def test_eight_neighbourhood_adds_the_diagonals() -> None:
    r = np.array([[5.0, 9.0, 9.0, 9.0], [9.0, 2.0, 7.0, 9.0], [9.0, 7.0, 2.0, 9.0]])
    # (1,1) = 2.0 agrees only with its diagonal (2,2) = 2.0
    assert not daf(r, sigma=0.01)[1, 1]
    assert daf(r, sigma=0.01, neighbourhood=8)[1, 1]


def test_velocity_term_keeps_a_moving_target() -> None:
    # a target receding 4 cm per scan; the beams beside it see the far wall
    r = np.array([[6.0, 3.00, 6.5, 6.5], [6.0, 3.04, 6.5, 6.5], [6.0, 3.08, 6.5, 6.5]])
    assert not daf(r, sigma=0.01)[:, 1].any()
    assert daf(r, sigma=0.01, v_target=1.0, period=0.04)[:, 1].all()
    # per-scan robot speed: only scans with a fast enough robot keep it
    keep = daf(r, sigma=0.01, v_robot=np.array([0.0, 0.0, 1.0]), period=0.04)
    np.testing.assert_array_equal(keep[:, 1], [False, False, True])


def test_sigma_table_by_range_band() -> None:
    table = SigmaTable(edges=(0.0, 3.0, 50.0), sigma=(0.01, 0.05))
    r = np.array([[2.00, 2.03, nan, 4.00, 4.03]])
    keep = daf(r, sigma=table)
    # near band: 3 cm > 1 cm -> removed; far band: 3 cm <= 5 cm -> kept
    np.testing.assert_array_equal(keep, [[False, False, False, True, True]])


def test_v_robot_from_poses() -> None:
    t = np.arange(4) * 0.04
    pose = np.zeros((4, 6))
    pose[:, 0] = 0.5 * t  # 0.5 m/s along x
    np.testing.assert_allclose(robot_speed(t, pose), 0.5)
    block = ScanBlock(
        t=t,
        ranges=np.array([[3.0, 6.0], [3.03, 6.0], [3.06, 6.0], [3.09, 6.0]]),
        angles=np.array([0.0, 0.01]),
        pan=np.zeros(4),
        tilt=np.zeros(4),
        pose=pose,
    )
    assert not daf(block, sigma=0.01)[:, 0].any()
    assert daf(block, sigma=0.01, v_robot="pose")[:, 0].all()  # δ = 0.01 + 0.02


def test_bad_arguments_raise_with_the_value() -> None:
    with pytest.raises(ValueError, match=r"ranges must be \(n_scans, n_beams\), got shape \(3,\)"):
        daf(np.ones(3), sigma=0.01)
    with pytest.raises(ValueError, match=r"neighbourhood must be 4 or 8, got 6"):
        daf(np.ones((2, 2)), sigma=0.01, neighbourhood=6)
    with pytest.raises(
        ValueError, match=r"v_robot must have one speed per scan \(2,\), got shape \(3,\)"
    ):
        daf(np.ones((2, 2)), sigma=0.01, v_robot=np.zeros(3))
    with pytest.raises(ValueError, match="v_robot='pose' needs a ScanBlock"):
        daf(np.ones((2, 2)), sigma=0.01, v_robot="pose")
    with pytest.raises(ValueError, match=r"period must be > 0 seconds, got 0"):
        threshold(1.0, sigma=0.01, v_target=0, v_robot=0, period=0)
    with pytest.raises(
        ValueError, match=r"sigma must be a finite number >= 0 \(metres\), got -0.1"
    ):
        daf(np.ones((2, 2)), sigma=-0.1)


# -- oracle: a slow, obviously correct loop ---------------------------------------------------------


def _dec(x) -> Decimal:
    """A float as the decimal it prints as (1.24 -> Decimal('1.24')): the sensor's value."""
    return Decimal(repr(float(x)))


def slow_daf(r, sigma, v_target, v_robot, period, neighbourhood):
    """Eq. (9)-(10) in exact decimal arithmetic: kept iff Δρ_min <= δ (a tie is kept)."""
    n, b = r.shape
    offsets = [(-1, 0), (1, 0), (0, -1), (0, 1)]
    if neighbourhood == 8:
        offsets += [(-1, -1), (-1, 1), (1, -1), (1, 1)]
    v_robot = np.broadcast_to(np.asarray(v_robot, float), (n,))
    keep = np.zeros((n, b), bool)
    for i in range(n):
        for j in range(b):
            if np.isnan(r[i, j]):
                continue
            diffs = [
                abs(_dec(r[i + di, j + dj]) - _dec(r[i, j]))
                for di, dj in offsets
                if 0 <= i + di < n and 0 <= j + dj < b and not np.isnan(r[i + di, j + dj])
            ]
            if not diffs:
                continue
            s = sigma(r[i, j]) if callable(sigma) else sigma
            motion = (abs(_dec(v_target)) + abs(_dec(v_robot[i]))) * _dec(period)
            keep[i, j] = min(diffs) <= _dec(s) + motion
    return keep


@pytest.mark.parametrize("neighbourhood", [4, 8])
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_daf_equals_a_slow_loop(neighbourhood: int, seed: int) -> None:
    gen = np.random.default_rng(seed)
    n, b = gen.integers(1, 12), gen.integers(1, 15)
    r = np.round(gen.uniform(1.0, 1.3, (n, b)), 2)  # centimetre steps: many ties at δ
    r[gen.random((n, b)) < 0.25] = nan
    table = SigmaTable(edges=(0.0, 1.1, 1.2, 5.0), sigma=(0.01, 0.03, 0.02))
    for sigma in (0.02, table):
        v_robot = gen.uniform(0, 0.3, n) if seed else 0.1
        got = daf(
            r, sigma=sigma, v_target=0.2, v_robot=v_robot, period=0.04, neighbourhood=neighbourhood
        )
        want = slow_daf(r, sigma, 0.2, v_robot, 0.04, neighbourhood)
        np.testing.assert_array_equal(got, want)
    dmin = neighbour_dmin(r, neighbourhood=neighbourhood)
    assert np.isnan(dmin[np.isnan(r)]).all()


@settings(max_examples=60, deadline=None)
@given(
    r=arrays(
        np.float64,
        st.tuples(st.integers(1, 6), st.integers(1, 6)),
        elements=st.one_of(st.just(np.nan), st.sampled_from([1.0, 1.01, 1.02, 1.05, 2.0])),
    ),
    sigma=st.sampled_from([0.0, 0.01, 0.02, 0.5]),
    neighbourhood=st.sampled_from([4, 8]),
)
def test_daf_equals_the_slow_loop_on_any_small_image(r, sigma, neighbourhood) -> None:
    got = daf(r, sigma=sigma, neighbourhood=neighbourhood)
    np.testing.assert_array_equal(got, slow_daf(r, sigma, 0.0, 0.0, 0.04, neighbourhood))


# -- streaming = batch --------------------------------------------------------------------------------


def _split(block: ScanBlock, gen: np.random.Generator) -> list[ScanBlock]:
    cuts = np.sort(gen.choice(np.arange(1, block.n_scans), size=gen.integers(0, 5), replace=False))
    edges = [0, *cuts.tolist(), block.n_scans]
    return [block.scans(slice(a, b)) for a, b in itertools.pairwise(edges)]


def _run(stream, blocks: list[ScanBlock]) -> ScanBlock:
    outs = [stream.push(b) for b in blocks]
    outs.append(stream.flush())
    outs = [o for o in outs if o is not None]
    return ScanBlock.concat(outs)


@pytest.mark.parametrize("seed", range(6))
def test_streaming_equals_batch(seed: int) -> None:
    gen = np.random.default_rng(seed)
    block = make_block(int(gen.integers(1, 20)), 37, seed=seed, full=True)
    block = block.replace(keep=None)
    params = DafParams(
        sigma=0.5,
        v_target=1.0,
        v_robot="pose" if seed % 2 else 0.25,
        neighbourhood=4 + 4 * (seed % 3 == 0),
    )
    want = get("daf").batch(block, params)
    got = _run(DynamicAdaptiveFilter(params), _split(block, gen))
    np.testing.assert_array_equal(got.keep, want)
    np.testing.assert_array_equal(got.t, block.t)
    np.testing.assert_array_equal(got.ranges, block.ranges)


def test_streaming_is_one_scan_behind_and_restarts_after_flush() -> None:
    block = make_block(4, 9, seed=3)
    f = DynamicAdaptiveFilter(DafParams(sigma=1.0))
    assert f.push(block.scans(0)) is None
    out = f.push(block.scans(1))
    assert out.n_scans == 1 and out.t[0] == block.t[0]
    assert f.flush().t[0] == block.t[1]
    assert f.flush() is None
    # a new stream: times may start again
    assert f.push(block.scans(0)) is None
    assert f.flush().n_scans == 1


def test_incoming_keep_is_anded() -> None:
    block = make_block(3, 5, seed=1)
    prior = np.ones((3, 5), bool)
    prior[1, 2] = False
    got = _run(DynamicAdaptiveFilter(sigma=100.0), [block.replace(keep=prior)])
    np.testing.assert_array_equal(got.keep, prior & np.isfinite(block.ranges))


# -- parameters as configs ---------------------------------------------------------------------------


def test_params_from_toml_tables_and_sigma_files(tmp_path) -> None:
    spec = get("daf")
    p = spec.make_params({"sigma": 0.03, "v_target": 1.0, "v_robot": 0.25})
    assert p == DafParams(sigma=0.03, v_target=1.0, v_robot=0.25)
    p = spec.make_params({"sigma": {"edges": [0.0, 4.0, 80.0], "sigma": [0.01, 0.02]}})
    assert p.sigma == SigmaTable(edges=(0.0, 4.0, 80.0), sigma=(0.01, 0.02))
    path = tmp_path / "sigma.toml"
    path.write_text('[sigma]\nedges = [0.0, 10.0]\nsigma = [0.015]\n[calibration]\nsource = "x"\n')
    # the file is read at the composition root, the filter gets the table
    values = resolve_sigma_file({"sigma": str(path)})
    assert spec.make_params(values).sigma == SigmaTable(edges=(0.0, 10.0), sigma=(0.015,))
    assert resolve_sigma_file({"sigma": "sigma.toml"}, base=tmp_path) == values
    assert spec.make_params({"v_robot": "pose"}).v_robot == "pose"


def test_params_errors_name_the_key() -> None:
    spec = get("daf")
    with pytest.raises(ConfigError, match=r"f.toml: daf.sigmaa: unknown key \(value 0.01"):
        spec.make_params({"sigmaa": 0.01}, source="f.toml", prefix="daf")
    with pytest.raises(ConfigError, match=r"daf.sigma: out of range: got -0.01, must be >= 0.0"):
        spec.make_params({"sigma": -0.01}, source="f.toml", prefix="daf")
    with pytest.raises(ConfigError, match=r"daf.neighbourhood: expected one of 4, 8, got 6"):
        spec.make_params({"neighbourhood": 6}, source="f.toml", prefix="daf")
    with pytest.raises(
        ConfigError, match=r"daf.sigma: .*needs one value per band \(2 for 3 edges\), got 1"
    ):
        spec.make_params(
            {"sigma": {"edges": [0, 1, 2], "sigma": [0.01]}}, source="f.toml", prefix="daf"
        )
    with pytest.raises(ConfigError, match=r"f.toml: daf.sigma: .*missing.toml: file not found"):
        resolve_sigma_file({"sigma": "missing.toml"}, source="f.toml", prefix="daf")
    with pytest.raises(ConfigError, match=r"daf.sigma: sigma = 'missing.toml' names a file"):
        spec.make_params({"sigma": "missing.toml"}, source="f.toml", prefix="daf")
