"""The bench harness on fake bench modules: the table, the ratios, bench.json, failures as rows."""

from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from experiments import bench, benchtools

from ..conftest import REPO

FAKE = """
def bench(quick=False):
    rate = 361 * 37.5
    return [
        {"name": "fake decode", "value": 2 * rate, "unit": "readings/s",
         "readings_per_s": 2 * rate, "repeats": 5, "note": "quick" if quick else "full"},
        {"name": "fake latency", "value": 0.25, "unit": "ms", "readings_per_s": None,
         "repeats": 7, "note": "no rate"},
    ]
"""
BROKEN = "def bench(quick=False):\n    raise RuntimeError('no device here')\n"
BAD_ROW = "def bench(quick=False):\n    return [{'name': 'half a row', 'unit': 'x'}]\n"
NOT_A_BENCH = "X = 1\n"


@pytest.fixture
def bench_dir(tmp_path: Path) -> Path:
    d = tmp_path / "experiments"
    d.mkdir()
    (d / "bench_fake.py").write_text(FAKE)
    (d / "bench_broken.py").write_text(BROKEN)
    (d / "bench_badrow.py").write_text(BAD_ROW)
    (d / "bench_none.py").write_text(NOT_A_BENCH)
    (d / "helper.py").write_text("raise SystemExit('not a bench module: never imported')\n")
    return d


def test_quick_run_table_and_json(bench_dir: Path, tmp_path: Path, capsys) -> None:
    out = tmp_path / "bench.json"
    assert bench.main(["--quick", "--dir", str(bench_dir), "--out", str(out)]) == 0
    table = capsys.readouterr().out
    doc = json.loads(out.read_text())
    rows = {r["name"]: r for r in doc["rows"]}
    ref = doc["reference"]["readings_per_s"]
    assert ref > 0 and rows["reference: Open3D statistical outlier removal"]["x_sor"] == 1.0
    fake = rows["fake decode"]
    assert fake["x_sensor"] == pytest.approx(2.0)
    assert fake["x_sor"] == pytest.approx(2 * 361 * 37.5 / ref)
    assert fake["note"] == "quick" and fake["module"] == "bench_fake"
    assert rows["fake latency"]["x_sensor"] is None
    # each failure is one row with its error, the run goes on
    assert "RuntimeError: no device here" in rows["bench_broken: FAILED"]["error"]
    assert "lacks value" in rows["bench_badrow: FAILED"]["error"]
    assert "AttributeError" in rows["bench_none: FAILED"]["error"]
    assert doc["quick"] is True and doc["machine"]["cores"] >= 1
    assert re.fullmatch(r"[0-9a-f]{40}", doc["git"]["commit"] or "0" * 40)
    assert doc["date"].endswith("+00:00")
    # the printed table: header, then the rows with the same ratios
    lines = table.splitlines()
    assert [c.strip() for c in lines[0].split("|")[1:-1]] == [
        "name",
        "median",
        "unit",
        "× sensor rate",
        "× Open3D SOR",
        "repeats",
        "note",
    ]
    fake_line = next(ln for ln in lines if ln.startswith("| fake decode"))
    cells = [c.strip() for c in fake_line.split("|")[1:-1]]
    assert cells[1] == "27.1 k" and cells[2] == "readings/s" and cells[3] == "2×"
    assert cells[4] == f"{2 * 361 * 37.5 / ref:.3g}×" and cells[5] == "5"
    latency = [c.strip() for c in next(ln for ln in lines if "fake latency" in ln).split("|")[1:-1]]
    assert latency[3] == latency[4] == "—"
    assert "FAILED" in table


def test_only_filters_modules(bench_dir: Path) -> None:
    assert [p.stem for p in bench.discover(bench_dir)] == [
        "bench_badrow",
        "bench_broken",
        "bench_fake",
        "bench_none",
    ]
    assert [p.stem for p in bench.discover(bench_dir, "fake")] == ["bench_fake"]


def test_survey_block_is_deterministic_and_labelled() -> None:
    a, b = benchtools.survey_block(20, seed=3), benchtools.survey_block(20, seed=3)
    np.testing.assert_array_equal(a.ranges, b.ranges)
    assert a.ranges.shape == (20, 361)
    assert set(np.unique(a.labels)) == {0, 2, 3}
    assert np.isnan(a.ranges[a.labels == 3]).all()
    valid = a.ranges[a.labels == 0]
    assert 0.3 <= valid.min() and valid.max() < 15.0  # inside the 10 m x 8 m yard


def test_runs_as_a_module(bench_dir: Path, tmp_path: Path) -> None:
    (bench_dir / "bench_broken.py").unlink()
    out = subprocess.run(
        [
            sys.executable,
            "-m",
            "experiments.bench",
            "--quick",
            "--dir",
            str(bench_dir),
            "--only",
            "fake",
            "--out",
            str(tmp_path / "b.json"),
        ],
        capture_output=True,
        text=True,
        check=True,
        cwd=REPO,  # `python -m experiments.bench` from the repository, as `make bench` runs it
    )
    assert "| fake decode" in out.stdout and "b.json: 3 rows, 0 failed" in out.stdout


def test_a_hanging_or_crashing_module_is_a_row(tmp_path: Path) -> None:
    d = tmp_path / "experiments"
    d.mkdir()
    hang = tmp_path / "bench_hang.py"
    hang.write_text("import time\n\ndef bench(quick=False):\n    time.sleep(60)\n")
    (d / "bench_crash.py").write_text("import os\n\ndef bench(quick=False):\n    os._exit(3)\n")
    (d / "bench_fake.py").write_text(FAKE)
    doc = bench.run_bench(quick=True, directory=d, timeout=20)
    rows = {r["name"]: r for r in doc["rows"]}
    assert rows["bench_crash: FAILED"]["error"].startswith("exit status 3")
    assert rows["fake decode"]["x_sensor"] == pytest.approx(2.0)  # isolated rows come back whole
    hung = bench.run_module_isolated(hang, quick=True, timeout=2)
    assert hung[0]["error"] == "timed out after 2 s"
