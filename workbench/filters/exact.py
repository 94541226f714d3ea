"""Exact threshold tests on quantised ranges: the one place the filters' tie rule lives.

LMS ranges are integer codes (cm or mm); in metres a difference of exactly one quantum is not
exactly the quantum (``1.24 - 1.23 = 0.010000000000000009``), so ``Δρ ≤ δ`` decided on floats
rejects readings the paper's rule (eq. 9–10: noise only if Δρ_min > δ) keeps. Every filter that
compares ranges with a threshold decides through a `RangeScale`:

- **on integer codes** when the block carries ``codes`` and ``meta["units"]`` (``"cm"`` or
  ``"mm"``) and the codes are the readings' distance values (``codes == ρ·units`` on every reading
  with an echo, as the LMS decoder and the simulator write them). Ranges become float64 codes
  (exact integers) and a threshold δ in metres becomes ``δ·units`` codes, taken with
  `CODE_TOLERANCE` of slack: a difference of n codes passes ``≤ δ`` iff n ≤ ⌊δ·units + 10⁻⁶⌋, so
  δ = 1 cm is exactly one code in cm mode and 10 codes in mm mode.
- **in metres with `RANGE_TOLERANCE`** (10⁻⁹ m) otherwise: ``a ≤ δ`` is ``a ≤ δ + 10⁻⁹ m``, far
  below any scanner's resolution (1 mm) and far above the float error of a difference of two
  ranges below 100 m (≈ 10⁻¹⁴ m), so quantised data decided in metres give the same answer as on
  the codes.

Ties are therefore kept: a reading exactly at a threshold passes a "within" test (``≤``) and fails
an "outside" test (``>``), whatever the float representation.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.scan import ScanBlock

__all__ = [
    "CODE_TOLERANCE",
    "METRES",
    "RANGE_TOLERANCE",
    "SCALES",
    "UNITS_PER_METRE",
    "RangeScale",
    "decision_ranges",
    "range_scale",
]

#: metres — slack of every range/height comparison made in metres (10⁻⁹ m)
RANGE_TOLERANCE = 1e-9
#: codes — slack of every comparison made on integer codes (10⁻⁶ code)
CODE_TOLERANCE = 1e-6
#: the LMS range units a block may carry in ``meta["units"]``, as codes per metre
UNITS_PER_METRE = {"cm": 100.0, "mm": 1000.0}


@dataclass(frozen=True)
class RangeScale:
    """The units a filter decides in: metres (``per_metre`` = 1) or integer codes.

    Comparisons (`le`, `lt`, `gt`, `ge`) take the tie rule of the module docstring; NaN compares
    False in all of them (a missing reading is never within, nor beyond, a threshold).
    """

    per_metre: float = 1.0
    quantised: bool = False

    @property
    def tolerance(self) -> float:
        """The slack of a comparison, in the scale's units."""
        return CODE_TOLERANCE if self.quantised else RANGE_TOLERANCE

    def length(self, metres: np.ndarray | float) -> np.ndarray | float:
        """A length (threshold, σ) in metres in the scale's units."""
        return metres * self.per_metre if self.quantised else metres

    def bound(self, limit: np.ndarray | float) -> np.ndarray:
        """What a value is compared with for ``≤ limit`` / ``> limit`` under the tie rule: ``value
        ≤ limit`` is ``value <= bound(limit)`` (the compiled kernels compare with it)."""
        return np.asarray(limit) + self.tolerance

    def le(self, value: np.ndarray, limit: np.ndarray | float) -> np.ndarray:
        """value ≤ limit, a tie included (both in the scale's units)."""
        return np.asarray(value) <= self.bound(limit)

    def gt(self, value: np.ndarray, limit: np.ndarray | float) -> np.ndarray:
        """value > limit, a tie excluded."""
        return np.asarray(value) > self.bound(limit)

    def lt(self, value: np.ndarray, limit: np.ndarray | float) -> np.ndarray:
        """value < limit, a tie excluded."""
        return np.asarray(value) < np.asarray(limit) - self.tolerance

    def ge(self, value: np.ndarray, limit: np.ndarray | float) -> np.ndarray:
        """value ≥ limit, a tie included."""
        return np.asarray(value) >= np.asarray(limit) - self.tolerance


#: decisions in metres with `RANGE_TOLERANCE` (bare arrays, blocks without codes or units)
METRES = RangeScale()
#: every scale a block may be decided in: metres, then each of `UNITS_PER_METRE` in order (the
#: index is the scale's number in the DAF's kernels, `workbench.filters._daf_kernels.Rule`)
SCALES = (METRES, *(RangeScale(per_metre=p, quantised=True) for p in UNITS_PER_METRE.values()))


def _codes_image(block: ScanBlock, per_metre: float) -> np.ndarray | None:
    scaled = block.ranges * per_metre
    gap = scaled - block.codes.astype(np.float64)
    np.abs(gap, out=gap)
    # fmax skips NaN (no echo): only readings with an echo must match their codes
    if gap.size and np.fmax.reduce(gap, axis=None) > CODE_TOLERANCE:
        return None  # the codes are not these readings (specials only, or edited ranges)
    return np.rint(scaled, out=scaled)  # = the codes, exactly; NaN where no echo


def decision_ranges(block: ScanBlock | np.ndarray) -> tuple[np.ndarray, RangeScale]:
    """The range image a filter decides on and its scale.

    Parameters
    ----------
    block : ScanBlock, or (n_scans, n_beams) float — metres, NaN where no echo.

    Returns
    -------
    image : (n_scans, n_beams) float64 — integer codes (exact in float64) when the block carries
        ``codes`` and ``meta["units"]`` that describe its readings, else the ranges in metres;
        NaN where no echo.
    scale : RangeScale — convert thresholds with ``scale.length`` and compare with ``scale.le`` …
    """
    if not isinstance(block, ScanBlock):
        return np.asarray(block, dtype=np.float64), METRES
    per_metre = UNITS_PER_METRE.get(block.meta.get("units")) if block.meta else None
    if per_metre is not None and block.codes is not None:
        image = _codes_image(block, per_metre)
        if image is not None:
            return image, RangeScale(per_metre=per_metre, quantised=True)
    return block.ranges, METRES


def range_scale(block: ScanBlock | np.ndarray) -> RangeScale:
    """The scale `decision_ranges` would decide `block` in."""
    return decision_ranges(block)[1]
