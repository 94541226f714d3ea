"""The null filter: keeps every reading that has a range. The baseline of every comparison."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.filters._registry import FilterSpec
from workbench.filters._stream import ScanWindowStream
from workbench.scan import ScanBlock

__all__ = ["NoFilter", "NoneParams", "keep_valid"]


@dataclass(frozen=True)
class NoneParams:
    """No parameters."""


def keep_valid(block: ScanBlock | np.ndarray) -> np.ndarray:
    """keep : (n_scans, n_beams) bool — True where the range is finite (NaN = no echo)."""
    ranges = block.ranges if isinstance(block, ScanBlock) else np.asarray(block)
    return np.isfinite(ranges)


class NoFilter:
    """Streaming form of `keep_valid`: no delay."""

    name = "none"
    latency_scans = 0
    #: `push` returns the pushed blocks themselves with `keep` (see `FilterChain`)
    emits_input_scans = True

    def __init__(self, params: NoneParams | None = None) -> None:
        self.params = params or NoneParams()
        self._stream = ScanWindowStream(keep_valid, lookback=0, lookahead=0, needs=("ranges",))

    def push(self, block: ScanBlock) -> ScanBlock | None:
        return self._stream.push(block)

    def flush(self) -> ScanBlock | None:
        return self._stream.flush()


SPEC = FilterSpec(
    name="none",
    params=NoneParams,
    summary="keep every reading with a range (no filtering)",
    latency="none",
    run_batch=lambda block, p, mount: keep_valid(block),
    run_stream=lambda p, mount: NoFilter(p),
)
