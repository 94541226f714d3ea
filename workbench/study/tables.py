"""The comparative study's tables: per-cell CSV columns, the summary over drives (one row per
filter setting) and the Markdown tables of the summary and of every cell."""

from __future__ import annotations

import csv
import math
from pathlib import Path
from typing import Any

import numpy as np

from workbench.atomic import atomic_path
from workbench.study.cells import (
    ARTIFACTS,
    CELL_KEYS,
    LATENCY_PROBE,
    SCORE_KEYS,
    SETTING_KEYS,
    TIMING_KEYS,
)

__all__ = [
    "CSV_COLUMNS",
    "PARETO_AXES",
    "TIMING_COLUMNS",
    "mark_pareto",
    "markdown_cells",
    "markdown_pareto",
    "markdown_summary",
    "pareto_front",
    "summarise",
    "write_csv",
]


CSV_COLUMNS = (
    *CELL_KEYS,
    *SETTING_KEYS,
    *[f"n_{a}" for a in ARTIFACTS],
    *[f"{a}_removed" for a in ARTIFACTS],
    "n_valid",
    "valid_lost",
    "valid_lost_obstacle",
    "valid_lost_ground",
    "precision",
    "recall",
    "f1",
    "height_rmse_m",
    "height_bias_m",
    "step_recall",
    "step_precision",
    "free_cells",
    "false_obstacles",
    "false_obstacle_fraction",
    "objects_seen",
    "objects_found",
    "objects_found_strict",
    "object_recall",
    "object_recall_strict",
    "obstacle_regions",
    "object_precision",
    "latency_scans",
    "latency_s",
    "error",
)
TIMING_COLUMNS = ("id", "label", *TIMING_KEYS)


def _finite(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _mean(values: list[Any]) -> float:
    finite = [v for v in values if _finite(v)]
    return float(np.mean(finite)) if finite else math.nan


#: the trade-offs of the Pareto plots: (cost to minimise, benefit to maximise); "artefacts
#: removed" is the recall of "reject" — the share of the readings with a range that are mixed,
#: impulse or garbled and were removed
PARETO_AXES = {
    "valid": ("valid_lost", "artefacts_removed"),
    "obstacle": ("valid_lost_obstacle", "artefacts_removed"),
}


def pareto_front(cost: Any, benefit: Any) -> np.ndarray:
    """(n,) bool — the points no other point dominates (cost no higher and benefit no lower,
    one of them strictly); a point with a NaN coordinate is never on the front, and of equal
    points every one is.

    >>> pareto_front([0.1, 0.2, 0.05, 0.3], [0.9, 0.8, 0.5, 0.95]).tolist()
    [True, False, True, True]
    """
    c = np.asarray(cost, np.float64)
    b = np.asarray(benefit, np.float64)
    ok = np.isfinite(c) & np.isfinite(b)
    front = ok.copy()
    for i in np.flatnonzero(ok):
        others = ok & (c <= c[i]) & (b >= b[i]) & ((c < c[i]) | (b > b[i]))
        front[i] = not others.any()
    return front


def mark_pareto(summary: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Set ``pareto_<axis>`` (on the front within its family) and ``pareto_<axis>_all`` (over
    every setting) for each axis of `PARETO_AXES` on the summary rows, in place."""
    for axis, (cost, benefit) in PARETO_AXES.items():
        xs = [r.get(cost, math.nan) for r in summary]
        ys = [r.get(benefit, math.nan) for r in summary]
        overall = pareto_front(xs, ys)
        for r, on in zip(summary, overall, strict=True):
            r[f"pareto_{axis}_all"] = bool(on)
        for family in dict.fromkeys(r["family"] for r in summary):
            idx = [i for i, r in enumerate(summary) if r["family"] == family]
            front = pareto_front([xs[i] for i in idx], [ys[i] for i in idx])
            for i, on in zip(idx, front, strict=True):
                summary[i][f"pareto_{axis}"] = bool(on)
    return summary


def summarise(results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per filter setting: the scores averaged over every drive of the grid, with the
    artefacts removed (recall of "reject") and the Pareto flags of `mark_pareto`."""
    out = []
    labels = list(dict.fromkeys(r["label"] for r in results if "error" not in r))
    for label in labels:
        rows = [r for r in results if r.get("label") == label and "error" not in r]
        row: dict[str, Any] = {k: rows[0].get(k) for k in SETTING_KEYS}
        row["family"] = row["family"] or row["filter"]
        for key in (*SCORE_KEYS, "readings_per_s", "latency_s", "false_obstacles"):
            row[key] = _mean([r.get(key) for r in rows])
        row["artefacts_removed"] = row["recall"]
        row["latency_capped"] = any(r.get("latency_scans") == LATENCY_PROBE for r in rows)
        row["cells"] = len(rows)
        out.append(row)
    return mark_pareto(out)


def markdown_pareto(summary: list[dict[str, Any]]) -> str:
    """Per family, its Pareto-optimal settings: artefacts removed against valid readings lost
    and against obstacle readings lost (● on the front, ○ not)."""
    head = [
        "family",
        "setting",
        "artefacts removed",
        "valid lost",
        "front (valid lost)",
        "obstacle readings lost",
        "front (obstacle lost)",
        "false obstacles (cells/drive)",
        "objects found (any / strict)",
    ]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for family in dict.fromkeys(r["family"] for r in summary):
        for r in (r for r in summary if r["family"] == family):
            if not (r.get("pareto_valid") or r.get("pareto_obstacle")):
                continue
            cells = [
                family,
                r["label"],
                _pct(r["artefacts_removed"]),
                _pct(r["valid_lost"]),
                ("●" if r.get("pareto_valid") else "○")
                + (" (all)" if r.get("pareto_valid_all") else ""),
                _pct(r["valid_lost_obstacle"]),
                ("●" if r.get("pareto_obstacle") else "○")
                + (" (all)" if r.get("pareto_obstacle_all") else ""),
                _scaled(r["false_obstacles"], 1, ".1f"),
                f"{_pct(r['object_recall'])} / {_pct(r['object_recall_strict'])}",
            ]
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _pct(v: Any) -> str:
    return f"{100 * v:.1f} %" if _finite(v) else "—"


def _scaled(v: Any, factor: float, fmt: str) -> str:
    return format(v * factor, fmt) if _finite(v) else "—"


def markdown_summary(summary: list[dict[str, Any]]) -> str:
    """The summary as a Markdown table (means over the drives)."""
    head = [
        "filter setting",
        "artefacts removed",
        "mixed removed",
        "impulse removed",
        "valid lost",
        "lost on obstacles",
        "lost on ground",
        "F1",
        "height RMSE (cm)",
        "step recall",
        "step precision",
        "false obstacles (cells/drive)",
        "objects found (any cell / strict)",
        "object precision",
        "M readings/s",
        "latency (ms)",
    ]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in summary:
        cells = [
            r["label"],
            _pct(r["artefacts_removed"]),
            _pct(r["mixed_removed"]),
            _pct(r["impulse_removed"]),
            _pct(r["valid_lost"]),
            _pct(r["valid_lost_obstacle"]),
            _pct(r["valid_lost_ground"]),
            _scaled(r["f1"], 1, ".3f"),
            _scaled(r["height_rmse_m"], 100, ".2f"),
            _pct(r["step_recall"]),
            _pct(r["step_precision"]),
            f"{_pct(r['false_obstacle_fraction'])} ({_scaled(r['false_obstacles'], 1, '.1f')})",
            f"{_pct(r['object_recall'])} / {_pct(r['object_recall_strict'])}",
            _pct(r["object_precision"]),
            _scaled(r["readings_per_s"], 1e-6, ".4g"),
            ("≥ " if r.get("latency_capped") else "") + _scaled(r["latency_s"], 1000, ".0f"),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def markdown_cells(results: list[dict[str, Any]]) -> str:
    """Every cell as a Markdown table row."""
    head = [
        "drive",
        "scene",
        "artifacts",
        "v robot",
        "v target",
        "filter setting",
        "artefacts removed",
        "mixed removed",
        "impulse removed",
        "valid lost",
        "lost on obstacles",
        "height RMSE (cm)",
        "false obstacles",
    ]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in results:
        v_target = "—" if r["target_speed"] is None else format(r["target_speed"], "g")
        lead = [r["id"], r["scene"], r["artifacts"], format(r["robot_speed"], "g"), v_target]
        if "error" in r:
            lines.append("| " + " | ".join([*lead, r["label"], f"FAILED: {r['error']}"]) + " |")
            continue
        cells = [
            *lead,
            r["label"],
            _pct(r["mixed_removed"]),
            _pct(r["impulse_removed"]),
            _pct(r["valid_lost"]),
            _pct(r["valid_lost_obstacle"]),
            _scaled(r["height_rmse_m"], 100, ".2f"),
            _pct(r["false_obstacle_fraction"]),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def write_csv(path: Path, columns: tuple[str, ...], rows: list[dict[str, Any]]) -> Path:
    with atomic_path(path) as tmp, tmp.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        for r in rows:
            writer.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in columns})
    return path
