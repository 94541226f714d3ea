"""What feeds a virtual LMS: anything that can say what each beam measures at a given time.

The simulator implements it (ray casting a scene, with the beam model's artifacts); so does a
range-log player. The virtual LMS291 calls `measure` once per mirror turn with the times and
angles of the beams that turn measures, so a scene moves between the two turns of a 0.5° scan.
A source whose readings depend only on each beam's time and angle (and its turn) says so with
``many_turns = True``: the unpaced device then asks it for many turns in one call (consecutive
turns in time order), for the same readings in fewer calls.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Protocol, runtime_checkable

import numpy as np

__all__ = ["Measurement", "RangeSource"]


@dataclass(frozen=True)
class Measurement:
    """What the beams of one turn measured.

    ranges : (n,) float64 — metres; NaN where the device reports a special code.
    codes : (n,) uint16 — the device's special value where `ranges` is NaN (≥ mask − 8, e.g.
        8183 … 8191 in cm mode: dazzle, no echo …), 0 elsewhere.
    labels : (n,) uint8 or None — ground truth (workbench.scan.Label) when the source knows it.
    """

    ranges: np.ndarray
    codes: np.ndarray
    labels: np.ndarray | None = None


@runtime_checkable
class RangeSource(Protocol):
    """A source of range readings, queried beam by beam in time order.

    Optional: ``many_turns = True`` — `measure` accepts the beams of several complete mirror
    turns at once and answers every beam exactly as one call per turn would.
    """

    def measure(self, times: np.ndarray, angles: np.ndarray) -> Measurement:
        """times : (n,) float64 s (absolute, non-decreasing); angles : (n,) float64 rad λ."""
        ...
