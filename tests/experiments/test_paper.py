"""experiments/paper.py: every row of the side-by-side table is measured, not written down."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from experiments import paper
from workbench.config import load_robot
from workbench.filters import threshold
from workbench.geometry import scan_to_robot


def test_eq10_row_is_the_library_threshold() -> None:
    row = paper.eq10_worked_example()
    assert row.value == threshold(4.0, sigma=0.03, v_target=1.0, v_robot=0.25, period=0.04)
    assert row.value == pytest.approx(0.08)  # the paper's 8 cm
    assert row.ours == f"{100 * row.value:.2f} cm"


def _ground_ranges_by_bisection(angles: np.ndarray, tilt: float, mount) -> np.ndarray:
    """Where each beam meets z_r = 0, found on eq. (3) itself (not by ground_ranges)."""
    lo, hi = np.zeros(angles.size), np.full(angles.size, 50.0)
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        z = scan_to_robot(mid[None, :], angles, 0.0, tilt, mount)[0, :, 2]
        lo, hi = np.where(z > 0, mid, lo), np.where(z > 0, hi, mid)
    return 0.5 * (lo + hi)


def test_eq4_row_is_the_largest_bound_over_the_sector() -> None:
    mount = load_robot().mount.to_mount()
    row, data = paper.eq4_bound(mount)
    tilt = math.radians(-45.0)
    gp = -tilt
    d_angle = d_tilt = math.radians(0.01)
    worst = 0.0
    angles = np.deg2rad(np.arange(-60.0, 60.01, 0.5))
    for lam, rho in zip(angles, _ground_ranges_by_bisection(angles, tilt, mount), strict=True):
        # the partial derivatives of eq. (4) written out again
        dz = (
            abs(math.cos(lam) * math.sin(gp)) * 0.03
            + abs(rho * math.sin(lam) * math.sin(gp)) * d_angle
            + abs(
                rho * math.cos(lam) * math.cos(gp)
                + mount.d2 * math.cos(gp)
                + mount.d1 * math.sin(gp)
            )
            * d_tilt
        )
        worst = max(worst, dz)
    assert row.value == pytest.approx(worst, rel=1e-6)
    assert 0.020 < row.value <= 0.022  # the paper: |Δz| ≤ 2.2 cm
    assert data["dz"].shape == data["angles"].shape == (241,)
    assert f"{100 * row.value:.2f} cm" in row.ours


def test_telegram_rows_measure_the_encoder() -> None:
    from drivers.lms2xx import protocol as P

    rows = {r.key: r for r in paper.telegram_rows()}
    tel = P.encode_measurement(P.encode_ranges(np.linspace(0.5, 30.0, 361)))
    assert rows["telegram_bytes"].value == len(tel) == 732  # the paper's packet
    decoded = P.decode_measurement(P.parse_frame(tel))
    assert decoded.values.size == 361
    assert rows["telegram_ms"].value == pytest.approx(732 * 10 / 500_000)
    assert rows["scan_time"].value == pytest.approx(2 / 75)


def test_markdown_escapes_pipes_and_has_one_line_per_row() -> None:
    rows = [paper.Row("a", "|λ| ≤ 60°", "1", "2", "x | y"), paper.Row("b", "q", "p", "o", "h")]
    lines = paper.markdown(rows).splitlines()
    assert lines[:2] == ["| quantity | paper | ours | how measured |", "|---|---|---|---|"]
    assert len(lines) == 4
    assert lines[2] == "| \\|λ\\| ≤ 60° | 1 | 2 | x \\| y |"


def test_filter_rows_report_the_study_figures(monkeypatch: pytest.MonkeyPatch) -> None:
    from experiments import filters_paper

    figures = {"mixed_removed": 0.98, "n_mixed": 50, "lambda_2deg_removed": 0.5}
    figures["valid_lost"] = 0.0123
    study = {"figures": figures, "scans": 40}
    monkeypatch.setattr(filters_paper, "fig4_static_mixed", lambda seed, quick: study)
    rows = {r.key: r for r in paper.fig4_rows(3, quick=True)}
    assert [rows[k].value for k in ("fig4_mixed_removed", "fig4_valid_lost")] == [0.98, 0.0123]
    assert rows["fig4_mixed_removed"].ours == "98.0 % of 50"
    assert rows["fig4_lambda2_removed"].ours == "50.0 %"
    assert rows["fig4_valid_lost"].ours == "1.23 %"
    assert "40 scans, seed 3" in rows["fig4_mixed_removed"].how


@pytest.mark.slow
def test_quick_run_writes_every_row_with_measured_values(tmp_path) -> None:
    result = paper.run(tmp_path, quick=True, seed=0)
    rows = result["rows"]
    assert [r.key for r in rows] == list(paper.ROW_KEYS)
    by_key = {r.key: r for r in rows}

    table = (tmp_path / "paper.md").read_text()
    for r in rows:
        assert r.ours in table.replace("\\|", "|")
    saved = json.loads((tmp_path / "paper.json").read_text())
    assert [r["key"] for r in saved["rows"]] == list(paper.ROW_KEYS)
    assert saved["quick"] is True

    # the filter rows: measured on the filter study's scenes (their mapping: the known answer
    # of test_filter_rows_report_the_study_figures)
    assert 0.9 < by_key["fig4_mixed_removed"].value <= 1.0
    assert 0.0 <= by_key["fig4_valid_lost"].value < 0.5
    assert by_key["fig5_impulse_removed"].value > 0.9

    # the link: garbling was injected and none got through
    garbling = by_key["garbling_undetected"]
    assert garbling.extra["injected"] > 0
    assert garbling.value == 0.0
    assert garbling.extra["rejected"] + garbling.extra["delivered"] > garbling.extra["injected"]

    # Fig. 6: both speeds driven and scored against the ground truth
    runs = by_key["fig6_objects"].extra["runs"]
    assert [r["speed"] for r in runs] == list(paper.FIG6_SPEEDS)
    for run in runs:
        names = {o["name"]: o for o in run["objects"] if o["seen"]}
        assert "box-5cm" in names and "box-3cm" in names  # the quick stretch passes both
        assert run["free_cells"] > 1000
        assert 0.0 < run["height_rmse_m"] < 0.05
        assert run["objects_found_strict"] <= run["objects_found"] <= run["objects_seen"]
    assert 0.0 <= by_key["fig6_objects"].extra["strict"] <= by_key["fig6_objects"].value <= 1.0

    figures = {p.name for p in result["figures"]}
    assert {
        "eq4-height-error.png",
        "fig4-range-time.png",
        "fig5-range-time.png",
        "fig6-drive-20cm_s.png",
        "fig6-drive-35cm_s.png",
    } <= figures
    from PIL import Image

    for p in result["figures"]:
        img = np.asarray(Image.open(p).convert("L"), dtype=float)
        assert img.std() > 5.0, p  # not blank
    manifest = json.loads((tmp_path / "manifest.json").read_text())
    assert "paper.md" in manifest["outputs"]
    assert f"figures/{sorted(figures)[0]}" in manifest["outputs"]
    assert manifest["seeds"] == {"seed": 0}
