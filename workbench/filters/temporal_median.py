"""Per-beam temporal median: ROS laser_filters' LaserArrayFilter (MultiChannelMedianFilter).

For each beam the lower median of the last `number_of_observations` readings (this scan
included, fewer at the start of a stream) — causal, no delay. As a reading filter: a reading is
rejected when it lies more than k·σ(ρ) from that median. Registry name ``temporal-median``.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from workbench.errors import InputError
from workbench.filters._registry import FilterSpec
from workbench.filters._stream import ScanWindowStream
from workbench.filters.exact import decision_ranges
from workbench.filters.sigma import SigmaTable, resolve_sigma, sigma_at
from workbench.scan import ScanBlock
from workbench.schema import spec

__all__ = [
    "TemporalMedianFilter",
    "TemporalMedianParams",
    "temporal_median",
    "temporal_median_filter",
]


@dataclass(frozen=True)
class TemporalMedianParams:
    """number_of_observations : scans in the per-beam buffer (ROS examples: 5).
    k, sigma : a reading is kept within k·σ(ρ) of the median (default 3 × 0.01 m); σ in metres
    or a `SigmaTable`."""

    number_of_observations: int = field(default=5, metadata=spec(lo=1, hi=1000))
    k: float = field(default=3.0, metadata=spec(lo=0.0, hi=1000.0, lo_open=True))
    sigma: float | SigmaTable | str = field(default=0.01, metadata=spec(lo=0.0))

    def __post_init__(self) -> None:
        object.__setattr__(self, "sigma", resolve_sigma(self.sigma))


def temporal_median(ranges: np.ndarray, *, number_of_observations: int = 5) -> np.ndarray:
    """(n_scans, n_beams) float64 — per beam, the lower median of the finite readings among
    the last `number_of_observations` scans (this one included); NaN if none is finite.

    ROS orders NaN arbitrarily; here NaN readings simply do not enter the buffer's median.
    """
    r = np.asarray(ranges, dtype=np.float64)
    if r.ndim != 2:
        msg = f"ranges must be (n_scans, n_beams), got shape {r.shape}"
        raise InputError(msg)
    n_obs = int(number_of_observations)
    if n_obs < 1:
        msg = f"number_of_observations must be >= 1, got {number_of_observations!r}"
        raise InputError(msg)
    b = r.shape[1]
    padded = np.concatenate([np.full((n_obs - 1, b), np.nan), r])
    windows = np.lib.stride_tricks.sliding_window_view(padded, n_obs, axis=0)  # (n, b, n_obs)
    s = np.sort(windows, axis=-1)
    m = np.isfinite(s).sum(axis=-1)
    idx = np.clip((m - 1) // 2, 0, None)[..., None]  # lower median: n/2 - 1 for even n
    med = np.take_along_axis(s, idx, -1)[..., 0]
    med[m == 0] = np.nan
    return med


def temporal_median_filter(
    block: ScanBlock | np.ndarray,
    *,
    number_of_observations: int = 5,
    k: float = 3.0,
    sigma: float | SigmaTable = 0.01,
) -> np.ndarray:
    """keep : (n_scans, n_beams) bool — True where |ρ − temporal_median(ρ)| ≤ k·σ(ρ), a tie
    kept; a block with ``codes`` and ``meta["units"]`` is decided on its integer codes
    (`workbench.filters.exact`)."""
    r = block.ranges if isinstance(block, ScanBlock) else np.asarray(block, dtype=np.float64)
    sigma = resolve_sigma(sigma)
    image, scale = decision_ranges(block if isinstance(block, ScanBlock) else r)
    med = temporal_median(image, number_of_observations=number_of_observations)
    return scale.le(np.abs(image - med), scale.length(k * sigma_at(r, sigma)))


class TemporalMedianFilter:
    """Streaming `temporal_median_filter`: causal (no delay), holds the last n − 1 scans."""

    name = "temporal-median"
    latency_scans = 0

    def __init__(self, params: TemporalMedianParams | None = None, **overrides: Any) -> None:
        params = params or TemporalMedianParams()
        self.params = dataclasses.replace(params, **overrides) if overrides else params
        self._stream = ScanWindowStream(
            self._decide,
            lookback=self.params.number_of_observations - 1,
            lookahead=0,
            needs=("ranges", "codes"),
        )

    def _decide(self, block: ScanBlock) -> np.ndarray:
        p = self.params
        return temporal_median_filter(
            block, number_of_observations=p.number_of_observations, k=p.k, sigma=p.sigma
        )

    def push(self, block: ScanBlock) -> ScanBlock | None:
        return self._stream.push(block)

    def flush(self) -> ScanBlock | None:
        return self._stream.flush()


SPEC = FilterSpec(
    name="temporal-median",
    params=TemporalMedianParams,
    summary="per-beam lower median of the last n scans (ROS LaserArrayFilter): reject beyond k·σ(ρ)",
    latency="none (causal; holds n − 1 scans)",
    run_batch=lambda block, p, mount: temporal_median_filter(
        block, number_of_observations=p.number_of_observations, k=p.k, sigma=p.sigma
    ),
    run_stream=lambda p, mount: TemporalMedianFilter(p),
)
