"""experiments/paper.py: every row of the side-by-side table is measured, not written down."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from experiments import paper
from workbench.app.config import load_robot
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
    rows = [
        paper.Row("a", "|λ| ≤ 60°", "1", "2", "x | y"),
        paper.Row("b", "q", "p", "o", "h", n=10),
    ]
    lines = paper.markdown(rows).splitlines()
    assert lines[:2] == [
        "| quantity | paper | ours (mean ± sd over the seeds) | n | how measured |",
        "|---|---|---|---|---|",
    ]
    assert len(lines) == 4
    assert lines[2] == "| \\|λ\\| ≤ 60° | 1 | 2 | exact | x \\| y |"
    assert lines[3] == "| q | p | o | 10 seeds | h |"


def test_filter_rows_report_mean_and_sd_over_the_seeds(monkeypatch: pytest.MonkeyPatch) -> None:
    from experiments import filter_scores

    # a known answer per (seed, gap): mixed removed 0.97 / 0.99 at the 3 m gap, lower when shallow
    def fake(seed, *, quick, gap, baselines):
        assert baselines is False and quick is True
        mixed = {3.0: [0.97, 0.99], 1.0: [0.96, 0.98], 0.5: [0.90, 0.90]}[gap][seed - 3]
        figures = {
            "mixed_removed": mixed,
            "n_mixed": 50 + seed,
            "lambda_2deg_removed": 0.5,
            "valid_lost": 0.01 * seed,
        }
        return {"figures": figures, "scans": 40}

    monkeypatch.setattr(filter_scores, "fig4_static_mixed", fake)
    rows = {r.key: r for r in paper.fig4_rows([3, 4], quick=True)}
    main = rows["fig4_mixed_removed"]
    assert main.value == pytest.approx(0.98) and main.n == 2
    assert main.extra["sd"] == pytest.approx(np.std([0.97, 0.99], ddof=1))
    assert main.extra["per_seed"] == [0.97, 0.99]
    assert main.ours == "98.0 ± 1.4 %"
    assert "40 scans, seeds 3, 4" in main.how and "≥ 98 % in 1 of 2 seeds" in main.how
    assert rows["fig4_lambda2_removed"].ours == "50.0 ± 0.0 %"
    assert rows["fig4_valid_lost"].ours == "3.50 ± 0.71 %"
    assert rows["fig4_gap_3m"].value == main.value
    assert rows["fig4_gap_0.5m"].ours == "90.0 ± 0.0 %"
    assert "does not hold: ≥ 98 % in 0 of 2 seeds" in rows["fig4_gap_0.5m"].how
    assert "holds within 1 sd" in rows["fig4_gap_1m"].how  # 97.0 ± 1.4 %


def test_paper_gradient_row_is_the_quantised_test() -> None:
    row = paper.paper_gradient_row()
    assert row.n == 0 and row.runs == "exact"
    assert row.extra == {
        "4cm": {"quanta": 2, "marked": False},
        "5cm": {"quanta": 2, "marked": False},  # the paper's 5 cm: 2 quanta, not > 2
        "6cm": {"quanta": 3, "marked": True},
    }
    assert "5 cm step: g = 2 quanta, not marked" in row.ours


@pytest.mark.slow
def test_quick_run_writes_every_row_with_measured_values(tmp_path) -> None:
    result = paper.run(tmp_path, quick=True, seed=0)
    assert result["seeds"] == list(range(paper.QUICK_SEEDS))
    rows = result["rows"]
    assert [r.key for r in rows] == list(paper.ROW_KEYS)
    by_key = {r.key: r for r in rows}

    table = (tmp_path / "paper.md").read_text()
    assert f"Seeds: {', '.join(map(str, result['seeds']))}" in table
    for r in rows:
        assert r.ours in table.replace("\\|", "|")
    saved = json.loads((tmp_path / "paper.json").read_text())
    assert [r["key"] for r in saved["rows"]] == list(paper.ROW_KEYS)
    assert saved["quick"] is True and saved["seeds"] == result["seeds"]

    # every figure with a random draw is over the seeds, with its spread
    for key in ("fig4_mixed_removed", "fig5_impulse_removed", "fig6_objects", "fig6_height_rmse"):
        assert by_key[key].n == paper.QUICK_SEEDS, key
        assert by_key[key].extra["sd"] >= 0.0
        assert "±" in by_key[key].ours
    assert by_key["eq10_delta"].runs == "exact" and by_key["garbling_undetected"].runs == "1 run"

    # the filter rows: measured on the filter study's scenes
    assert 0.9 < by_key["fig4_mixed_removed"].value <= 1.0
    assert 0.0 <= by_key["fig4_valid_lost"].value < 0.5
    assert by_key["fig5_impulse_removed"].value > 0.9
    # a shallow edge: its mixed pixels lie near both surfaces, fewer are removed
    assert by_key["fig4_gap_0.5m"].value < by_key["fig4_gap_3m"].value
    assert by_key["fig4_gap_3m"].value == by_key["fig4_mixed_removed"].value

    # the link: garbling was injected and none got through
    garbling = by_key["garbling_undetected"]
    assert garbling.extra["injected"] > 0
    assert garbling.value == 0.0
    assert garbling.extra["rejected"] + garbling.extra["delivered"] > garbling.extra["injected"]

    # Fig. 6: both speeds, every seed, both maps, scored against the ground truth
    for key, mode in (("fig6_objects", "metric"), ("fig6_objects_paper_map", "paper")):
        runs = by_key[key].extra["runs"]
        assert [(r["seed"], r["speed"]) for r in runs] == [
            (s, v) for s in result["seeds"] for v in paper.FIG6_SPEEDS
        ]
        for run in runs:
            assert run["mode"] == mode
            names = {o["name"]: o for o in run["objects"] if o["seen"]}
            assert "box-5cm" in names and "box-3cm" in names  # the quick stretch passes both
            assert run["free_cells"] > 1000
            assert 0.0 < run["height_rmse_m"] < 0.05
            assert run["objects_found_strict"] <= run["objects_found"] <= run["objects_seen"]
        assert 0.0 <= by_key[key].extra["strict"] <= by_key[key].value <= 1.0
    # the planner check on each map's Nav2 export, from the drive's route
    planner = by_key["fig6_planner"].extra["runs"]
    assert [(r["seed"], r["speed"], r["mode"]) for r in planner] == [
        (s, v, m) for s in result["seeds"] for v in paper.FIG6_SPEEDS for m in ("metric", "paper")
    ]
    for run in planner:
        p = run["planner"]
        assert p["start_cell"] is not None and p["reachable_cells"] > 1000
        assert p["planner_blocked"] + len(p["planner_reachable"]) == p["planner_counted"]
        assert p["planner_safe"] == (not p["planner_reachable"])
    assert 0.0 <= by_key["fig6_planner"].value <= 1.0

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
    assert manifest["seeds"] == {"seeds": result["seeds"]}
