"""Moved to `workbench.maps.pipeline` (the wiring; configs in `workbench.maps.config`, the deskew in
`workbench.maps.deskew`); this path re-exports the names it had."""

from workbench.maps.config import (
    MAP_CONFIG_DIR,
    GridConfig,
    MapConfig,
    ObstacleConfig,
    SmoothingConfig,
    TerrainConfig,
    load_map_config,
)
from workbench.maps.deskew import _pose_apply, deskewed_points
from workbench.maps.pipeline import MapPipeline, UpdateInfo, build_map, map_from_cloud

__all__ = [
    "MAP_CONFIG_DIR",
    "GridConfig",
    "MapConfig",
    "MapPipeline",
    "ObstacleConfig",
    "SmoothingConfig",
    "TerrainConfig",
    "UpdateInfo",
    "_pose_apply",
    "build_map",
    "deskewed_points",
    "load_map_config",
    "map_from_cloud",
]
