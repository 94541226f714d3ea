"""Moved to `workbench.maps` (`gradient`: eq. 12, `memory`: eq. 13, `segmentation`, `analysis`);
this path re-exports the names it had."""

from workbench.maps.analysis import analyse
from workbench.maps.gradient import TerrainMode, gradient, gradient_at, is_obstacle
from workbench.maps.memory import ObstacleMemory
from workbench.maps.segmentation import segment_obstacles

__all__ = [
    "ObstacleMemory",
    "TerrainMode",
    "analyse",
    "gradient",
    "gradient_at",
    "is_obstacle",
    "segment_obstacles",
]
