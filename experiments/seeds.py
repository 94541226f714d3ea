"""Figures over several seeds: the seed list, mean ± sample standard deviation, and how they are
printed. A reproduction reports the spread of its figure, not one lucky draw.

    >>> s = Stat.of([0.97, 0.99, float("nan"), 0.98])
    >>> (s.n, round(s.mean, 4), round(s.sd, 4))
    (3, 0.98, 0.01)
    >>> s.pct(1)
    '98.0 ± 1.0 %'
    >>> parse_seeds("0-3,7")
    [0, 1, 2, 3, 7]
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

__all__ = ["Stat", "parse_seeds", "seed_list"]


@dataclass(frozen=True)
class Stat:
    """Mean and sample standard deviation (ddof = 1; 0 for one value) of the finite values."""

    mean: float
    sd: float
    n: int
    values: tuple[float, ...]

    @classmethod
    def of(cls, values: Iterable[float]) -> Stat:
        vals = tuple(float(v) for v in values)
        finite = np.array([v for v in vals if math.isfinite(v)], float)
        if finite.size == 0:
            return cls(math.nan, math.nan, 0, vals)
        sd = float(finite.std(ddof=1)) if finite.size > 1 else 0.0
        return cls(float(finite.mean()), sd, int(finite.size), vals)

    def fmt(self, scale: float = 1.0, digits: int = 1, unit: str = "") -> str:
        """``mean ± sd unit`` with `scale` applied (— when there is no finite value)."""
        if self.n == 0:
            return "—"
        tail = f" {unit}" if unit else ""
        return f"{scale * self.mean:.{digits}f} ± {scale * self.sd:.{digits}f}{tail}"

    def pct(self, digits: int = 1) -> str:
        """As a percentage: ``98.0 ± 1.0 %``."""
        return self.fmt(100.0, digits, "%")

    def count_at_least(self, bound: float) -> int:
        """How many of the finite values are ≥ `bound`."""
        return sum(1 for v in self.values if math.isfinite(v) and v >= bound)


def parse_seeds(text: str) -> list[int]:
    """``"0-9"``, ``"0,3,5"`` or ``"0-4,10"`` as a list of seeds (≥ 0, in order, no repeats)."""
    seeds: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if not part:
            continue
        if "-" in part:
            lo, hi = part.split("-", 1)
            a, b = int(lo), int(hi)
            if b < a:
                msg = f"seed range {part!r} runs backwards"
                raise ValueError(msg)
            seeds.extend(range(a, b + 1))
        else:
            seeds.append(int(part))
    out = list(dict.fromkeys(seeds))
    if not out:
        msg = f"no seeds in {text!r}"
        raise ValueError(msg)
    return out


def seed_list(first: int, n: int) -> list[int]:
    """`n` consecutive seeds from `first`."""
    if n < 1:
        msg = f"need at least one seed, got n = {n}"
        raise ValueError(msg)
    return list(range(first, first + n))
