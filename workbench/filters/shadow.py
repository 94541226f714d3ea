"""ROS laser_filters' ScanShadowsFilter (veiling / mixed-pixel filter), per scan, vectorised.

Two returns P1 = (r1, 0) and P2 = (r2, θ) of one scan (θ the included angle, up to `window`
beams apart) form a "shadow" when the segment P1P2 runs within `min_angle` of the line of sight
at P1 (tan of the angle at P1 between (min_angle, 180° − max_angle)). Then every reading within
`neighbors` beams of P1 that is farther than P1 is removed (and P1 itself if asked).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy import ndimage

from workbench.errors import InputError
from workbench.filters._registry import FilterSpec
from workbench.filters._stream import ScanWindowStream
from workbench.filters.exact import decision_ranges
from workbench.scan import ScanBlock
from workbench.schema import ConfigValueError, spec

__all__ = ["ShadowFilter", "ShadowParams", "shadow_filter", "shadow_points"]


@dataclass(frozen=True)
class ShadowParams:
    """ROS noetic defaults: min_angle 10°, max_angle 170°, window 1, neighbors 20,
    remove_shadow_start_point false. Angles in degrees (min in [0, 90], max in [90, 180])."""

    min_angle_deg: float = field(default=10.0, metadata=spec(lo=0.0, hi=90.0))
    max_angle_deg: float = field(default=170.0, metadata=spec(lo=90.0, hi=180.0))
    window: int = field(default=1, metadata=spec(lo=1, hi=1000))
    neighbors: int = field(default=20, metadata=spec(lo=0, hi=10000))
    remove_shadow_start_point: bool = False

    def __post_init__(self) -> None:
        if self.min_angle_deg > self.max_angle_deg:
            raise ConfigValueError(
                "min_angle_deg",
                f"must be <= max_angle_deg ({self.max_angle_deg!r}), got {self.min_angle_deg!r}",
            )


def shadow_points(
    ranges: np.ndarray,
    angles: np.ndarray,
    *,
    min_angle_deg: float = 10.0,
    max_angle_deg: float = 170.0,
    window: int = 1,
) -> np.ndarray:
    """(n_scans, n_beams) bool — readings that start a shadow (the ROS `isShadow` test against
    any neighbour within `window` beams). NaN readings never take part."""
    r = np.asarray(ranges, dtype=np.float64)
    lam = np.asarray(angles, dtype=np.float64)
    if r.ndim != 2 or lam.shape != (r.shape[1],):
        msg = f"ranges must be (n_scans, n_beams) and angles (n_beams,), got {r.shape} and {lam.shape}"
        raise InputError(msg)
    tan_min = abs(np.tan(np.deg2rad(min_angle_deg)))
    tan_max = -abs(np.tan(np.deg2rad(max_angle_deg)))
    b = r.shape[1]
    shadow = np.zeros(r.shape, dtype=bool)
    with np.errstate(divide="ignore", invalid="ignore"):
        for y in range(-window, window + 1):
            if y == 0 or abs(y) >= b:
                continue
            i = slice(max(0, -y), b - max(0, y))  # P1 = beam i, P2 = beam i + y
            j = slice(max(0, y), b - max(0, -y))
            theta = lam[j] - lam[i]
            r1, r2 = r[:, i], r[:, j]
            t = r2 * np.abs(np.sin(theta)) / (r1 - r2 * np.cos(theta))
            shadow[:, i] |= (t < tan_min) & (t > tan_max)
    return shadow


def shadow_filter(
    block: ScanBlock,
    *,
    min_angle_deg: float = 10.0,
    max_angle_deg: float = 170.0,
    window: int = 1,
    neighbors: int = 20,
    remove_shadow_start_point: bool = False,
) -> np.ndarray:
    """keep : (n_scans, n_beams) bool — False for readings the shadow filter deletes and for NaN.

    Parameters
    ----------
    block : ScanBlock — `ranges` (metres, NaN = no echo) and `angles` (rad) are used.
    min_angle_deg, max_angle_deg : degrees — the allowed angle band at P1.
    window : beams compared with each reading on either side.
    neighbors : beams either side of a shadow start whose farther readings are deleted.
    remove_shadow_start_point : also delete the start point itself (ROS noetic option).

    Only readings strictly farther than the shadow start are deleted: a neighbour at the same
    range (a tie) stays. A block with ``codes`` and ``meta["units"]`` is decided on its integer
    codes (`workbench.filters.exact`); the angle test itself is on the geometry, as in ROS.
    """
    r, scale = decision_ranges(block)
    start = shadow_points(
        r, block.angles, min_angle_deg=min_angle_deg, max_angle_deg=max_angle_deg, window=window
    )
    # reading k is deleted when a shadow start within `neighbors` beams is nearer than it
    nearest = ndimage.minimum_filter1d(
        np.where(start, r, np.inf), size=2 * neighbors + 1, axis=1, mode="constant", cval=np.inf
    )
    deleted = scale.lt(nearest, r)
    if remove_shadow_start_point:
        deleted |= start
    return np.isfinite(r) & ~deleted


class ShadowFilter:
    """Streaming `shadow_filter` (each scan on its own: no delay)."""

    name = "shadow"
    latency_scans = 0

    def __init__(self, params: ShadowParams | None = None, **overrides: Any) -> None:
        params = params or ShadowParams()
        self.params = dataclasses.replace(params, **overrides) if overrides else params
        self._stream = ScanWindowStream(self._decide, lookback=0, lookahead=0)

    def _decide(self, block: ScanBlock) -> np.ndarray:
        return shadow_filter(block, **dataclasses.asdict(self.params))

    def push(self, block: ScanBlock) -> ScanBlock | None:
        return self._stream.push(block)

    def flush(self) -> ScanBlock | None:
        return self._stream.flush()


SPEC = FilterSpec(
    name="shadow",
    params=ShadowParams,
    summary="ROS laser_filters ScanShadowsFilter: delete readings veiled behind a depth edge",
    latency="none (per scan)",
    run_batch=lambda block, p, mount: shadow_filter(block, **dataclasses.asdict(p)),
    run_stream=lambda p, mount: ShadowFilter(p),
)
