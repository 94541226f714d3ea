"""The demo's report and `workbench filter` score the same run with the same scorer: the figures
agree (issue 12: the report showed F1 0.943 where the command printed 0.673, because the demo
counted readings without a range as correct rejections)."""

from __future__ import annotations

import math
import re
from pathlib import Path

import pytest

from workbench.app.cli import main
from workbench.app.commands.demo import DRIVE_CHAIN, _chain
from workbench.io.manifest import load_manifest
from workbench.metrics import format_metrics, score_readings


@pytest.fixture(scope="module")
def demo_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("demo")
    argv = ["demo", "--quick", "--via", "inprocess", "--steps", "drive,filter,report"]
    assert main([*argv, "--out", str(out)]) == 0
    return out


@pytest.mark.slow
def test_report_and_filter_command_give_the_same_figures(
    demo_run: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    capsys.readouterr()
    scans = demo_run / "drive" / "scans.npz"
    argv = ["filter", "--config", _chain(DRIVE_CHAIN), "--input", str(scans)]
    assert main([*argv, "--output", str(tmp_path / "again.npz")]) == 0
    printed = capsys.readouterr().out
    demo = load_manifest(demo_run)["results"]["filter"]["metrics"]
    # the command prints format_metrics of its scores: the demo's scores print the same table
    assert format_metrics(demo) in printed
    cli_f1 = float(re.search(r"F1 ([0-9.]+)", printed).group(1))
    assert demo["f1"] == pytest.approx(cli_f1, abs=5e-4)
    # and the report shows the demo's numbers
    page = (demo_run / "report.html").read_text()
    shown = dict(re.findall(r"<td>metrics\.(\w+)</td><td class=num>([^<]*)</td>", page))
    number = {k: v.replace(",", "").replace("−", "-") for k, v in shown.items()}  # 201,380
    for key in ("tp", "fp", "fn", "tn", "n_scored"):
        assert int(number[key]) == demo[key], key
    for key in ("f1", "precision", "recall", "valid_lost", "impulse_removed"):
        assert float(number[key]) == pytest.approx(demo[key], rel=1e-3), key


@pytest.mark.slow
def test_demo_scores_the_filtered_log_over_readings_with_a_range(demo_run: Path) -> None:
    from workbench.rangelog import load_range_log

    block = load_range_log(demo_run / "drive" / "filtered-daf.npz")
    demo = load_manifest(demo_run)["results"]["filter"]["metrics"]
    # the manifest is strict JSON: a NaN figure (no garbled readings) is stored as null
    demo = {k: math.nan if v is None else v for k, v in demo.items()}
    assert demo == pytest.approx(score_readings(block), nan_ok=True)
    assert demo["n_scored"] == int((block.ranges == block.ranges).sum())
