"""Open3D radius outlier removal on the world cloud, mapped back to readings.

Open3D's ``remove_radius_outlier(nb_points, radius)`` keeps a point with more than `nb_points`
points (itself included) within `radius`, i.e. at least `nb_points` others. The cloud is the
block (or each chunk of `window` scans with `margin` scans of context). Open3D is imported only
when this runs.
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

__all__ = ["RadiusOutlierFilter", "RorParams", "open3d_ror", "ror_filter"]


@dataclass(frozen=True)
class RorParams:
    """nb_points, radius : Open3D's parameters (no defaults there; the tutorial's 16 and
    0.05 m here). window : scans per cloud, 0 = the whole log or stream. margin : context."""

    nb_points: int = field(default=16, metadata=spec(lo=1, hi=100000))
    radius: float = field(default=0.05, metadata=spec(lo=0.0, hi=100.0, lo_open=True))
    window: int = field(default=0, metadata=spec(lo=0))
    margin: int = field(default=0, metadata=spec(lo=0))


def open3d_ror(points: np.ndarray, *, nb_points: int, radius: float) -> np.ndarray:
    """(m,) bool — Open3D's radius outlier decision on `points` (m, 3), True = kept."""
    return open3d_kept(
        points, "remove_radius_outlier", nb_points=int(nb_points), radius=float(radius)
    )


def _decide(block: ScanBlock, params: RorParams, mount: Mount) -> np.ndarray:
    return decide_on_cloud(
        block, mount, lambda p: open3d_ror(p, nb_points=params.nb_points, radius=params.radius)
    )


def ror_filter(
    block: ScanBlock,
    *,
    mount: Mount,
    nb_points: int = 16,
    radius: float = 0.05,
    window: int = 0,
    margin: int = 0,
) -> np.ndarray:
    """keep : (n_scans, n_beams) bool — Open3D ROR on the block's world points (NaN: not kept).

    Parameters
    ----------
    block : ScanBlock
    mount : Mount — world points by `workbench.geometry.scan_to_world`.
    nb_points : other points needed within `radius` (metres).
    window, margin : scans per cloud (0 = all) and context scans either side.
    """
    params = RorParams(nb_points, radius, window, margin)
    return chunked_batch(
        block, lambda b: _decide(b, params, mount), window=params.window, margin=params.margin
    )


class RadiusOutlierFilter(ChunkedFilter):
    """Streaming ROR (latency window + margin − 1 scans; window 0: decided at `flush()`)."""

    name = "ror"
    params_type = RorParams

    def decide(self, block: ScanBlock) -> np.ndarray:
        return _decide(block, self.params, self.mount)


SPEC = FilterSpec(
    name="ror",
    params=RorParams,
    summary="Open3D radius outlier removal on the world cloud, mapped back to readings",
    latency="window + margin − 1 scans; window 0: the whole stream (decided at flush)",
    run_batch=lambda block, p, mount: ror_filter(block, mount=mount, **dataclasses.asdict(p)),
    run_stream=lambda p, mount: RadiusOutlierFilter(p, mount=mount),
    uses_mount=True,
)
