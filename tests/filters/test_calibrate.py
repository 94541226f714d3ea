"""σ(ρ) calibration recovers the σ of a synthetic static log; the `calibrate` command."""

from __future__ import annotations

import numpy as np
import pytest

from tests.filters.helpers import STATIC_EDGES, STATIC_SIGMA, static_block
from workbench.calibrate import beam_spread, detect_quantum, estimate_sigma
from workbench.cli import main
from workbench.commands._filterfiles import load_sigma_table, resolve_sigma_file
from workbench.filters import get
from workbench.io import save_range_log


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
    printed = capsys.readouterr().out
    assert "quantum 0.001 m" in printed and "σ [mm]" in printed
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
