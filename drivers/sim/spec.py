"""Scene specs: the TOML-free dataclasses of a scene file and their validation.

A scene is a ground (`GroundConfig`: plane, height field, or a mesh file) with objects on it
(`BoxSpec`, `StepSpec`, `CylinderSpec`, `SphereSpec`, `RampSpec`, `WallSpec`, `HoleSpec`,
`PedestrianSpec`), each with a Lambertian reflectivity; `SceneConfig` is the file's top level.
Every check raises `ConfigValueError` (the key) or `ConfigError` (the file, the object and the
key). Reading the file is `drivers.sim.scene.load_scene`'s one job.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import PurePath
from typing import Any, Literal

import numpy as np

from drivers.sim.formula import Formula
from workbench.schema import ConfigError, ConfigValueError, from_mapping, spec

__all__ = [
    "GROUND_ID",
    "MESH_SUFFIXES",
    "NO_SURFACE",
    "OBJECT_KINDS",
    "BoxSpec",
    "CylinderSpec",
    "GroundConfig",
    "HoleSpec",
    "ObjectSpec",
    "PedestrianSpec",
    "RampSpec",
    "SceneConfig",
    "SphereSpec",
    "StationConfig",
    "StepSpec",
    "WallSpec",
    "object_label",
    "parse_objects",
    "rect_corners",
    "validate_layout",
]

#: object id of the ground in hits and ground truth; -1 is "no surface"
GROUND_ID = 0
NO_SURFACE = -1
#: the mesh files a scene may name for its ground (what trimesh reads as a mesh)
MESH_SUFFIXES = (".ply", ".obj", ".stl", ".glb", ".gltf", ".off")


# -- configuration -----------------------------------------------------------------------------


#: the largest |coordinate| of a ground's extent (metres): a scene is a site, not a country
EXTENT_LIMIT_M = 10_000.0
#: the most cells a ground's noise or height grid may have (float64: 128 MB, and a filtered copy)
GRID_CELL_LIMIT = 16_000_000


def _positive_components(name: str, values: tuple[float, ...]) -> None:
    if any(v <= 0 for v in values):
        raise ConfigValueError(
            name, f"out of range: got {list(values)!r}, every component must be > 0"
        )


@dataclass(frozen=True)
class GroundConfig:
    """The ground: `kind = "plane" | "heightfield" | "mesh"` (metres)."""

    kind: Literal["plane", "heightfield", "mesh"] = "plane"
    extent: tuple[float, float, float, float] = (-20.0, 20.0, -20.0, 20.0)
    height: float = field(default=0.0, metadata=spec(lo=-100.0, hi=100.0))
    reflectivity: float = field(default=0.25, metadata=spec(lo=0.0, hi=1.0, lo_open=True))
    formula: str = ""
    noise_amplitude_m: float = field(default=0.0, metadata=spec(lo=0.0, hi=10.0))
    noise_scale_m: float = field(default=1.0, metadata=spec(lo=0.0, hi=100.0, lo_open=True))
    noise_seed: int = field(default=0, metadata=spec(lo=0))
    cell_m: float = field(default=0.10, metadata=spec(lo=0.005, hi=5.0))
    mesh: str = ""

    def __post_init__(self) -> None:
        x0, x1, y0, y1 = self.extent
        if not all(math.isfinite(v) and abs(v) <= EXTENT_LIMIT_M for v in self.extent):
            raise ConfigValueError(
                "extent",
                f"every component must be a finite number within ±{EXTENT_LIMIT_M:g} m, "
                f"got {list(self.extent)!r}",
            )
        if not (x0 < x1 and y0 < y1):
            raise ConfigValueError(
                "extent",
                f"must be [x_min, x_max, y_min, y_max] with min < max, got {list(self.extent)!r}",
            )
        if self.noise_amplitude_m > 0:  # the noise grid: a quarter of noise_scale_m a cell
            step, pad = self.noise_scale_m / 4.0, 4 * self.noise_scale_m
            cells = ((x1 - x0 + 2 * pad) / step + 1) * ((y1 - y0 + 2 * pad) / step + 1)
            if cells > GRID_CELL_LIMIT:
                least = 4.4 * math.sqrt((x1 - x0) * (y1 - y0) / GRID_CELL_LIMIT)
                raise ConfigValueError(
                    "noise_scale_m",
                    f"{self.noise_scale_m:g} m over the extent {list(self.extent)!r} makes a "
                    f"noise grid of {cells:.3g} cells, more than the limit of {GRID_CELL_LIMIT:.3g} "
                    f"(use noise_scale_m >= {least:.3g} m or a smaller extent)",
                )
        if self.kind == "heightfield":
            cells = ((x1 - x0) / self.cell_m + 1) * ((y1 - y0) / self.cell_m + 1)
            if cells > GRID_CELL_LIMIT:
                raise ConfigValueError(
                    "cell_m",
                    f"{self.cell_m:g} m over the extent {list(self.extent)!r} makes a height "
                    f"grid of {cells:.3g} cells, more than the limit of {GRID_CELL_LIMIT:.3g}",
                )
        if self.kind == "heightfield" and not self.formula and self.noise_amplitude_m == 0:
            raise ConfigValueError(
                "formula", "a heightfield ground needs a formula or noise_amplitude_m > 0"
            )
        if self.kind == "mesh" and not self.mesh:
            raise ConfigValueError(
                "mesh", "a mesh ground needs mesh = 'file' (relative to the scene)"
            )
        if self.kind != "mesh" and self.mesh:
            raise ConfigValueError("mesh", f"only used with kind = 'mesh' (kind is {self.kind!r})")
        if self.mesh and PurePath(self.mesh).suffix.lower() not in MESH_SUFFIXES:
            raise ConfigValueError(
                "mesh",
                f"{self.mesh!r} is not a mesh file: the suffix must be one of "
                f"{', '.join(MESH_SUFFIXES)}",
            )
        if self.formula:
            # raises ConfigValueError on a bad expression, or one that is not finite over the
            # extent (1/0, an overflowing power)
            Formula(self.formula).check(self.extent)


@dataclass(frozen=True)
class StationConfig:
    """Where the robot stands for a survey (metres, degrees)."""

    x: float = 0.0
    y: float = 0.0
    heading_deg: float = field(default=0.0, metadata=spec(lo=-360.0, hi=360.0))


@dataclass(frozen=True, kw_only=True)
class _ObjectSpec:
    name: str = ""
    reflectivity: float = field(default=0.5, metadata=spec(lo=0.0, hi=1.0, lo_open=True))
    #: counts as an obstacle in the ground truth (above `obstacle_min_height_m`)
    obstacle: bool = True


@dataclass(frozen=True, kw_only=True)
class BoxSpec(_ObjectSpec):
    """A box standing on the ground: `size = [length (x), width (y), height]` before `yaw_deg`."""

    kind: Literal["box"] = "box"
    center: tuple[float, float]
    size: tuple[float, float, float]
    yaw_deg: float = 0.0
    z: float = field(default=0.0, metadata=spec(lo=-10.0, hi=10.0, doc="base above the ground"))

    def __post_init__(self) -> None:
        _positive_components("size", self.size)


@dataclass(frozen=True, kw_only=True)
class StepSpec(BoxSpec):
    """A step (kerb, platform): a box, usually wide and low."""

    kind: Literal["step"] = "step"  # type: ignore[assignment]


@dataclass(frozen=True, kw_only=True)
class CylinderSpec(_ObjectSpec):
    """A vertical cylinder (post, pillar, barrel) standing on the ground."""

    kind: Literal["cylinder"] = "cylinder"
    center: tuple[float, float]
    radius: float = field(metadata=spec(lo=0.0, hi=100.0, lo_open=True))
    height: float = field(metadata=spec(lo=0.0, hi=100.0, lo_open=True))
    z: float = field(default=0.0, metadata=spec(lo=-10.0, hi=10.0))


@dataclass(frozen=True, kw_only=True)
class SphereSpec(_ObjectSpec):
    """A sphere resting on the ground (`z` < 0 buries it: a rock)."""

    kind: Literal["sphere"] = "sphere"
    center: tuple[float, float]
    radius: float = field(metadata=spec(lo=0.0, hi=100.0, lo_open=True))
    z: float = field(default=0.0, metadata=spec(lo=-100.0, hi=100.0))


@dataclass(frozen=True, kw_only=True)
class RampSpec(_ObjectSpec):
    """A wedge rising along its local +x from 0 to `size[2]` over `size[0]`; vertical far face."""

    kind: Literal["ramp"] = "ramp"
    center: tuple[float, float]
    size: tuple[float, float, float]
    yaw_deg: float = 0.0
    obstacle: bool = False

    def __post_init__(self) -> None:
        _positive_components("size", self.size)


@dataclass(frozen=True, kw_only=True)
class WallSpec(_ObjectSpec):
    """A straight wall from `start` to `end` (its centre line), `height` high."""

    kind: Literal["wall"] = "wall"
    start: tuple[float, float]
    end: tuple[float, float]
    height: float = field(metadata=spec(lo=0.0, hi=100.0, lo_open=True))
    thickness: float = field(default=0.15, metadata=spec(lo=0.0, hi=10.0, lo_open=True))

    def __post_init__(self) -> None:
        if math.dist(self.start, self.end) <= 0:
            raise ConfigValueError("end", f"must differ from start, got {list(self.end)!r}")


@dataclass(frozen=True, kw_only=True)
class HoleSpec(_ObjectSpec):
    """A rectangular pit cut into the ground: `size = [length, width, depth]` (depth measured
    from the ground at its centre). `kind = "ditch"` is the same thing, long and narrow."""

    kind: Literal["hole", "ditch"] = "hole"
    center: tuple[float, float]
    size: tuple[float, float, float]
    yaw_deg: float = 0.0

    def __post_init__(self) -> None:
        _positive_components("size", self.size)


@dataclass(frozen=True, kw_only=True)
class PedestrianSpec(_ObjectSpec):
    """A person: a vertical cylinder walking `waypoints` at `speed_m_s` (≤ 1 m/s)."""

    kind: Literal["pedestrian"] = "pedestrian"
    waypoints: tuple[tuple[float, float], ...]
    speed_m_s: float = field(default=0.8, metadata=spec(lo=0.0, hi=1.0, lo_open=True))
    radius: float = field(default=0.25, metadata=spec(lo=0.0, hi=2.0, lo_open=True))
    height: float = field(default=1.75, metadata=spec(lo=0.0, hi=3.0, lo_open=True))
    mode: Literal["pingpong", "loop", "once"] = "pingpong"
    start_s: float = field(default=0.0, metadata=spec(lo=0.0))
    reflectivity: float = field(default=0.35, metadata=spec(lo=0.0, hi=1.0, lo_open=True))

    def __post_init__(self) -> None:
        if len(self.waypoints) < 2:
            raise ConfigValueError(
                "waypoints", f"needs at least 2 points, got {len(self.waypoints)}"
            )
        legs = [math.dist(a, b) for a, b in zip(self.waypoints, self.waypoints[1:], strict=False)]
        if min(legs) <= 0:
            raise ConfigValueError("waypoints", "consecutive waypoints must differ")


ObjectSpec = (
    BoxSpec | StepSpec | CylinderSpec | SphereSpec | RampSpec | WallSpec | HoleSpec | PedestrianSpec
)

OBJECT_KINDS: dict[str, type] = {
    "box": BoxSpec,
    "step": StepSpec,
    "cylinder": CylinderSpec,
    "sphere": SphereSpec,
    "ramp": RampSpec,
    "wall": WallSpec,
    "hole": HoleSpec,
    "ditch": HoleSpec,
    "pedestrian": PedestrianSpec,
}


@dataclass(frozen=True)
class SceneConfig:
    """A scene file's top level (objects are validated one by one, see `load_scene`)."""

    name: str
    description: str = ""
    ground: GroundConfig = GroundConfig()
    station: StationConfig = StationConfig()
    #: overrides of the beam model (drivers.sim.rays.BeamModel), validated by it
    lidar: dict = field(default_factory=dict)
    #: ground truth: an object cell is an obstacle when it stands this much above the ground
    obstacle_min_height_m: float = field(default=0.04, metadata=spec(lo=0.0, hi=10.0))
    objects: tuple[dict, ...] = ()


def object_label(index: int, table: Mapping[str, Any]) -> str:
    kind = table.get("kind")
    name = table.get("name")
    what = kind if isinstance(kind, str) else "?"
    return (
        f"objects[{index}] ({what} {name!r})"
        if isinstance(name, str) and name
        else f"objects[{index}] ({what})"
    )


def parse_objects(tables: tuple[Mapping[str, Any], ...], source: str) -> tuple[ObjectSpec, ...]:
    """Validate each `[[objects]]` table: errors read `file: objects[2] (box 'crate'): key: ...`."""
    out = []
    for i, table in enumerate(tables):
        where = f"{source}: {object_label(i, table)}"
        kind = table.get("kind")
        if not isinstance(kind, str) or kind not in OBJECT_KINDS:
            known = ", ".join(repr(k) for k in OBJECT_KINDS)
            got = "missing" if kind is None else f"got {kind!r} ({type(kind).__name__})"
            raise ConfigError(where, "kind", f"expected one of {known}, {got}")
        out.append(from_mapping(table, OBJECT_KINDS[kind], source=where))
    return tuple(out)


# -- the layout --------------------------------------------------------------------------------


def _rot2(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


def rect_corners(
    center: tuple[float, float], length: float, width: float, yaw: float
) -> np.ndarray:
    """(4, 2) corners of a `length` × `width` rectangle turned by `yaw` (rad), counter-clockwise."""
    local = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * [length / 2, width / 2]
    return local @ _rot2(yaw).T + np.asarray(center)


def validate_layout(config: SceneConfig, objects: tuple[ObjectSpec, ...], source: str) -> None:
    """Rules across the ground and the objects: a hole needs a plane or height-field ground and
    must lie inside the ground's extent. Errors name the file, the object and the key."""
    x0, x1, y0, y1 = config.ground.extent
    for i, o in enumerate(objects):
        where = (
            f"{source}: objects[{i}] ({o.kind} {o.name!r})"
            if o.name
            else f"{source}: objects[{i}] ({o.kind})"
        )
        if isinstance(o, HoleSpec):
            if config.ground.kind == "mesh":
                raise ConfigError(
                    where, "kind", "holes need a plane or heightfield ground, not a mesh"
                )
            c = rect_corners(o.center, o.size[0], o.size[1], math.radians(o.yaw_deg))
            if (
                c[:, 0].min() <= x0
                or c[:, 0].max() >= x1
                or c[:, 1].min() <= y0
                or c[:, 1].max() >= y1
            ):
                raise ConfigError(
                    where,
                    "center",
                    f"the hole must lie inside the ground extent {list(config.ground.extent)!r}",
                )
