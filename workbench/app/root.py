"""The maps' composition root: `build_map` of a URL (it opens the source).

`workbench.maps.pipeline` is the wiring (ScanBlocks in, layers out; it opens nothing); this module
adds what only the root may do: open a source by URL through `drivers.url.open_source`
(``npz://``, ``sim://``, ``replay://``, ``lms://`` …, or a bare ``.npz``/``.mcap`` path).
"""

from __future__ import annotations

from collections.abc import Callable, Iterable
from pathlib import Path
from typing import Any

from drivers.robot_config import RobotConfig
from drivers.url import open_source
from workbench.geometry import Mount
from workbench.maps import pipeline as _maps
from workbench.maps.config import MapConfig
from workbench.maps.layers import MapLayers
from workbench.maps.pipeline import UpdateInfo
from workbench.scan import ScanBlock

__all__ = ["build_map"]


def build_map(
    source: str | Path | ScanBlock | Iterable[ScanBlock],
    *,
    mount: Mount | RobotConfig | None = None,
    filters: Any = None,
    config: MapConfig | None = None,
    progress: Callable[[ScanBlock, UpdateInfo], None] | None = None,
) -> MapLayers:
    """The map of a whole source: a URL for `drivers.url.open_source`, a ScanBlock, or an
    iterable of ScanBlocks. The same result as pushing the scans one by one.

    `filters` defaults to the chain `workbench map` uses (see `MapPipeline`), so the same log
    gives the same map here and on the command line. `progress(block, info)` is called after
    every pushed block.
    """
    kwargs: dict[str, Any] = {
        "mount": mount,
        "filters": filters,
        "config": config,
        "progress": progress,
    }
    if isinstance(source, str | Path):
        with open_source(str(source)) as blocks:
            return _maps.build_map(blocks, **kwargs)
    return _maps.build_map(source, **kwargs)
