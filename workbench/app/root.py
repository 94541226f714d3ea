"""The maps' composition root: `build_map` of a URL or a log file (it opens the source).

`workbench.maps.build_map` maps ScanBlocks (it opens nothing); this module adds what only the
root may do: open a source by URL through `drivers.url.open_source` (``npz://``, ``sim://``,
``replay://``, ``lms://`` …, or a bare ``.npz``/``.mcap`` path), then map its blocks with it.
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

from drivers.robot_config import RobotConfig
from drivers.url import open_source
from workbench.geometry import Mount
from workbench.maps import MapConfig, MapLayers, UpdateInfo
from workbench.maps import build_map as map_blocks
from workbench.scan import ScanBlock

__all__ = ["build_map"]


def build_map(
    source: str | Path,
    *,
    mount: Mount | RobotConfig | None = None,
    filters: Any = None,
    config: MapConfig | None = None,
    progress: Callable[[ScanBlock, UpdateInfo], None] | None = None,
) -> MapLayers:
    """The map of a whole source, a URL for `drivers.url.open_source` or a log file's path: the
    same result as pushing its scans one by one (ScanBlocks: `workbench.maps.build_map`).

    `filters` defaults to the chain `workbench map` uses (see `MapPipeline`), so the same log
    gives the same map here and on the command line. `progress(block, info)` is called after
    every pushed block.
    """
    if not isinstance(source, str | Path):
        raise TypeError(
            f"workbench.app.root.build_map opens a URL or a log file, not a "
            f"{type(source).__name__}: map ScanBlocks with workbench.maps.build_map"
        )
    with open_source(str(source)) as blocks:
        return map_blocks(blocks, mount=mount, filters=filters, config=config, progress=progress)
