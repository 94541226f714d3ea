"""experiments/seeds.py: mean ± sd over seeds and the seed list."""

from __future__ import annotations

import math

import numpy as np
import pytest

from experiments.seeds import Stat, parse_seeds, seed_list


def test_stat_is_the_sample_mean_and_sd_of_the_finite_values() -> None:
    values = [0.2, 0.4, math.nan, 0.9]
    s = Stat.of(values)
    assert s.n == 3 and s.values == tuple(values)
    assert s.mean == pytest.approx(0.5)
    assert s.sd == pytest.approx(np.std([0.2, 0.4, 0.9], ddof=1))
    assert s.pct(1) == f"50.0 ± {100 * s.sd:.1f} %"
    assert s.count_at_least(0.4) == 2
    one = Stat.of([0.25])
    assert (one.mean, one.sd, one.fmt(100, 0, "cm")) == (0.25, 0.0, "25 ± 0 cm")
    assert Stat.of([math.nan]).fmt() == "—"


def test_seed_lists() -> None:
    assert parse_seeds("0-9") == list(range(10))
    assert parse_seeds("3, 1,3, 5-6") == [3, 1, 5, 6]
    assert seed_list(4, 3) == [4, 5, 6]
    for bad in ("", "5-2", "x"):
        with pytest.raises(ValueError):
            parse_seeds(bad)
    with pytest.raises(ValueError):
        seed_list(0, 0)


def test_maps_groundtruth_over_seeds_is_mean_and_sd_per_filter(tmp_path, monkeypatch) -> None:
    from experiments import maps_groundtruth as mg

    def fake_run(out, *, seed, **kwargs):
        assert kwargs == {"quick": True}
        figures = dict.fromkeys(mg.SEED_KEYS, 0.5)
        figures["object_recall_strict_ever"] = 0.25 * (seed + 1)  # 0.25, 0.5
        return {"filters": {"daf": figures, "ror": {"error": "took too long"}}}

    monkeypatch.setattr(mg, "run", fake_run)
    summary = mg.over_seeds(tmp_path, [0, 1], quick=True)
    strict = summary["stats"]["daf"]["object_recall_strict_ever"]
    assert (strict.mean, strict.n) == (0.375, 2)
    assert strict.sd == pytest.approx(np.std([0.25, 0.5], ddof=1))
    assert summary["stats"]["ror"]["height_rmse_m"].n == 0  # failed runs are not averaged
    assert "| daf | 50.0 ± 0.0 % / 37.5 ± 17.7 % |" in (tmp_path / "seeds.md").read_text()
    assert "Seeds: 0, 1" in summary["table"]
