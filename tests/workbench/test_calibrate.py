"""σ(ρ) calibration recovers the σ of a synthetic static log; the `calibrate` command."""

from __future__ import annotations

import tomllib

import numpy as np
import pytest

from tests.workbench.filters.helpers import STATIC_EDGES, STATIC_SIGMA, static_block
from workbench.app.cli import main
from workbench.filters import get
from workbench.filters.chainfiles import load_sigma_table, resolve_sigma_file
from workbench.rangelog import save_range_log
from workbench.survey.calibrate import (
    beam_spread,
    calibration_warnings,
    detect_quantum,
    estimate_sigma,
    quantisation_floor,
)


@pytest.mark.parametrize(("quantum", "scale"), [(0.0, 1.0), (0.001, 1.0), (0.01, 2.0)])
def test_calibration_recovers_sigma_within_10_percent(quantum: float, scale: float) -> None:
    block = static_block(seed=int(quantum * 1000), quantum=quantum, sigma_scale=scale)
    cal = estimate_sigma(block.ranges, edges=STATIC_EDGES)
    assert cal.quantum == quantum
    np.testing.assert_allclose(cal.table.sigma, np.asarray(STATIC_SIGMA) * scale, rtol=0.10)
    assert sum(cal.beams_per_band) >= 355


def test_a_plain_std_would_be_ruined_by_the_artifacts() -> None:
    # why the robust estimator: the impulses alone inflate a naive std far beyond 10 %
    block = static_block(seed=5)
    naive = np.nanstd(block.ranges[:, :120], axis=0)
    assert np.median(naive) > 2 * STATIC_SIGMA[0]
    _, sigma, _ = beam_spread(block.ranges[:, :120])
    assert np.median(sigma) == pytest.approx(STATIC_SIGMA[0], rel=0.1)


def test_quantum_detection_and_empty_bands() -> None:
    assert detect_quantum(np.array([[1.23, 4.56, np.nan]])) == 0.01
    assert detect_quantum(np.array([[1.234, 4.567]])) == 0.001
    assert detect_quantum(np.array([[1.2345]])) == 0.0
    block = static_block(seed=1)
    cal = estimate_sigma(block.ranges, edges=(0.0, 4.0, 10.0, 40.0, 60.0, 81.92))
    assert cal.beams_per_band[3:] == (0, 0)
    assert cal.table.sigma[3] == cal.table.sigma[4] == cal.table.sigma[2]
    with pytest.raises(ValueError, match="no beam has 10 or more readings with a range"):
        estimate_sigma(block.ranges[:5])
    with pytest.raises(
        ValueError, match=r"band edges must be >= 0 and strictly increasing, got \[0.0, 0.0\]"
    ):
        estimate_sigma(block.ranges, edges=(0.0, 0.0))


def test_calibrate_command_writes_the_table_the_daf_reads(tmp_path, capsys) -> None:
    log = save_range_log(tmp_path / "static.npz", static_block(seed=2, quantum=0.001))
    out, png = tmp_path / "sigma.toml", tmp_path / "sigma.png"
    assert (
        main(
            [
                "calibrate",
                "--input",
                str(log),
                "--out",
                str(out),
                "--bands",
                "0,4,10,40",
                "--plot",
                str(png),
            ]
        )
        == 0
    )
    table = load_sigma_table(out)
    assert table.edges == STATIC_EDGES
    np.testing.assert_allclose(table.sigma, STATIC_SIGMA, rtol=0.10)
    assert png.stat().st_size > 10_000
    captured = capsys.readouterr()
    printed = captured.out
    assert "quantum 0.001 m" in printed and "σ [mm]" in printed
    assert "warning" not in captured.err
    assert "warnings = []" in out.read_text()
    params = get("daf").make_params(resolve_sigma_file({"sigma": str(out)}))
    assert params.sigma == table


def test_calibrate_refuses_a_moving_recording(tmp_path, capsys) -> None:
    block = static_block(50, seed=3)
    moving = block.replace(pan=np.linspace(0.0, 0.1, 50))
    log = save_range_log(tmp_path / "moving.npz", moving)
    assert main(["calibrate", "--input", str(log), "--out", str(tmp_path / "s.toml")]) == 2
    err = capsys.readouterr().err
    assert "is not a static recording (pan moves 5.730°)" in err
    assert not (tmp_path / "s.toml").exists()
    assert (
        main(
            ["calibrate", "--input", str(log), "--out", str(tmp_path / "s.toml"), "--bands", "1,0"]
        )
        == 2
    )
    assert "--bands '1,0': need at least two edges" in capsys.readouterr().err


def test_quantisation_floor() -> None:
    assert quantisation_floor(0.01) == pytest.approx(0.002887, abs=1e-6)
    assert quantisation_floor(0.001) == pytest.approx(0.0002887, abs=1e-7)
    assert quantisation_floor(0.0) == 0.0


@pytest.mark.parametrize(
    ("quantum", "sigma_scale", "floor"),
    [(0.01, 0.0, "2.89 mm"), (0.0, 0.0, None), (0.01, 0.1, "2.89 mm")],
    ids=["cm, no noise", "continuous, no noise", "cm, 0.5-2 mm noise"],
)
def test_calibration_warns_at_or_below_the_quantisation_floor(
    quantum: float, sigma_scale: float, floor: str | None
) -> None:
    block = static_block(seed=4, quantum=quantum, sigma_scale=sigma_scale)
    cal = estimate_sigma(block.ranges, edges=STATIC_EDGES)
    warnings = calibration_warnings(cal)
    assert len(warnings) == 3, warnings
    for band, text in zip(("0–4 m", "4–10 m", "10–40 m"), warnings, strict=True):
        assert text.startswith(f"band {band}: σ = ")
        if floor:
            assert f"at or below the quantisation floor {floor} (quantum 10 mm / √12)" in text
        else:
            assert " mm is zero: the recording shows no noise" in text
    # the ordinary case: no warning
    good = estimate_sigma(static_block(seed=4, quantum=quantum).ranges, edges=STATIC_EDGES)
    assert calibration_warnings(good) == []


def test_calibration_warns_about_bands_with_too_few_readings() -> None:
    block = static_block(30, seed=5)
    cal = estimate_sigma(block.ranges, edges=(0.0, 4.0, 10.0, 10.5, 40.0))
    assert cal.samples_per_band[2] == 0 and cal.samples_per_band[0] > 1000
    warnings = calibration_warnings(cal)
    assert warnings == ["band 10–10.5 m: no beam had its readings there; σ is the nearest band's"]
    many = calibration_warnings(cal, min_band_samples=10**6)
    assert len(many) == 4
    assert many[0].startswith("band 0–4 m: only ")
    assert many[0].endswith("readings (fewer than 1000000); record longer or widen the band")


def test_calibrate_command_warns_or_refuses_with_strict(tmp_path, capsys) -> None:
    # a noise-free cm source (as the virtual LMS291's room was): σ = 0 in every band
    log = save_range_log(tmp_path / "flat.npz", static_block(seed=6, quantum=0.01, sigma_scale=0))
    out = tmp_path / "sigma.toml"
    args = ["calibrate", "--input", str(log), "--out", str(out), "--bands", "0,4,10,40"]
    assert main([*args, "--strict"]) == 2
    err = capsys.readouterr().err
    assert err.count("workbench calibrate: warning: band ") == 3
    assert "at or below the quantisation floor 2.89 mm" in err
    assert "3 band(s) of the σ table cannot be trusted" in err and "not written (--strict)" in err
    assert not out.exists()
    assert main(args) == 0  # without --strict: written, with the warnings, and recorded in it
    assert capsys.readouterr().err.count("warning: band ") == 3
    recorded = tomllib.loads(out.read_text())["calibration"]
    assert len(recorded["warnings"]) == 3 and recorded["samples_per_band"][0] > 1000
    assert load_sigma_table(out).sigma == (0.0, 0.0, 0.0)
