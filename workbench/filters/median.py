"""3×3 (scan × beam) median outlier filter: the SICK-style spatio-temporal median baseline.

The DAF's own window (PAPER eq. 8) with a median instead of the closest neighbour: a reading is
rejected when it lies more than k·σ(ρ) from the median of the valid readings of its 3×3 window
(itself included). Named ``median`` in the registry.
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

__all__ = ["MedianFilter", "MedianParams", "median3x3", "median_filter"]


@dataclass(frozen=True)
class MedianParams:
    """k : multiple of σ a reading may lie from its window's median (default 3).
    sigma : metres or a `SigmaTable` (default 0.01 m)."""

    k: float = field(default=3.0, metadata=spec(lo=0.0, hi=1000.0, lo_open=True))
    sigma: float | SigmaTable | str = field(default=0.01, metadata=spec(lo=0.0))

    def __post_init__(self) -> None:
        object.__setattr__(self, "sigma", resolve_sigma(self.sigma))


def _window_median(stack: np.ndarray) -> np.ndarray:
    """Median of the finite values along the last axis (mean of the two middle ones for an
    even count); NaN where none is finite."""
    s = np.sort(stack, axis=-1)  # NaN sorts last
    m = np.isfinite(s).sum(axis=-1)
    lo = np.clip((m - 1) // 2, 0, None)[..., None]
    hi = np.clip(m // 2, 0, s.shape[-1] - 1)[..., None]
    med = 0.5 * (np.take_along_axis(s, lo, -1) + np.take_along_axis(s, hi, -1))[..., 0]
    med[m == 0] = np.nan
    return med


def median3x3(ranges: np.ndarray) -> np.ndarray:
    """(n_scans, n_beams) float64 — the median of the valid readings in each 3×3 window
    (scans i−1…i+1 × beams j−1…j+1, outside the image = absent); NaN if none is valid."""
    r = np.asarray(ranges, dtype=np.float64)
    if r.ndim != 2:
        msg = f"ranges must be (n_scans, n_beams), got shape {r.shape}"
        raise InputError(msg)
    n, b = r.shape
    padded = np.full((n + 2, b + 2), np.nan)
    padded[1:-1, 1:-1] = r
    stack = np.stack([padded[di : di + n, dj : dj + b] for di in range(3) for dj in range(3)], -1)
    return _window_median(stack)


def median_filter(
    block: ScanBlock | np.ndarray, *, k: float = 3.0, sigma: float | SigmaTable = 0.01
) -> np.ndarray:
    """keep : (n_scans, n_beams) bool — True where |ρ − median3x3(ρ)| ≤ k·σ(ρ), a tie kept.

    Parameters
    ----------
    block : ScanBlock or (n_scans, n_beams) float — metres; NaN where no echo (never kept).
        A block with ``codes`` and ``meta["units"]`` is decided on its integer codes
        (`workbench.filters.exact`).
    k : float — multiple of σ.
    sigma : metres or a `SigmaTable`.
    """
    r = block.ranges if isinstance(block, ScanBlock) else np.asarray(block, dtype=np.float64)
    sigma = resolve_sigma(sigma)
    image, scale = decision_ranges(block if isinstance(block, ScanBlock) else r)
    med = median3x3(image)
    return scale.le(np.abs(image - med), scale.length(k * sigma_at(r, sigma)))


class MedianFilter:
    """Streaming `median_filter`: one scan of delay (the window reaches scan i + 1)."""

    name = "median"
    latency_scans = 1

    def __init__(self, params: MedianParams | None = None, **overrides: Any) -> None:
        params = params or MedianParams()
        self.params = dataclasses.replace(params, **overrides) if overrides else params
        self._stream = ScanWindowStream(
            self._decide, lookback=1, lookahead=1, needs=("ranges", "codes")
        )

    def _decide(self, block: ScanBlock) -> np.ndarray:
        return median_filter(block, k=self.params.k, sigma=self.params.sigma)

    def push(self, block: ScanBlock) -> ScanBlock | None:
        return self._stream.push(block)

    def flush(self) -> ScanBlock | None:
        return self._stream.flush()


SPEC = FilterSpec(
    name="median",
    params=MedianParams,
    summary="3×3 (scan × beam) median: reject readings beyond k·σ(ρ) of the window median",
    latency="1 scan",
    run_batch=lambda block, p, mount: median_filter(block, k=p.k, sigma=p.sigma),
    run_stream=lambda p, mount: MedianFilter(p),
)
