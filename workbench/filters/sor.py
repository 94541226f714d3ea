"""Open3D statistical outlier removal on the world cloud, mapped back to readings.

Open3D's ``remove_statistical_outlier(nb_neighbors, std_ratio)``: each point's mean distance to
its `nb_neighbors` nearest points (itself included, at distance 0) is compared with the mean +
`std_ratio` · std of those means over the whole cloud. The cloud is the block (or each chunk of
`window` scans seen with `margin` scans of context). Open3D is imported only when this runs.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from workbench.filters._cloud import decide_on_cloud, open3d_kept
from workbench.filters._registry import FilterSpec
from workbench.filters._stream import ChunkedFilter, chunked_batch
from workbench.geometry import Mount
from workbench.scan import ScanBlock
from workbench.schema import spec

__all__ = ["SorParams", "StatisticalOutlierFilter", "open3d_sor", "sor_filter"]


@dataclass(frozen=True)
class SorParams:
    """nb_neighbors, std_ratio : Open3D's parameters (no defaults there; the tutorial's 20 and
    2.0 here). window : scans per cloud, 0 = the whole log or stream (decided at its end).
    margin : scans of context either side of each window."""

    nb_neighbors: int = field(default=20, metadata=spec(lo=1, hi=10000))
    std_ratio: float = field(default=2.0, metadata=spec(lo=0.0, hi=1000.0))
    window: int = field(default=0, metadata=spec(lo=0))
    margin: int = field(default=0, metadata=spec(lo=0))


def open3d_sor(points: np.ndarray, *, nb_neighbors: int, std_ratio: float) -> np.ndarray:
    """(m,) bool — Open3D's statistical outlier decision on `points` (m, 3), True = kept."""
    return open3d_kept(
        points, "remove_statistical_outlier", nb_neighbors=int(nb_neighbors), std_ratio=std_ratio
    )


def _decide(block: ScanBlock, params: SorParams, mount: Mount) -> np.ndarray:
    return decide_on_cloud(
        block,
        mount,
        lambda p: open3d_sor(p, nb_neighbors=params.nb_neighbors, std_ratio=params.std_ratio),
    )


def sor_filter(
    block: ScanBlock,
    *,
    mount: Mount,
    nb_neighbors: int = 20,
    std_ratio: float = 2.0,
    window: int = 0,
    margin: int = 0,
) -> np.ndarray:
    """keep : (n_scans, n_beams) bool — Open3D SOR on the block's world points (NaN: not kept).

    Parameters
    ----------
    block : ScanBlock
    mount : Mount — the scanner's mount (world points by `workbench.geometry.scan_to_world`).
    nb_neighbors, std_ratio : Open3D's parameters.
    window, margin : scans per cloud (0 = all) and context scans either side.
    """
    params = SorParams(nb_neighbors, std_ratio, window, margin)
    return chunked_batch(
        block, lambda b: _decide(b, params, mount), window=params.window, margin=params.margin
    )


class StatisticalOutlierFilter(ChunkedFilter):
    """Streaming SOR: each window of scans is decided once `margin` later scans are in
    (latency window + margin − 1 scans); window 0 decides the whole stream at `flush()`."""

    name = "sor"
    params_type = SorParams

    def decide(self, block: ScanBlock) -> np.ndarray:
        return _decide(block, self.params, self.mount)


SPEC = FilterSpec(
    name="sor",
    params=SorParams,
    summary="Open3D statistical outlier removal on the world cloud, mapped back to readings",
    latency="window + margin − 1 scans; window 0: the whole stream (decided at flush)",
    run_batch=lambda block, p, mount: sor_filter(block, mount=mount, **dataclasses.asdict(p)),
    run_stream=lambda p, mount: StatisticalOutlierFilter(p, mount=mount),
    uses_mount=True,
)
