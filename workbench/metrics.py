"""The one reading scorer and the one map scorer: every figure of demo, report, compare, paper
and the experiments comes from here, so two of them can never disagree on the same run.

Readings (`score_readings`, `reading_metrics`): a filter's decision against ground-truth labels
(simulator or hand-labelled data), always over the readings that have a range. Per artifact class
(mixed pixel, impulse, dropout, garbled) the fraction removed; the fraction of valid readings
lost, split by readings on obstacles and on the ground (losing an obstacle's points is the costly
error); precision / recall / F1 of "reject".

Maps (`map_metrics`): a height map and obstacle memory (eq. 7, 12, 13) against the true height
field and objects: objects found (lenient: any marked cell on or next to the object; strict: a
fraction of its seen footprint cells marked), false obstacle cells on free ground, height RMSE on
known cells, step-cell recall and precision. Pure numpy and scipy.ndimage.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from workbench.scan import LABEL_NAMES, Label

__all__ = [
    "ARTIFACT_CLASSES",
    "format_comparison",
    "format_metrics",
    "reading_metrics",
    "score_readings",
]

#: label values of the artifacts a filter should remove
ARTIFACT_CLASSES = {
    "mixed": Label.MIXED,
    "impulse": Label.IMPULSE,
    "dropout": Label.DROPOUT,
    "garbled": Label.GARBLED,
}


def _fraction(num: int, den: int) -> float:
    return num / den if den else float("nan")


def _mask(name: str, value: Any, shape: tuple[int, ...]) -> np.ndarray:
    arr = np.asarray(value)
    if arr.shape != shape:
        msg = f"reading_metrics: {name} must have the labels' shape {shape}, got {arr.shape}"
        raise ValueError(msg)
    if arr.dtype != bool:
        msg = f"reading_metrics: {name} must be bool, got dtype {arr.dtype}"
        raise ValueError(msg)
    return arr


def reading_metrics(
    labels: np.ndarray,
    keep: np.ndarray,
    *,
    valid_mask: np.ndarray,
    obstacle_mask: np.ndarray | None = None,
) -> dict[str, float | int]:
    """Score `keep` against `labels` over the readings of `valid_mask` (see `score_readings`,
    which takes the mask from the block's ranges).

    Parameters
    ----------
    labels : (n_scans, n_beams) uint8 — 0 valid, 1 mixed, 2 impulse, 3 dropout, 4 garbled.
    keep : (n_scans, n_beams) bool — the filter's decision (True = kept).
    valid_mask : (n_scans, n_beams) bool — the readings to score: ``np.isfinite(ranges)``, so
        that readings with no range (which no filter can keep) do not count as correct
        rejections. Required: scoring every reading inflates precision and F1.
    obstacle_mask : (n_scans, n_beams) bool, optional — readings whose true hit is on an
        obstacle (the rest count as ground); adds the valid-loss split.

    Returns
    -------
    dict with ``n_scored``, ``kept``; per class c in mixed / impulse / dropout / garbled
    ``n_<c>`` and ``<c>_removed`` (fraction of them removed; dropouts are readings without a
    range, so they are counted over every reading, inside the mask or not, and a filter removes
    them all unless it invents a range); ``n_valid`` and ``valid_lost``
    (fraction of valid readings removed); with an obstacle mask ``n_valid_obstacle``,
    ``valid_lost_obstacle``, ``n_valid_ground``, ``valid_lost_ground``; and for "reject" (the
    positive class: any artifact) ``tp fp fn tn precision recall f1``. A fraction over no
    readings is NaN.
    """
    labels = np.asarray(labels)
    if labels.ndim != 2:
        msg = f"reading_metrics: labels must be (n_scans, n_beams), got shape {labels.shape}"
        raise ValueError(msg)
    keep = _mask("keep", keep, labels.shape)
    scored = _mask("valid_mask", valid_mask, labels.shape)
    unknown = np.setdiff1d(np.unique(labels), list(LABEL_NAMES))
    if unknown.size:
        msg = (
            f"reading_metrics: unknown label value {int(unknown[0])} (known: {sorted(LABEL_NAMES)})"
        )
        raise ValueError(msg)
    removed = scored & ~keep
    out: dict[str, float | int] = {
        "n_scored": int(scored.sum()),
        "kept": _fraction(int((scored & keep).sum()), int(scored.sum())),
    }
    for name, value in ARTIFACT_CLASSES.items():
        # a dropout has no range, so it is outside any valid mask: counted over every reading
        members = (labels == value) if value == Label.DROPOUT else scored & (labels == value)
        out[f"n_{name}"] = int(members.sum())
        out[f"{name}_removed"] = _fraction(int((members & ~keep).sum()), int(members.sum()))
    valid = scored & (labels == Label.VALID)
    out["n_valid"] = int(valid.sum())
    out["valid_lost"] = _fraction(int((valid & removed).sum()), int(valid.sum()))
    if obstacle_mask is not None:
        obstacle = _mask("obstacle_mask", obstacle_mask, labels.shape)
        for part, sel in (("obstacle", obstacle), ("ground", ~obstacle)):
            members = valid & sel
            out[f"n_valid_{part}"] = int(members.sum())
            out[f"valid_lost_{part}"] = _fraction(
                int((members & removed).sum()), int(members.sum())
            )
    artifact = scored & (labels != Label.VALID)
    tp = int((artifact & removed).sum())
    fp = int((valid & removed).sum())
    fn = int((artifact & ~removed).sum())
    tn = int((valid & ~removed).sum())
    precision = _fraction(tp, tp + fp)
    recall = _fraction(tp, tp + fn)
    f1 = (
        2 * precision * recall / (precision + recall)
        if np.isfinite(precision) and np.isfinite(recall) and precision + recall > 0
        else float("nan")
    )
    out.update(tp=tp, fp=fp, fn=fn, tn=tn, precision=precision, recall=recall, f1=f1)
    return out


def score_readings(
    block: Any, keep: np.ndarray | None = None, *, obstacle_mask: np.ndarray | None = None
) -> dict[str, float | int]:
    """`reading_metrics` of a labelled `ScanBlock`: its labels, `keep` (default the block's own
    decision) and the valid mask ``np.isfinite(block.ranges)`` — the one way every command and
    study scores readings.

    Examples
    --------
    >>> import numpy as np
    >>> from workbench.scan import ScanBlock
    >>> block = ScanBlock(
    ...     t=np.zeros(1), ranges=np.array([[1.0, np.nan, 5.0, 1.0]]), angles=np.zeros(4),
    ...     pan=np.zeros(1), tilt=np.zeros(1), labels=np.array([[0, 3, 2, 0]], np.uint8),
    ...     keep=np.array([[True, False, False, True]]))
    >>> m = score_readings(block)
    >>> m["n_scored"], m["impulse_removed"], m["dropout_removed"], m["f1"]
    (3, 1.0, 1.0, 1.0)
    """
    if block.labels is None:
        msg = "score_readings: the block has no labels (simulated or hand-labelled data needed)"
        raise ValueError(msg)
    keep = block.keep if keep is None else keep
    if keep is None:
        msg = "score_readings: no decision to score: pass keep or a block with keep"
        raise ValueError(msg)
    return reading_metrics(
        block.labels, keep, valid_mask=np.isfinite(block.ranges), obstacle_mask=obstacle_mask
    )


def _pct(value: float) -> str:
    return "—" if not np.isfinite(value) else f"{100 * value:.2f} %"


def _num(value: float) -> str:
    return "—" if not np.isfinite(value) else f"{value:.3f}"


def format_metrics(metrics: Mapping[str, Any]) -> str:
    """A plain-text table of `reading_metrics` output, for the CLI."""
    rows = [("readings", "count", "removed")]
    for name in ARTIFACT_CLASSES:
        rows.append((name, str(metrics[f"n_{name}"]), _pct(metrics[f"{name}_removed"])))
    rows.append(("valid", str(metrics["n_valid"]), _pct(metrics["valid_lost"])))
    if "n_valid_obstacle" in metrics:
        rows.append(
            (
                "  on obstacles",
                str(metrics["n_valid_obstacle"]),
                _pct(metrics["valid_lost_obstacle"]),
            )
        )
        rows.append(
            ("  on ground", str(metrics["n_valid_ground"]), _pct(metrics["valid_lost_ground"]))
        )
    widths = [max(len(r[k]) for r in rows) for k in range(3)]
    lines = [f"{r[0]:<{widths[0]}}  {r[1]:>{widths[1]}}  {r[2]:>{widths[2]}}" for r in rows]
    lines.insert(1, "-" * len(lines[0]))
    lines.append(
        f"reject: precision {_num(metrics['precision'])}  recall {_num(metrics['recall'])}  "
        f"F1 {_num(metrics['f1'])}  (tp {metrics['tp']}, fp {metrics['fp']}, fn {metrics['fn']})"
    )
    lines.append(f"scored {metrics['n_scored']} readings, kept {_pct(metrics['kept'])}")
    return "\n".join(lines)


def format_comparison(results: Mapping[str, Mapping[str, Any]]) -> str:
    """One row per filter (name -> `reading_metrics` dict): removed per class, valid lost, F1."""
    cols = ["mixed_removed", "impulse_removed", "valid_lost"]
    head = ["filter", "mixed removed", "impulse removed", "valid lost"]
    split = any("valid_lost_obstacle" in m for m in results.values())
    if split:
        cols += ["valid_lost_obstacle", "valid_lost_ground"]
        head += ["lost on obstacles", "lost on ground"]
    head += ["precision", "recall", "F1"]
    rows = [head]
    for name, m in results.items():
        row = [name] + [_pct(m.get(c, float("nan"))) for c in cols]
        row += [_num(m["precision"]), _num(m["recall"]), _num(m["f1"])]
        rows.append(row)
    widths = [max(len(r[k]) for r in rows) for k in range(len(head))]
    lines = [
        "  ".join(
            f"{v:<{w}}" if k == 0 else f"{v:>{w}}"
            for k, (v, w) in enumerate(zip(r, widths, strict=True))
        )
        for r in rows
    ]
    lines.insert(1, "-" * len(lines[0]))
    return "\n".join(lines)
