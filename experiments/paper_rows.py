"""The table's rows for `experiments.paper`: one `Row` per measured quantity, and how a figure
measured over seeds is written (mean ± sd, the verdict against the paper's claim)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from experiments.seeds import Stat

__all__ = ["N_SEEDS", "QUICK_SEEDS", "Row"]


#: seeds per figure: a full run and --quick (the test suite runs --quick)
N_SEEDS, QUICK_SEEDS = 10, 2


@dataclass
class Row:
    """One line of the table. `value` is the measured number behind `ours` (SI units or a
    fraction; None when the row is a yes/no), `extra` any further measured numbers."""

    key: str
    quantity: str
    paper: str
    ours: str
    how: str
    value: float | None = None
    extra: dict[str, Any] | None = None
    #: seeds behind `ours` (its mean ± sd); 0: exact (no random draw), 1: one run
    n: int = 0

    @property
    def runs(self) -> str:
        """The table's "n" column."""
        return "exact" if self.n == 0 else "1 run" if self.n == 1 else f"{self.n} seeds"


def _pct(v: float, digits: int = 1) -> str:
    return "—" if v is None or not math.isfinite(v) else f"{100 * v:.{digits}f} %"


def _seeds(seeds: int | Sequence[int]) -> list[int]:
    return [int(seeds)] if isinstance(seeds, int | np.integer) else [int(s) for s in seeds]


def _seed_text(seeds: list[int]) -> str:
    if len(seeds) > 2 and seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"seeds {seeds[0]}–{seeds[-1]}"
    return f"seed{'s' if len(seeds) > 1 else ''} {', '.join(map(str, seeds))}"


def _stat_row(
    key: str, quantity: str, paper_says: str, stat: Stat, how: str, digits: int = 1, **extra: Any
) -> Row:
    """A row whose figure is a fraction measured over seeds: ours = mean ± sd (%)."""
    return Row(
        key,
        quantity,
        paper_says,
        stat.pct(digits),
        how,
        stat.mean,
        {"sd": stat.sd, "per_seed": list(stat.values), **extra},
        n=stat.n,
    )


def _verdict(stat: Stat, claim: float) -> str:
    """Does a figure measured over seeds reach the paper's `claim`?"""
    reached = stat.count_at_least(claim)
    if stat.mean >= claim:
        word = "holds"
    elif stat.mean + stat.sd >= claim:
        word = "holds within 1 sd"
    else:
        word = "does not hold"
    return f"{word}: ≥ {100 * claim:.0f} % in {reached} of {stat.n} seeds"
