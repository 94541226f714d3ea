"""Moved to `workbench.maps` (`heightmap`: eq. 7, `smoothing`: eq. 11, `tiles`, `history`); this
path re-exports the names it had."""

from workbench.maps.heightmap import (
    Aggregate,
    HeightMap,
    _running_max,
    cell_index,
    quantise,
)
from workbench.maps.history import TickHistory, _stable_order
from workbench.maps.smoothing import SmoothMode, fill_gaps, gaussian_kernel, smooth
from workbench.maps.tiles import TileGrid

__all__ = [
    "Aggregate",
    "HeightMap",
    "SmoothMode",
    "TickHistory",
    "TileGrid",
    "_running_max",
    "_stable_order",
    "cell_index",
    "fill_gaps",
    "gaussian_kernel",
    "quantise",
    "smooth",
]
