"""Simulated scenes: read a scene file, and the names of the scene's parts in one place.

A scene is a ground (plane, height field from a formula and/or seeded noise, or a mesh file)
with objects on it (box, step, cylinder, sphere, ramp, wall, hole/ditch, walking pedestrian),
each with a Lambertian reflectivity. The parts live in their own modules:

- `drivers.sim.spec` — the scene file's dataclasses and their validation;
- `drivers.sim.formula` — the safe, bounded formula of a height field and the seeded noise;
- `drivers.sim.mesh` — the ground and object meshes (trimesh);
- `drivers.sim.raycast` — `Scene`, `Hits`: Open3D's `RaycastingScene` and the pedestrians;
- `drivers.sim.truth` — `GroundTruth`: heights, obstacle cells, object records;
- `drivers.sim.layout` — a scene file's seeded random layout (`[random]`).

This module reads the file (`load_scene`, the one function that touches the disk for a scene)
and re-exports the public names, so `from drivers.sim.scene import Scene, load_scene` keeps
working.
"""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path
from typing import Any

from drivers.sim.formula import Formula, HeightField
from drivers.sim.layout import expand_layout
from drivers.sim.raycast import Hits, Scene, Walker
from drivers.sim.spec import (
    GROUND_ID,
    MESH_SUFFIXES,
    NO_SURFACE,
    OBJECT_KINDS,
    BoxSpec,
    CylinderSpec,
    GroundConfig,
    HoleSpec,
    ObjectSpec,
    PedestrianSpec,
    RampSpec,
    SceneConfig,
    SphereSpec,
    StationConfig,
    StepSpec,
    WallSpec,
    parse_objects,
)
from drivers.sim.truth import GroundTruth
from workbench.schema import from_mapping, read_toml

__all__ = [
    "GROUND_ID",
    "MESH_SUFFIXES",
    "NO_SURFACE",
    "OBJECT_KINDS",
    "BoxSpec",
    "CylinderSpec",
    "Formula",
    "GroundConfig",
    "GroundTruth",
    "HeightField",
    "Hits",
    "HoleSpec",
    "ObjectSpec",
    "PedestrianSpec",
    "RampSpec",
    "Scene",
    "SceneConfig",
    "SphereSpec",
    "StationConfig",
    "StepSpec",
    "Walker",
    "WallSpec",
    "load_scene",
    "parse_objects",
    "scene_from_mapping",
]


def load_scene(path: str | Path, *, seed: int | None = None) -> Scene:
    """Read and validate a scene TOML file (format: docs/simulator.md,
    "Scene files"). Errors name the file, the object and the key. `seed` draws the file's
    random layout (`[random]`, `drivers.sim.layout`) with that seed instead of the file's."""
    path = Path(path)
    return scene_from_mapping(read_toml(path), source=str(path), base_dir=path.parent, seed=seed)


def scene_from_mapping(
    data: Mapping[str, Any],
    *,
    source: str = "<scene>",
    base_dir: Path | None = None,
    seed: int | None = None,
) -> Scene:
    """A scene from an already parsed TOML table (tests build scenes this way); its `[random]`
    layout drawn with `seed` (None: the table's own seed)."""
    data = expand_layout(data, source=source, seed=seed)
    config = from_mapping(data, SceneConfig, source=source)
    objects = parse_objects(config.objects, source)
    return Scene(config, objects, source=source, base_dir=base_dir)
