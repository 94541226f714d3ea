"""Reading metrics: known answers on hand-made label/keep images."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.metrics import format_comparison, format_metrics, reading_metrics


def test_known_counts_and_fractions() -> None:
    labels = np.array([[0, 0, 0, 0, 1, 1], [2, 2, 3, 0, 0, 4]], np.uint8)
    keep = np.array([[1, 1, 1, 0, 0, 1], [0, 1, 0, 1, 0, 0]], bool)
    obstacle = np.zeros_like(keep)
    obstacle[0, :2] = obstacle[1, 4] = True
    every = np.ones_like(keep)
    m = reading_metrics(labels, keep, valid_mask=every, obstacle_mask=obstacle)
    assert m["n_valid"] == 6 and m["valid_lost"] == pytest.approx(2 / 6)
    assert (m["n_mixed"], m["mixed_removed"]) == (2, 0.5)
    assert (m["n_impulse"], m["impulse_removed"]) == (2, 0.5)
    assert (m["n_dropout"], m["dropout_removed"], m["garbled_removed"]) == (1, 1.0, 1.0)
    # valid on obstacles: (0,0) kept, (0,1) kept, (1,4) removed -> 1/3; ground (0,2),(0,3),(1,3)
    assert m["valid_lost_obstacle"] == pytest.approx(1 / 3)
    assert m["valid_lost_ground"] == pytest.approx(1 / 3)
    # reject: artifacts removed 4 of 6 (tp 4, fn 2); valid removed 2 (fp)
    assert (m["tp"], m["fp"], m["fn"], m["tn"]) == (4, 2, 2, 4)
    assert m["precision"] == pytest.approx(4 / 6) and m["recall"] == pytest.approx(4 / 6)
    assert m["f1"] == pytest.approx(4 / 6)
    text = format_metrics(m)
    assert "mixed" in text and "50.00 %" in text and "on obstacles" in text
    assert "F1 0.667" in text
    table = format_comparison({"daf": m, "none": reading_metrics(labels, every, valid_mask=every)})
    assert table.splitlines()[0].split()[0] == "filter" and "none" in table


def test_valid_mask_excludes_readings_without_range() -> None:
    labels = np.array([[0, 3, 3, 1]], np.uint8)
    keep = np.array([[1, 0, 0, 0]], bool)
    m = reading_metrics(labels, keep, valid_mask=np.array([[1, 0, 0, 1]], bool))
    # a dropout has no range: counted over every reading, outside precision and recall
    assert m["n_dropout"] == 2 and m["dropout_removed"] == 1.0
    assert (m["tp"], m["fn"], m["precision"], m["recall"]) == (1, 0, 1.0, 1.0)
    assert "—" in format_metrics(m)


def test_nothing_removed_has_undefined_precision() -> None:
    every = np.ones((2, 2), bool)
    m = reading_metrics(np.zeros((2, 2), np.uint8), every, valid_mask=every)
    assert np.isnan(m["precision"]) and np.isnan(m["recall"]) and np.isnan(m["f1"])
    assert m["valid_lost"] == 0.0 and m["kept"] == 1.0


def test_bad_inputs_are_named() -> None:
    every = np.ones((2, 2), bool)
    with pytest.raises(
        ValueError, match=r"keep must have the labels' shape \(2, 2\), got \(2, 3\)"
    ):
        reading_metrics(np.zeros((2, 2), np.uint8), np.ones((2, 3), bool), valid_mask=every)
    with pytest.raises(ValueError, match="keep must be bool, got dtype int64"):
        reading_metrics(np.zeros((2, 2), np.uint8), np.ones((2, 2), np.int64), valid_mask=every)
    with pytest.raises(ValueError, match=r"unknown label value 7"):
        reading_metrics(np.full((2, 2), 7, np.uint8), every, valid_mask=every)
