"""`workbench.maps` is the way in: every name of its `__all__` is the object of the module it
lives in, imported on first use, so the package and its light modules stay light."""

from __future__ import annotations

import importlib
import subprocess
import sys
from pathlib import Path

import pytest

import workbench.maps as maps


def test_every_name_of_the_face_is_its_modules_object() -> None:
    assert sorted(maps.__all__) == sorted(maps._HOME)
    for name in maps.__all__:
        home = importlib.import_module(f"workbench.maps.{maps._HOME[name]}")
        assert getattr(maps, name) is getattr(home, name), name
        assert name in getattr(home, "__all__", [name]), name  # public where it lives
        assert name in dir(maps)


def test_the_one_call_forms_are_on_the_face() -> None:
    from workbench.maps import MapConfig, MapPipeline, build_map, map_from_cloud

    pipeline = importlib.import_module("workbench.maps.pipeline")
    assert MapPipeline is pipeline.MapPipeline and build_map is pipeline.build_map
    assert map_from_cloud is pipeline.map_from_cloud
    assert MapConfig().grid.cell == 0.03


def test_an_unknown_name_is_an_attribute_error() -> None:
    with pytest.raises(AttributeError, match=r"'workbench\.maps' has no attribute 'TickMapper'"):
        _ = maps.TickMapper  # the compiled path's engine is not a way in


def test_importing_a_light_module_imports_no_pipeline_and_no_numba() -> None:
    code = (
        "import sys, workbench.maps.layers; "
        "print(sorted(m for m in sys.modules if m.startswith(('workbench.maps', 'numba', 'scipy'))))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    assert out.strip() == "['workbench.maps', 'workbench.maps.layers']"


def test_every_module_of_the_maps_is_at_most_700_lines() -> None:
    root = Path(maps.__file__).parent
    long = {
        p.relative_to(root).as_posix(): n
        for p in root.rglob("*.py")
        if (n := len(p.read_text().splitlines())) > 700
    }
    assert long == {}
