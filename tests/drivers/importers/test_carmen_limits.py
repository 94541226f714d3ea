"""CARMEN: the logger's "no return" value found by its range limit (PARAM or the top cluster
with its jitter), and logs whose time stamps repeat spread at the log's rate."""

from __future__ import annotations

import logging
from pathlib import Path

import numpy as np
import pytest

from drivers.importers.carmen import load_carmen_log, no_return_cluster, spread_ties


def _log(path: Path, scans: np.ndarray, stamps, *, params: str = "") -> Path:
    lines = [f"# CARMEN Logfile\n{params}"]
    for r, t in zip(scans, stamps, strict=True):
        rs = " ".join(f"{v:.2f}" for v in r)
        lines.append(f"FLASER {r.size} {rs} 0 0 0 0 0 0 {t} pippo {t}\n")
    path.write_text("".join(lines))
    return path


def _cluster_scans(seed: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """40 scans of 361 readings: returns in 0.3 … 30 m, 10 % no return at the logger's value
    51.14 … 51.24 m (its jitter), and one single reading at 51.25 m."""
    gen = np.random.default_rng(seed)
    scans = gen.uniform(0.3, 30.0, (40, 361))
    none = gen.random(scans.shape) < 0.1
    scans[none] = np.round(gen.uniform(51.14, 51.245, none.sum()), 2)
    scans[0, 0] = 51.25
    return scans, none | (np.arange(scans.size).reshape(scans.shape) == 0)


def test_the_jittered_no_return_cluster_is_no_return(tmp_path) -> None:
    """The old rule (within 6 cm of the largest reading, 51.25 m) kept 51.14 … 51.18 m."""
    scans, none = _cluster_scans()
    block = load_carmen_log(_log(tmp_path / "c.log", scans, 1.0 + np.arange(40)))
    assert np.isnan(block.ranges[none]).all()
    np.testing.assert_allclose(block.ranges[~none], np.round(scans[~none], 2))
    assert block.meta["no_return_threshold_m"] == pytest.approx(51.08)
    assert block.meta["no_return_threshold_from"] == "the readings' top cluster"


def test_no_cluster_in_real_returns_up_to_the_top() -> None:
    gen = np.random.default_rng(1)
    assert no_return_cluster(gen.uniform(0.3, 30.0, 50_000), 50_000) is None
    spike = np.concatenate([gen.uniform(0.3, 30.0, 50_000), np.full(500, 30.2)])
    above = np.concatenate([spike, gen.uniform(30.3, 31.0, 200)])  # returns beyond the spike
    assert no_return_cluster(spike, spike.size) == pytest.approx(30.14)
    assert no_return_cluster(above, above.size) is None


def test_the_loggers_param_states_the_limit(tmp_path) -> None:
    scans = np.random.default_rng(2).uniform(0.3, 45.0, (10, 180))
    path = _log(
        tmp_path / "p.log",
        scans,
        np.arange(10.0),
        params="PARAM robot_front_laser_max 40 nohost 0\n",
    )
    block = load_carmen_log(path)
    assert block.meta["no_return_threshold_m"] == 40.0
    assert block.meta["no_return_threshold_from"] == "PARAM robot_front_laser_max"
    np.testing.assert_array_equal(np.isnan(block.ranges), np.round(scans, 2) >= 40.0)


def test_constant_stamps_are_spread_at_the_rate_with_a_warning(tmp_path, caplog) -> None:
    scans = np.full((30, 180), 5.0)
    with caplog.at_level(logging.WARNING):
        block = load_carmen_log(_log(tmp_path / "k.log", scans, [7.0] * 30))
    np.testing.assert_allclose(block.t, 7.0 + np.arange(30) / 75.0)
    assert "29 time stamps did not increase" in caplog.text and "75 Hz" in caplog.text
    slow = load_carmen_log(tmp_path / "k.log", scan_rate=5.0)
    np.testing.assert_allclose(np.ptp(slow.t), 29 * 0.2)


def test_rounded_stamps_spread_at_the_logs_rate() -> None:
    """A %g-printed log: 20 scans read 1.13486e+09, 10 read 1.13487e+09 (the csail log)."""
    t = np.array([1.13486e9] * 20 + [1.13487e9] * 10)
    got, moved, step = spread_ties(t)
    assert moved == 28 and step == pytest.approx(1e4 / 29)
    assert (np.diff(got) > 0).all() and got[20] == 1.13487e9
    np.testing.assert_allclose(np.diff(got[:20]), min(step, 1e4 / 20))
    same, moved, _ = spread_ties(np.array([1.0, 2.0, 3.0]))
    assert moved == 0 and same.tolist() == [1.0, 2.0, 3.0]
