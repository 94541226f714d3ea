"""Simulated scenes: ground and objects from TOML, ray cast with Open3D, and their ground truth.

A scene is a ground (plane, height field from a formula and/or seeded noise, or a mesh file)
with objects on it (box, step, cylinder, sphere, ramp, wall, hole/ditch, walking pedestrian),
each with a Lambertian reflectivity. Static geometry is built with trimesh into an Open3D
`RaycastingScene`; pedestrians move, so they are intersected analytically at each ray's own
time. Ground truth: the true height field on any grid, positive and negative obstacle cells and
object ids (the targets of the height map of eq. 7 and the obstacle map of eq. 12–13).
"""

from __future__ import annotations

import ast
import dataclasses
import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, NamedTuple

import numpy as np

from workbench.config import ConfigError, ConfigValueError, from_mapping, read_toml, spec

__all__ = [
    "OBJECT_KINDS",
    "BoxSpec",
    "CylinderSpec",
    "GroundConfig",
    "GroundTruth",
    "Hits",
    "HoleSpec",
    "PedestrianSpec",
    "RampSpec",
    "Scene",
    "SceneConfig",
    "SphereSpec",
    "StationConfig",
    "StepSpec",
    "WallSpec",
    "load_scene",
]

#: object id of the ground in hits and ground truth; -1 is "no surface"
GROUND_ID = 0
NO_SURFACE = -1


# -- configuration -----------------------------------------------------------------------------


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
        if not (x0 < x1 and y0 < y1):
            raise ConfigValueError(
                "extent",
                f"must be [x_min, x_max, y_min, y_max] with min < max, got {list(self.extent)!r}",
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
        if self.formula:
            _Formula(self.formula)  # raises ConfigValueError on a bad expression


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
    #: overrides of the beam model (drivers.sim.lidar.BeamModel), validated by it
    lidar: dict = field(default_factory=dict)
    #: ground truth: an object cell is an obstacle when it stands this much above the ground
    obstacle_min_height_m: float = field(default=0.04, metadata=spec(lo=0.0, hi=10.0))
    objects: tuple[dict, ...] = ()


def _object_label(index: int, table: Mapping[str, Any]) -> str:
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
        where = f"{source}: {_object_label(i, table)}"
        kind = table.get("kind")
        if not isinstance(kind, str) or kind not in OBJECT_KINDS:
            known = ", ".join(repr(k) for k in OBJECT_KINDS)
            got = "missing" if kind is None else f"got {kind!r} ({type(kind).__name__})"
            raise ConfigError(where, "kind", f"expected one of {known}, {got}")
        out.append(from_mapping(table, OBJECT_KINDS[kind], source=where))
    return tuple(out)


# -- a safe formula for height fields ----------------------------------------------------------

_FUNCS = {
    name: getattr(np, name)
    for name in (
        "sin", "cos", "tan", "arctan", "arctan2", "exp", "log", "sqrt", "abs", "tanh",
        "hypot", "minimum", "maximum", "where", "clip", "floor", "round",
    )
}  # fmt: skip
_CONSTS = {"pi": math.pi, "e": math.e}
_NODES = (
    ast.Expression, ast.BinOp, ast.UnaryOp, ast.Call, ast.Name, ast.Load, ast.Constant,
    ast.Compare, ast.Add, ast.Sub, ast.Mult, ast.Div, ast.Pow, ast.Mod, ast.USub, ast.UAdd,
    ast.Lt, ast.Gt, ast.LtE, ast.GtE, ast.FloorDiv,
)  # fmt: skip


class _Formula:
    """`z(x, y)` from a numpy expression such as `0.05*sin(x) + 0.02*cos(2*y)` (metres)."""

    def __init__(self, text: str) -> None:
        try:
            tree = ast.parse(text, mode="eval")
        except SyntaxError as err:
            raise ConfigValueError("formula", f"not an expression: {text!r} ({err.msg})") from err
        for node in ast.walk(tree):
            if not isinstance(node, _NODES):
                raise ConfigValueError(
                    "formula", f"{type(node).__name__} is not allowed in {text!r}"
                )
            if isinstance(node, ast.Name) and node.id not in {"x", "y", *_FUNCS, *_CONSTS}:
                allowed = ", ".join(["x", "y", *_CONSTS, *_FUNCS])
                raise ConfigValueError(
                    "formula", f"unknown name {node.id!r} in {text!r} (allowed: {allowed})"
                )
            if isinstance(node, ast.Constant) and not isinstance(node.value, int | float):
                raise ConfigValueError("formula", f"only numbers are allowed, got {node.value!r}")
        self.text = text
        self._code = compile(tree, "<formula>", "eval")

    def __call__(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        env = {"__builtins__": {}, "x": x, "y": y, **_FUNCS, **_CONSTS}
        z = eval(self._code, env)
        return np.broadcast_to(np.asarray(z, dtype=np.float64), np.broadcast(x, y).shape)


# -- results -----------------------------------------------------------------------------------


class Hits(NamedTuple):
    """Where rays meet the scene.

    t : (n,) float64 — distance along the (unit) ray in metres; inf where nothing is hit.
    object_id : (n,) int32 — 0 the ground, k ≥ 1 objects[k-1], -1 nothing.
    cos_incidence : (n,) float64 — |cos| of the angle between ray and surface normal (0 on a miss).
    reflectivity : (n,) float64 — the surface's reflectivity (0 on a miss).
    """

    t: np.ndarray
    object_id: np.ndarray
    cos_incidence: np.ndarray
    reflectivity: np.ndarray


class GroundTruth(NamedTuple):
    """The true scene on a grid (axis 0 = world x, axis 1 = world y, like `MapLayers`).

    heights : (n_x, n_y) float64 — metres, the top surface at each cell centre; NaN outside.
    obstacle : (n_x, n_y) int8 — +1 positive obstacle, -1 negative (hole deeper than the
        threshold), 0 free.
    object_ids : (n_x, n_y) int32 — 0 ground, k ≥ 1 objects[k-1], -1 no surface.
    """

    heights: np.ndarray
    obstacle: np.ndarray
    object_ids: np.ndarray

    @property
    def mask(self) -> np.ndarray:
        """(n_x, n_y) bool — any obstacle, positive or negative."""
        return self.obstacle != 0


# -- geometry helpers --------------------------------------------------------------------------


def _rot2(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s], [s, c]])


def _transform(x: float, y: float, z: float, yaw: float = 0.0) -> np.ndarray:
    m = np.eye(4)
    m[:2, :2] = _rot2(yaw)
    m[:3, 3] = (x, y, z)
    return m


def _rect_corners(
    center: tuple[float, float], length: float, width: float, yaw: float
) -> np.ndarray:
    local = np.array([[-1, -1], [1, -1], [1, 1], [-1, 1]]) * [length / 2, width / 2]
    return local @ _rot2(yaw).T + np.asarray(center)


def _inside_rect(
    xy: np.ndarray,
    center: tuple[float, float],
    length: float,
    width: float,
    yaw: float,
    grow: float = 0.0,
) -> np.ndarray:
    local = (xy - np.asarray(center)) @ _rot2(yaw)
    return (np.abs(local[:, 0]) < length / 2 + grow) & (np.abs(local[:, 1]) < width / 2 + grow)


def _rect_boundary(
    center: tuple[float, float], length: float, width: float, yaw: float, spacing: float
) -> np.ndarray:
    """Points around a rectangle's boundary, counter-clockwise, corners included, closed=False."""
    corners = _rect_corners(center, length, width, yaw)
    pts = []
    for a, b in zip(corners, np.roll(corners, -1, axis=0), strict=True):
        n = max(1, math.ceil(math.dist(a, b) / spacing))
        s = np.arange(n) / n
        pts.append(a + s[:, None] * (b - a))
    return np.concatenate(pts)


class _Walker:
    """A pedestrian's position as a function of time along its waypoints."""

    def __init__(self, p: PedestrianSpec) -> None:
        pts = np.asarray(p.waypoints, dtype=np.float64)
        if p.mode == "loop":
            pts = np.vstack([pts, pts[:1]])
        elif p.mode == "pingpong":
            pts = np.vstack([pts, pts[-2::-1]])
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        self.pts, self.cum = pts, np.concatenate([[0.0], np.cumsum(seg)])
        self.spec = p

    def position(self, t: np.ndarray) -> np.ndarray:
        """(n, 2) float64 — centre of the person at times t (s)."""
        t = np.asarray(t, dtype=np.float64)
        s = np.maximum(t - self.spec.start_s, 0.0) * self.spec.speed_m_s
        total = self.cum[-1]
        s = np.minimum(s, total) if self.spec.mode == "once" else np.mod(s, total)
        x = np.interp(s, self.cum, self.pts[:, 0])
        y = np.interp(s, self.cum, self.pts[:, 1])
        return np.stack([x, y], axis=-1)


# -- the scene ---------------------------------------------------------------------------------


class Scene:
    """A loaded scene: configuration, geometry (built on first use) and ground truth.

    Use `load_scene(path)`; `Scene(config, objects)` builds one from validated parts.
    """

    def __init__(
        self,
        config: SceneConfig,
        objects: tuple[ObjectSpec, ...],
        *,
        source: str = "<scene>",
        base_dir: Path | None = None,
    ) -> None:
        self.config = config
        self.objects = objects
        self.source = source
        self.base_dir = base_dir or Path.cwd()
        self._validate_layout()
        self._noise: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
        self._formula = _Formula(config.ground.formula) if config.ground.formula else None
        self._built: dict[str, Any] | None = None
        self._ground_only: tuple[Any, float] | None = None
        self._walkers = {
            k + 1: _Walker(o) for k, o in enumerate(objects) if isinstance(o, PedestrianSpec)
        }

    # -- description ---------------------------------------------------------------------------
    @property
    def name(self) -> str:
        return self.config.name

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the ground, metres."""
        return self.config.ground.extent

    @property
    def station(self) -> StationConfig:
        return self.config.station

    def object_name(self, object_id: int) -> str:
        if object_id == GROUND_ID:
            return "ground"
        if object_id < 1 or object_id > len(self.objects):
            return "none"
        o = self.objects[object_id - 1]
        return o.name or f"{o.kind}{object_id}"

    def __repr__(self) -> str:
        kinds = ", ".join(o.kind for o in self.objects)
        return f"Scene({self.name!r}, ground={self.config.ground.kind}, objects=[{kinds}])"

    def _validate_layout(self) -> None:
        x0, x1, y0, y1 = self.extent
        ground = self.config.ground
        for i, o in enumerate(self.objects):
            where = (
                f"{self.source}: objects[{i}] ({o.kind} {o.name!r})"
                if o.name
                else f"{self.source}: objects[{i}] ({o.kind})"
            )
            if isinstance(o, HoleSpec):
                if ground.kind == "mesh":
                    raise ConfigError(
                        where, "kind", "holes need a plane or heightfield ground, not a mesh"
                    )
                c = _rect_corners(o.center, o.size[0], o.size[1], math.radians(o.yaw_deg))
                if (
                    c[:, 0].min() <= x0
                    or c[:, 0].max() >= x1
                    or c[:, 1].min() <= y0
                    or c[:, 1].max() >= y1
                ):
                    raise ConfigError(
                        where,
                        "center",
                        f"the hole must lie inside the ground extent {list(self.extent)!r}",
                    )

    # -- the ground ----------------------------------------------------------------------------
    def _noise_field(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        if self._noise is None:
            from scipy.ndimage import gaussian_filter

            g = self.config.ground
            step = g.noise_scale_m / 4.0
            x0, x1, y0, y1 = g.extent
            pad = 4 * g.noise_scale_m
            xs = np.arange(x0 - pad, x1 + pad + step, step)
            ys = np.arange(y0 - pad, y1 + pad + step, step)
            white = np.random.default_rng(g.noise_seed).standard_normal((xs.size, ys.size))
            smooth = gaussian_filter(white, sigma=2.0, mode="wrap")
            smooth *= g.noise_amplitude_m / smooth.std()
            self._noise = (xs, ys, smooth)
        return self._noise

    def ground_level(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """The intact ground (no objects, no holes) under (x, y): metres, same shape as x."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        g = self.config.ground
        if g.kind == "mesh":
            return self._cast_down(x, y, which="ground")[0]
        z = np.full(np.broadcast(x, y).shape, g.height)
        if self._formula is not None:
            z = z + self._formula(x, y)
        if g.noise_amplitude_m > 0:
            from scipy.ndimage import map_coordinates

            xs, ys, field_ = self._noise_field()
            step = xs[1] - xs[0]
            coords = np.stack([(x - xs[0]) / step, (y - ys[0]) / step]).reshape(2, -1)
            z = z + map_coordinates(field_, coords, order=1, mode="nearest").reshape(z.shape)
        return z

    def _object_base(self, o: ObjectSpec) -> float:
        """Lowest intact-ground height under the object's footprint, plus its `z` offset."""
        if isinstance(o, WallSpec):
            pts = np.array([o.start, o.end, np.add(o.start, o.end) / 2])
        elif isinstance(o, BoxSpec | RampSpec):
            pts = np.vstack(
                [_rect_corners(o.center, o.size[0], o.size[1], math.radians(o.yaw_deg)), o.center]
            )
        elif isinstance(o, CylinderSpec | SphereSpec):
            r = o.radius
            pts = np.asarray(o.center) + np.array([[0, 0], [r, 0], [-r, 0], [0, r], [0, -r]])
        else:
            pts = np.array([o.center])
        base = float(np.min(self.ground_level(pts[:, 0], pts[:, 1])))
        return base + float(getattr(o, "z", 0.0))

    def _object_mesh(self, o: ObjectSpec):  # -> trimesh.Trimesh
        import trimesh

        base = self._object_base(o)
        if isinstance(o, BoxSpec):  # and StepSpec
            L, W, H = o.size
            return trimesh.creation.box(
                extents=(L, W, H),
                transform=_transform(
                    o.center[0], o.center[1], base + H / 2, math.radians(o.yaw_deg)
                ),
            )
        if isinstance(o, CylinderSpec):
            return trimesh.creation.cylinder(
                radius=o.radius,
                height=o.height,
                sections=48,
                transform=_transform(o.center[0], o.center[1], base + o.height / 2),
            )
        if isinstance(o, SphereSpec):
            m = trimesh.creation.icosphere(subdivisions=3, radius=o.radius)
            m.apply_translation((o.center[0], o.center[1], base + o.radius))
            return m
        if isinstance(o, RampSpec):
            L, W, H = o.size
            v = np.array(
                [[-L / 2, -W / 2, 0], [L / 2, -W / 2, 0], [L / 2, W / 2, 0], [-L / 2, W / 2, 0],
                 [L / 2, -W / 2, H], [L / 2, W / 2, H]]
            )  # fmt: skip
            f = np.array(
                [
                    [0, 2, 1],
                    [0, 3, 2],
                    [0, 1, 4],
                    [3, 5, 2],
                    [1, 2, 5],
                    [1, 5, 4],
                    [0, 4, 5],
                    [0, 5, 3],
                ]
            )
            m = trimesh.Trimesh(vertices=v, faces=f, process=False)
            m.apply_transform(_transform(o.center[0], o.center[1], base, math.radians(o.yaw_deg)))
            return m
        if isinstance(o, WallSpec):
            (xa, ya), (xb, yb) = o.start, o.end
            length = math.dist(o.start, o.end)
            yaw = math.atan2(yb - ya, xb - xa)
            return trimesh.creation.box(
                extents=(length + o.thickness, o.thickness, o.height),
                transform=_transform((xa + xb) / 2, (ya + yb) / 2, base + o.height / 2, yaw),
            )
        msg = f"no static mesh for {o.kind}"
        raise TypeError(msg)

    def _ground_mesh(
        self,
    ) -> tuple[np.ndarray, np.ndarray, list[tuple[int, np.ndarray, np.ndarray]]]:
        """Ground vertices (m, 3), faces (k, 3) and, per hole, (object id, pit vertices, faces)."""
        g = self.config.ground
        x0, x1, y0, y1 = g.extent
        holes = [(k + 1, o) for k, o in enumerate(self.objects) if isinstance(o, HoleSpec)]
        if g.kind == "mesh":
            import trimesh

            path = (self.base_dir / g.mesh).resolve()
            try:
                mesh = trimesh.load(path, force="mesh")
            except (OSError, ValueError) as err:
                raise ConfigError(
                    self.source, "ground.mesh", f"cannot read {str(path)!r}: {err}"
                ) from err
            return np.asarray(mesh.vertices, float), np.asarray(mesh.faces, np.int64), []
        if g.kind == "heightfield":
            cell = g.cell_m
        elif holes:
            cell = 0.5  # a flat ground only needs vertices around its holes
        else:
            cell = max(x1 - x0, y1 - y0)  # two triangles
        nx = max(2, math.ceil((x1 - x0) / cell) + 1)
        ny = max(2, math.ceil((y1 - y0) / cell) + 1)
        gx, gy = np.meshgrid(np.linspace(x0, x1, nx), np.linspace(y0, y1, ny), indexing="ij")
        grid = np.stack([gx.ravel(), gy.ravel()], axis=1)
        pits = []
        if not holes:
            # a regular grid: two triangles per cell
            idx = np.arange(nx * ny).reshape(nx, ny)
            a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
            faces = np.concatenate(
                [np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)]
            )
            pts2 = grid
        else:
            from scipy.spatial import Delaunay

            spacing = min(0.05, cell / 2)
            boundary = []
            keep = np.ones(len(grid), bool)
            for _, h in holes:
                yaw = math.radians(h.yaw_deg)
                keep &= ~_inside_rect(grid, h.center, h.size[0], h.size[1], yaw, grow=spacing)
                boundary.append(_rect_boundary(h.center, h.size[0], h.size[1], yaw, spacing))
            pts2 = np.vstack([grid[keep], *boundary])
            tri = Delaunay(pts2)
            faces = tri.simplices.astype(np.int64)
            centroids = pts2[faces].mean(axis=1)
            inside = np.zeros(len(faces), bool)
            for _, h in holes:
                inside |= _inside_rect(
                    centroids, h.center, h.size[0], h.size[1], math.radians(h.yaw_deg)
                )
            faces = faces[~inside]
            for (oid, h), ring in zip(holes, boundary, strict=True):
                top = self.ground_level(ring[:, 0], ring[:, 1])
                floor = (
                    float(self.ground_level(np.array(h.center[0]), np.array(h.center[1])))
                    - h.size[2]
                )
                n = len(ring)
                verts = np.vstack(
                    [np.column_stack([ring, top]), np.column_stack([ring, np.full(n, floor)])]
                )
                i = np.arange(n)
                j = (i + 1) % n
                walls = np.concatenate([np.stack([i, j, j + n], 1), np.stack([i, j + n, i + n], 1)])
                corners = _rect_corners(h.center, h.size[0], h.size[1], math.radians(h.yaw_deg))
                k0 = len(verts)
                verts = np.vstack([verts, np.column_stack([corners, np.full(4, floor)])])
                floor_faces = np.array([[k0, k0 + 1, k0 + 2], [k0, k0 + 2, k0 + 3]])
                pits.append((oid, verts, np.vstack([walls, floor_faces])))
        z = self.ground_level(pts2[:, 0], pts2[:, 1])
        return np.column_stack([pts2, z]), faces, pits

    # -- building the ray-casting scene --------------------------------------------------------
    def build(self) -> dict[str, Any]:
        """Build (once) the Open3D scene of the static geometry (ground, pits, static objects)
        and the tables from geometry id to object id and reflectivity. Returns the cached parts."""
        if self._built is not None:
            return self._built
        import open3d as o3d

        static = o3d.t.geometry.RaycastingScene()
        ids: list[int] = []
        refl: list[float] = []
        z_max = -np.inf

        def add(scene, verts: np.ndarray, faces: np.ndarray) -> int:
            nonlocal z_max
            z_max = max(z_max, float(verts[:, 2].max()))
            return scene.add_triangles(
                o3d.core.Tensor(np.ascontiguousarray(verts, np.float32)),
                o3d.core.Tensor(np.ascontiguousarray(faces, np.uint32)),
            )

        gv, gf, pits = self._ground_mesh()
        gid = add(static, gv, gf)
        table = {gid: (GROUND_ID, self.config.ground.reflectivity)}
        for oid, pv, pf in pits:
            table[add(static, pv, pf)] = (oid, self.objects[oid - 1].reflectivity)
        for k, o in enumerate(self.objects):
            if isinstance(o, HoleSpec | PedestrianSpec):
                continue
            mesh = self._object_mesh(o)
            table[add(static, np.asarray(mesh.vertices), np.asarray(mesh.faces))] = (
                k + 1,
                o.reflectivity,
            )
        n_geom = max(table) + 1
        ids = np.full(n_geom + 1, NO_SURFACE, np.int32)
        refl = np.zeros(n_geom + 1)
        for g, (oid, r) in table.items():
            ids[g], refl[g] = oid, r
        ped_top = max(
            (o.height for o in self.objects if isinstance(o, PedestrianSpec)), default=0.0
        )
        self._built = {
            "static": static,
            "ids": ids,
            "refl": refl,
            "invalid": int(o3d.t.geometry.RaycastingScene.INVALID_ID),
            "z_top": z_max + ped_top + 1.0,
            "n_triangles": int(len(gf) + sum(len(p[2]) for p in pits)),
        }
        return self._built

    # -- ray casting ---------------------------------------------------------------------------
    def cast(
        self,
        origins: np.ndarray,
        directions: np.ndarray,
        times: np.ndarray | float | None = None,
        *,
        nthreads: int = 0,
        pedestrians: bool = True,
    ) -> Hits:
        """Intersect rays with the scene at their own times (pedestrians move).

        Parameters
        ----------
        origins, directions : (n, 3) float — world metres; directions unit length.
        times : (n,) float or scalar — seconds (scene time); None leaves pedestrians out.
        nthreads : Open3D threads (0 = all cores).
        """
        o = np.asarray(origins, dtype=np.float64).reshape(-1, 3)
        d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
        rays = np.empty((len(o), 6), np.float32)
        rays[:, :3] = o
        rays[:, 3:] = d
        if times is not None:
            times = np.broadcast_to(np.asarray(times, dtype=np.float64), (len(o),))
        return self.cast_rays(rays, times, nthreads=nthreads, pedestrians=pedestrians)

    def cast_rays(
        self,
        rays: np.ndarray,
        times: np.ndarray | None = None,
        *,
        repeat: int = 1,
        nthreads: int = 0,
        pedestrians: bool = True,
    ) -> Hits:
        """`cast` for prepared rays: (n, 6) float32 (origin, unit direction), Open3D's layout.

        `times` has n / `repeat` entries when the rays come in `repeat` consecutive blocks that
        share the same times (the sub-rays of a footprint): time[i] applies to rays i,
        i + n/repeat, ... (seconds; None leaves pedestrians out).
        """
        built = self.build()
        res = built["static"].cast_rays(rays, nthreads=nthreads)
        t = res["t_hit"].numpy().astype(np.float64)
        # INVALID_ID (a miss) clamps onto the table's last entry: no surface, reflectivity 0
        gids = np.minimum(res["geometry_ids"].numpy(), len(built["ids"]) - 1)
        normals = res["primitive_normals"].numpy()
        oid = built["ids"][gids]
        refl = built["refl"][gids]
        cos = np.abs(np.einsum("ij,ij->i", normals, rays[:, 3:])).astype(np.float64)
        miss = oid == NO_SURFACE
        if miss.any():
            t[miss] = np.inf
            cos[miss] = 0.0
        if pedestrians and times is not None and self._walkers:
            times = np.asarray(times, dtype=np.float64)
            for pid, walker in self._walkers.items():
                centre = np.tile(walker.position(times), (repeat, 1))
                sel, tp, cp = self._cast_pedestrian(walker, rays, centre)
                closer = tp < t[sel]
                idx = sel[closer]
                t[idx] = tp[closer]
                oid[idx] = pid
                refl[idx] = walker.spec.reflectivity
                cos[idx] = cp[closer]
        return Hits(t=t, object_id=oid.astype(np.int32), cos_incidence=cos, reflectivity=refl)

    def _cast_pedestrian(
        self, walker: _Walker, rays: np.ndarray, centre: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Analytic ray / vertical capped cylinder, the walker at `centre` (n, 2) for each ray.

        Returns (indices of the rays that hit, their t, their |cos incidence|).
        """
        spec_ = walker.spec
        r = spec_.radius
        # cull (float32): a ray whose line passes farther than r from the walker cannot hit;
        # the few others are intersected exactly
        c32 = centre.astype(np.float32)
        px, py = rays[:, 0] - c32[:, 0], rays[:, 1] - c32[:, 1]
        dx, dy = rays[:, 3], rays[:, 4]
        cross = px * dy - py * dx
        a = dx * dx + dy * dy
        sel = np.flatnonzero((cross * cross <= (1.01 * r * r + 1e-4) * a) | (a <= 1e-6))
        if sel.size == 0:
            return sel, np.empty(0), np.empty(0)
        o = rays[sel, :3].astype(np.float64)
        d = rays[sel, 3:].astype(np.float64)
        c = centre[sel]
        base = self.ground_level(c[:, 0], c[:, 1])
        top = base + spec_.height
        px, py = o[:, 0] - c[:, 0], o[:, 1] - c[:, 1]
        dx, dy = d[:, 0], d[:, 1]
        a = dx * dx + dy * dy
        b = 2 * (px * dx + py * dy)
        cc = px * px + py * py - r * r
        disc = b * b - 4 * a * cc
        t_side = np.full(len(o), np.inf)
        cos_side = np.zeros(len(o))
        ok = (disc >= 0) & (a > 1e-12)
        with np.errstate(invalid="ignore", divide="ignore"):
            sq = np.sqrt(np.where(ok, disc, 0.0))
            t1 = (-b - sq) / (2 * a)
            t2 = (-b + sq) / (2 * a)
        for tc in (t2, t1):  # t1 (entry) wins where valid
            z = o[:, 2] + tc * d[:, 2]
            good = ok & (tc > 1e-9) & (z >= base) & (z <= top)
            t_side = np.where(good, tc, t_side)
            hx, hy = px + tc * dx, py + tc * dy
            cos_side = np.where(good, np.abs(hx * dx + hy * dy) / r, cos_side)
        with np.errstate(invalid="ignore", divide="ignore"):
            t_top = (top - o[:, 2]) / d[:, 2]
            hx, hy = px + t_top * dx, py + t_top * dy
            on_top = (t_top > 1e-9) & np.isfinite(t_top) & (hx * hx + hy * hy <= r * r)
        t_cap = np.where(on_top, t_top, np.inf)
        use_cap = t_cap < t_side
        t_hit = np.where(use_cap, t_cap, t_side)
        cos = np.clip(np.where(use_cap, np.abs(d[:, 2]), cos_side), 0.0, 1.0)
        hit = np.isfinite(t_hit)
        return sel[hit], t_hit[hit], cos[hit]

    def _ground_scene(self) -> tuple[Any, float]:
        """A mesh ground on its own (objects stand on it, so it is built before them)."""
        if self._ground_only is None:
            import open3d as o3d

            gv, gf, _ = self._ground_mesh()
            scene = o3d.t.geometry.RaycastingScene()
            scene.add_triangles(
                o3d.core.Tensor(np.ascontiguousarray(gv, np.float32)),
                o3d.core.Tensor(np.ascontiguousarray(gf, np.uint32)),
            )
            self._ground_only = (scene, float(gv[:, 2].max()) + 1.0)
        return self._ground_only

    def _cast_down(
        self, x: np.ndarray, y: np.ndarray, *, which: str = "static", t: float | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        shape = np.broadcast(x, y).shape
        xf = np.broadcast_to(x, shape).ravel()
        yf = np.broadcast_to(y, shape).ravel()
        if which == "ground":
            scene, z0 = self._ground_scene()
        else:
            z0 = self.build()["z_top"]
        o = np.column_stack([xf, yf, np.full(xf.size, z0)])
        d = np.tile([0.0, 0.0, -1.0], (xf.size, 1))
        if which == "ground":
            res = scene.cast_rays(np.concatenate([o, d], 1).astype(np.float32))
            th = res["t_hit"].numpy().astype(np.float64)
            ids = np.where(np.isfinite(th), GROUND_ID, NO_SURFACE).astype(np.int32)
        else:
            hits = self.cast(o, d, None if t is None else np.full(xf.size, float(t)))
            th, ids = hits.t, hits.object_id
        z = np.where(np.isfinite(th), z0 - th, np.nan)
        return z.reshape(shape), ids.reshape(shape)

    # -- ground truth --------------------------------------------------------------------------
    def height_at(self, x: np.ndarray, y: np.ndarray, t: float | None = None) -> np.ndarray:
        """The true top surface under (x, y) in metres (NaN outside the scene); pedestrians are
        included at time `t` (s) and left out when `t` is None."""
        return self._cast_down(np.asarray(x, float), np.asarray(y, float), t=t)[0]

    def ground_truth(
        self,
        origin: tuple[float, float] | np.ndarray,
        cell: float,
        shape: tuple[int, int],
        t: float | None = None,
        *,
        min_height: float | None = None,
    ) -> GroundTruth:
        """The true height field, obstacle cells and object ids on a grid.

        Parameters
        ----------
        origin : (2,) — world (x, y) of cell [0, 0]'s lower corner, metres.
        cell : cell size in metres (e.g. 0.03, as the height map of eq. 7).
        shape : (n_x, n_y).
        t : scene time for pedestrians; None: static scene only.
        min_height : obstacle threshold (m); default the scene's `obstacle_min_height_m`.

        A cell is a positive obstacle when the object on top there is an `obstacle` and stands
        more than `min_height` above the intact ground; a negative obstacle when a hole there
        is deeper than `min_height`. Sampled at cell centres.
        """
        cell = float(cell)
        if cell <= 0:
            msg = f"ground_truth: cell must be > 0, got {cell!r}"
            raise ValueError(msg)
        n_x, n_y = (int(s) for s in shape)
        thr = self.config.obstacle_min_height_m if min_height is None else float(min_height)
        xs = origin[0] + (np.arange(n_x) + 0.5) * cell
        ys = origin[1] + (np.arange(n_y) + 0.5) * cell
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        heights, ids = self._cast_down(gx, gy, t=t)
        inside = (
            (gx >= self.extent[0])
            & (gx <= self.extent[1])
            & (gy >= self.extent[2])
            & (gy <= self.extent[3])
        )
        ref = np.where(inside, self.ground_level(gx, gy), np.nan)
        rel = heights - ref
        is_obstacle = np.zeros(len(self.objects) + 2, bool)  # index by id, -1 → last
        is_hole = np.zeros(len(self.objects) + 2, bool)
        for k, o in enumerate(self.objects):
            is_obstacle[k + 1] = o.obstacle and not isinstance(o, HoleSpec)
            is_hole[k + 1] = isinstance(o, HoleSpec)
        with np.errstate(invalid="ignore"):
            pos = is_obstacle[ids] & (rel > thr)
            neg = is_hole[ids] & (rel < -thr)
        obstacle = np.zeros((n_x, n_y), np.int8)
        obstacle[pos] = 1
        obstacle[neg] = -1
        return GroundTruth(heights=heights, obstacle=obstacle, object_ids=ids.astype(np.int32))

    def objects_truth(self, t: float | None = None) -> list[dict[str, Any]]:
        """One record per object: id, name, kind, height (m; negative for holes: the depth),
        obstacle (bool: counts for recall), footprint bounding box [x0, y0, x1, y1] (m),
        centre [x, y] (pedestrians: at time t, or their first waypoint)."""
        out = []
        thr = self.config.obstacle_min_height_m
        for k, o in enumerate(self.objects):
            oid = k + 1
            if isinstance(o, BoxSpec | RampSpec | HoleSpec):
                pts = _rect_corners(o.center, o.size[0], o.size[1], math.radians(o.yaw_deg))
                height = -o.size[2] if isinstance(o, HoleSpec) else o.size[2] + getattr(o, "z", 0.0)
                center = list(o.center)
            elif isinstance(o, CylinderSpec | SphereSpec):
                r = o.radius
                pts = np.asarray(o.center) + np.array([[-r, -r], [r, r]])
                height = (o.height if isinstance(o, CylinderSpec) else 2 * r) + o.z
                center = list(o.center)
            elif isinstance(o, WallSpec):
                pts = np.array([o.start, o.end])
                pts = np.vstack([pts - o.thickness / 2, pts + o.thickness / 2])
                height = o.height
                center = list(np.add(o.start, o.end) / 2)
            else:  # pedestrian
                c = self._walkers[oid].position(np.array([0.0 if t is None else t]))[0]
                pts = np.vstack([c - o.radius, c + o.radius])
                height = o.height
                center = [float(c[0]), float(c[1])]
            bbox = [
                float(pts[:, 0].min()),
                float(pts[:, 1].min()),
                float(pts[:, 0].max()),
                float(pts[:, 1].max()),
            ]
            out.append(
                {
                    "id": oid,
                    "name": self.object_name(oid),
                    "kind": o.kind,
                    "height": float(height),
                    "obstacle": bool(o.obstacle and abs(height) > thr),
                    "moving": isinstance(o, PedestrianSpec),
                    "bbox": bbox,
                    "center": [float(c) for c in center],
                    "reflectivity": o.reflectivity,
                }
            )
        return out

    def pedestrian_positions(self, times: np.ndarray) -> dict[int, np.ndarray]:
        """{object id: (n, 2) positions} of every pedestrian at `times` (s)."""
        return {pid: w.position(np.asarray(times, float)) for pid, w in self._walkers.items()}

    def to_dict(self) -> dict[str, Any]:
        """The validated scene as plain data (for manifests)."""
        return {
            **{k: v for k, v in dataclasses.asdict(self.config).items() if k != "objects"},
            "objects": [dataclasses.asdict(o) for o in self.objects],
            "source": self.source,
        }


def load_scene(path: str | Path) -> Scene:
    """Read and validate a scene TOML file (format: README "Simulator, scenes, turret and
    acquisition"). Errors name the file, the object and the key."""
    path = Path(path)
    source = str(path)
    return scene_from_mapping(read_toml(path), source=source, base_dir=path.parent)


def scene_from_mapping(
    data: Mapping[str, Any], *, source: str = "<scene>", base_dir: Path | None = None
) -> Scene:
    """A scene from an already parsed TOML table (tests build scenes this way)."""
    config = from_mapping(data, SceneConfig, source=source)
    objects = parse_objects(config.objects, source)
    return Scene(config, objects, source=source, base_dir=base_dir)
