"""The maps moved into `workbench.maps`; the old import paths keep every name they had."""

from __future__ import annotations

import importlib

import pytest

#: the public names of the old modules (main before the move), and the private ones tests used
OLD = {
    "workbench.heightmap": [
        "Aggregate",
        "HeightMap",
        "SmoothMode",
        "TickHistory",
        "TileGrid",
        "cell_index",
        "fill_gaps",
        "gaussian_kernel",
        "quantise",
        "smooth",
        "_running_max",
        "_stable_order",
    ],
    "workbench.terrain": [
        "ObstacleMemory",
        "TerrainMode",
        "analyse",
        "gradient",
        "gradient_at",
        "is_obstacle",
        "segment_obstacles",
    ],
    "workbench.pipeline": [
        "GridConfig",
        "MapConfig",
        "MapPipeline",
        "ObstacleConfig",
        "SmoothingConfig",
        "TerrainConfig",
        "UpdateInfo",
        "deskewed_points",
        "load_map_config",
        "map_from_cloud",
        "MAP_CONFIG_DIR",
        "_pose_apply",
    ],
    "workbench.maplayers": ["LAYER_DTYPES", "MapLayers", "MapLayersError"],
}

NEW = [
    "analysis",
    "config",
    "deskew",
    "gradient",
    "heightmap",
    "history",
    "layers",
    "memory",
    "pipeline",
    "segmentation",
    "smoothing",
    "tiles",
]


@pytest.mark.parametrize("old", sorted(OLD))
def test_old_paths_re_export_the_objects_of_workbench_maps(old):
    module = importlib.import_module(old)
    homes = [importlib.import_module(f"workbench.maps.{name}") for name in NEW]
    for name in OLD[old]:
        obj = getattr(module, name)
        found = [home.__name__ for home in homes if getattr(home, name, None) is obj]
        assert found, f"{old}.{name} is not the object of any workbench.maps module"
    assert set(OLD[old]) <= set(module.__all__)


def test_each_maps_module_defines_what_it_exports():
    for name in NEW:
        module = importlib.import_module(f"workbench.maps.{name}")
        for public in getattr(module, "__all__", []):
            obj = getattr(module, public)
            home = getattr(obj, "__module__", module.__name__)
            if callable(obj) and home.startswith("workbench."):
                assert home == module.__name__ or name == "pipeline", (module.__name__, public)
