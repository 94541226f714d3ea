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
    "TIMING_COLUMNS",
    "markdown_cells",
    "markdown_summary",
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


def summarise(results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per filter setting: the scores averaged over every drive of the grid."""
    out = []
    labels = list(dict.fromkeys(r["label"] for r in results if "error" not in r))
    for label in labels:
        rows = [r for r in results if r.get("label") == label and "error" not in r]
        row: dict[str, Any] = {k: rows[0][k] for k in SETTING_KEYS}
        for key in (*SCORE_KEYS, "readings_per_s", "latency_s", "false_obstacles"):
            row[key] = _mean([r.get(key) for r in rows])
        row["latency_capped"] = any(r.get("latency_scans") == LATENCY_PROBE for r in rows)
        row["cells"] = len(rows)
        out.append(row)
    return out


def _pct(v: Any) -> str:
    return f"{100 * v:.1f} %" if _finite(v) else "—"


def _scaled(v: Any, factor: float, fmt: str) -> str:
    return format(v * factor, fmt) if _finite(v) else "—"


def markdown_summary(summary: list[dict[str, Any]]) -> str:
    """The summary as a Markdown table (means over the drives)."""
    head = [
        "filter setting",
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
