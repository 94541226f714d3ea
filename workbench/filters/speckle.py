"""ROS laser_filters' LaserScanSpeckleFilter, per scan, vectorised.

Windows of `filter_window` consecutive beams starting at every beam s ≤ n − W are tested
("distance": every reading of the window within `max_range_difference` of the first; "radius
outlier": at least W readings within ±W beams of s closer than `max_range_difference` in the
plane). A reading is kept if any window covering it passes, or if it is beyond `max_range`.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from workbench.errors import InputError
from workbench.filters._registry import FilterSpec
from workbench.filters._stream import ScanWindowStream
from workbench.filters.exact import decision_ranges
from workbench.scan import ScanBlock
from workbench.schema import spec

__all__ = ["SpeckleFilter", "SpeckleParams", "speckle_filter"]


@dataclass(frozen=True)
class SpeckleParams:
    """ROS cfg defaults: filter_type distance (0), max_range 2.0 m, max_range_difference 0.4 m,
    filter_window 4. Readings beyond `max_range` are never removed — with the ROS default of
    2 m that leaves most LMS291 readings alone; set it to the sensor's range to filter them all."""

    filter_type: Literal["distance", "radius_outlier"] = "distance"
    max_range: float = field(default=2.0, metadata=spec(lo=0.0))
    max_range_difference: float = field(default=0.4, metadata=spec(lo=0.0))
    filter_window: int = field(default=4, metadata=spec(lo=1, hi=1000))


def speckle_filter(
    block: ScanBlock,
    *,
    filter_type: str = "distance",
    max_range: float = 2.0,
    max_range_difference: float = 0.4,
    filter_window: int = 4,
) -> np.ndarray:
    """keep : (n_scans, n_beams) bool — the readings the speckle filter keeps (never NaN ones).

    Parameters
    ----------
    block : ScanBlock — `ranges` (metres, NaN = no echo) and `angles` (rad).
    filter_type : {'distance', 'radius_outlier'}
    max_range : metres — readings beyond it are always kept.
    max_range_difference : metres — range difference (distance) or planar distance (radius).
    filter_window : W, beams per window.

    Notes
    -----
    Range tests keep their ties (a difference or distance equal to `max_range_difference`
    passes; a reading equal to `max_range` is filtered like any other) and a block with
    ``codes`` and ``meta["units"]`` is decided on its integer codes (`workbench.filters.exact`).
    """
    r, scale = decision_ranges(block)
    lam = block.angles
    n_beams = r.shape[1]
    w = int(filter_window)
    if w < 1 or n_beams < w:
        msg = f"filter_window must be in 1 … n_beams ({n_beams}), got {filter_window!r}"
        raise InputError(msg)
    n_starts = n_beams - w + 1
    d = scale.length(max_range_difference)
    starts = r[:, :n_starts]
    if filter_type == "distance":
        ok = np.isfinite(starts)
        for k in range(1, w):
            ok &= scale.le(np.abs(r[:, k : k + n_starts] - starts), d)  # NaN compares False
    elif filter_type == "radius_outlier":
        count = np.zeros(starts.shape, dtype=np.int64)
        s = np.arange(n_starts)
        for y in range(-w, w + 1):
            j = s + y
            inside = (j >= 0) & (j < n_beams) & (y != 0)
            if not inside.any():
                continue
            si, ji = s[inside], j[inside]
            r1, r2 = r[:, si], r[:, ji]
            with np.errstate(invalid="ignore"):
                dist = np.sqrt(r1**2 + r2**2 - 2 * r1 * r2 * np.cos(lam[ji] - lam[si]))
            count[:, si] += scale.le(dist, d)
        ok = count >= w
    else:
        msg = f"filter_type must be 'distance' or 'radius_outlier', got {filter_type!r}"
        raise InputError(msg)
    # reading p is covered by the windows starting at max(0, p − W + 1) … min(p, n − W)
    c = np.concatenate([np.zeros((r.shape[0], 1), np.int64), np.cumsum(ok, axis=1)], axis=1)
    p = np.arange(n_beams)
    hi = np.minimum(p, n_starts - 1) + 1
    lo = np.maximum(0, p - w + 1)
    any_ok = (c[:, hi] - c[:, lo]) > 0
    return np.isfinite(r) & (any_ok | scale.gt(r, scale.length(max_range)))


class SpeckleFilter:
    """Streaming `speckle_filter` (each scan on its own: no delay)."""

    name = "speckle"
    latency_scans = 0

    def __init__(self, params: SpeckleParams | None = None, **overrides: Any) -> None:
        params = params or SpeckleParams()
        self.params = dataclasses.replace(params, **overrides) if overrides else params
        self._stream = ScanWindowStream(self._decide, lookback=0, lookahead=0)

    def _decide(self, block: ScanBlock) -> np.ndarray:
        return speckle_filter(block, **dataclasses.asdict(self.params))

    def push(self, block: ScanBlock) -> ScanBlock | None:
        return self._stream.push(block)

    def flush(self) -> ScanBlock | None:
        return self._stream.flush()


SPEC = FilterSpec(
    name="speckle",
    params=SpeckleParams,
    summary="ROS laser_filters speckle filter: keep readings in a consistent window of W beams",
    latency="none (per scan)",
    run_batch=lambda block, p, mount: speckle_filter(block, **dataclasses.asdict(p)),
    run_stream=lambda p, mount: SpeckleFilter(p),
)
