"""Seeded random layouts: a scene file's `[random]` table, drawn into ordinary objects.

A scene file may hold, beside its fixed `[[objects]]`, a `[random]` table: a `seed` and a list of
`[[random.objects]]` groups, each a kind (box, step, cylinder, ditch, hole) with ranges for its
size, height (a ditch's depth) and yaw. `draw_layout` places every group's objects at random
inside the table's `region`, none nearer than `path_clearance_m` to the line y = `path_y` (the
drive) and with `gap_m` between any two footprints' enclosing circles, and returns them as the
`[[objects]]` tables a scene file would hold. The same seed gives the same layout; another seed
another one (`load_scene(path, seed=N)`, ``sim://scene.toml?layout_seed=N``), so a map chain
tuned on one layout is scored on layouts it has not seen.

    [random]
    seed = 0
    region = [0.8, 9.0, -2.2, 2.2]   # x_min, x_max, y_min, y_max of the footprints (m)
    path_clearance_m = 0.55          # no footprint nearer the drive's line than this
    gap_m = 0.45                     # free ground between any two footprints' circles

    [[random.objects]]
    kind = "box"
    heights = [0.03, 0.05, 0.10, 0.40]   # one box per height (or count + height = [lo, hi])
    length = [0.25, 0.50]                # footprint sides (m), drawn uniformly
    width = [0.25, 0.50]
    yaw_deg = [0.0, 180.0]
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from drivers.sim.spec import rect_corners
from workbench.schema import ConfigError, ConfigValueError, from_mapping, spec

__all__ = ["LayoutConfig", "ScatterSpec", "draw_layout", "expand_layout"]

#: how many places a group's object tries before the layout is declared too crowded
TRIES = 500
#: how many times a layout that found no place for an object is drawn again
RESTARTS = 20


def _range(name: str, values: tuple[float, float], *, positive: bool = True) -> None:
    lo, hi = values
    if not (math.isfinite(lo) and math.isfinite(hi) and lo <= hi):
        raise ConfigValueError(name, f"must be [lo, hi] with lo <= hi, got {list(values)!r}")
    if positive and lo <= 0:
        raise ConfigValueError(name, f"must be > 0, got {list(values)!r}")


@dataclass(frozen=True, kw_only=True)
class ScatterSpec:
    """One group of random objects: `kind` with `count` objects of `height` drawn in [lo, hi]
    (or one object per entry of `heights`, in random order); footprints `length` × `width`
    (a cylinder's diameter is `width`), turned by `yaw_deg` in [lo, hi]. A ditch's or hole's
    height is its depth."""

    kind: Literal["box", "step", "cylinder", "ditch", "hole"]
    name: str = ""
    count: int = field(default=1, metadata=spec(lo=0, hi=200))
    heights: tuple[float, ...] = ()
    height: tuple[float, float] = (0.05, 0.40)
    length: tuple[float, float] = (0.30, 0.50)
    width: tuple[float, float] = (0.30, 0.50)
    yaw_deg: tuple[float, float] = (0.0, 180.0)
    reflectivity: float = field(default=0.5, metadata=spec(lo=0.0, hi=1.0, lo_open=True))

    def __post_init__(self) -> None:
        for key in ("height", "length", "width"):
            _range(key, getattr(self, key))
        _range("yaw_deg", self.yaw_deg, positive=False)
        if any(not (math.isfinite(h) and h > 0) for h in self.heights):
            raise ConfigValueError(
                "heights", f"every height must be > 0, got {list(self.heights)!r}"
            )


@dataclass(frozen=True)
class LayoutConfig:
    """A scene file's `[random]` table (module docstring)."""

    seed: int = field(default=0, metadata=spec(lo=0))
    region: tuple[float, float, float, float] = (0.8, 9.0, -2.2, 2.2)
    path_y: float = 0.0
    path_clearance_m: float = field(default=0.55, metadata=spec(lo=0.0, hi=100.0))
    gap_m: float = field(default=0.45, metadata=spec(lo=0.0, hi=100.0))
    objects: tuple[dict, ...] = ()

    def __post_init__(self) -> None:
        x0, x1, y0, y1 = self.region
        if not (x0 < x1 and y0 < y1):
            raise ConfigValueError(
                "region",
                f"must be [x_min, x_max, y_min, y_max] with min < max, got {list(self.region)!r}",
            )


def _draws(group: ScatterSpec, gen: np.random.Generator) -> list[dict[str, Any]]:
    """The group's objects before placing: kind, height, size, yaw."""
    heights = (
        [float(h) for h in gen.permutation(np.asarray(group.heights, float))]
        if group.heights
        else [float(gen.uniform(*group.height)) for _ in range(group.count)]
    )
    out = []
    for h in heights:
        length, width = float(gen.uniform(*group.length)), float(gen.uniform(*group.width))
        if group.kind == "cylinder":
            length = width
        out.append(
            {
                "height": round(h, 4),
                "length": round(length, 3),
                "width": round(width, 3),
                "yaw": round(float(gen.uniform(*group.yaw_deg)), 1),
            }
        )
    return out


def _table(group: ScatterSpec, k: int, d: dict[str, Any], x: float, y: float) -> dict[str, Any]:
    """The `[[objects]]` table of one placed object."""
    prefix = group.name or group.kind
    name = f"{prefix}-{100 * d['height']:.3g}cm-{k}"
    centre = [round(x, 3), round(y, 3)]
    common = {"name": name, "center": centre, "reflectivity": group.reflectivity}
    if group.kind == "cylinder":
        return {"kind": "cylinder", "radius": d["width"] / 2, "height": d["height"], **common}
    return {
        "kind": group.kind,
        "size": [d["length"], d["width"], d["height"]],
        "yaw_deg": d["yaw"],
        **common,
    }


def _place(
    jobs: list[tuple[int, str, ScatterSpec, int, dict[str, Any]]],
    config: LayoutConfig,
    gen: np.random.Generator,
) -> dict[tuple[int, int], dict[str, Any]] | tuple[str, int]:
    """Every job placed in turn (up to `TRIES` draws each): the tables, or (where, k) of the
    first job that found no place."""
    x0, x1, y0, y1 = config.region
    placed: list[tuple[float, float, float]] = []  # x, y, radius of the enclosing circle
    tables: dict[tuple[int, int], dict[str, Any]] = {}
    for i, where, group, k, d in jobs:
        radius = 0.5 * math.hypot(d["length"], d["width"])
        for _ in range(TRIES):
            x, y = float(gen.uniform(x0, x1)), float(gen.uniform(y0, y1))
            c = rect_corners((x, y), d["length"], d["width"], math.radians(d["yaw"]))
            if c[:, 0].min() < x0 or c[:, 0].max() > x1 or c[:, 1].min() < y0 or c[:, 1].max() > y1:
                continue
            if np.abs(c[:, 1] - config.path_y).min() < config.path_clearance_m or (
                c[:, 1].min() < config.path_y < c[:, 1].max()
            ):
                continue
            if all(math.hypot(x - a, y - b) >= radius + r + config.gap_m for a, b, r in placed):
                break
        else:
            return where, k
        placed.append((x, y, radius))
        tables[(i, k)] = _table(group, k, d, x, y)
    return tables


def draw_layout(config: LayoutConfig, source: str = "<scene>") -> list[dict[str, Any]]:
    """The `[[objects]]` tables of `config`'s groups placed by its seed (module docstring), in
    the groups' order. Objects are placed largest footprint first; when one finds no place in
    `TRIES` draws the whole layout is placed again (up to `RESTARTS` times, the same seed the
    same result), then `ConfigError` names the group."""
    gen = np.random.default_rng(config.seed)
    groups = []
    for i, table in enumerate(config.objects):
        where = f"{source}: random.objects[{i}]"
        group = from_mapping(table, ScatterSpec, source=where)
        groups.append((i, where, group, _draws(group, gen)))
    jobs = [(i, where, g, k, d) for i, where, g, ds in groups for k, d in enumerate(ds)]
    jobs.sort(key=lambda j: -math.hypot(j[4]["length"], j[4]["width"]))
    for _ in range(RESTARTS):
        result = _place(jobs, config, gen)
        if isinstance(result, dict):
            return [result[key] for key in sorted(result)]
    where, k = result
    raise ConfigError(
        where,
        "count",
        f"no room for object {k + 1} in region {list(config.region)!r} after {RESTARTS} "
        f"layouts of {TRIES} draws each (seed {config.seed}): fewer or smaller objects, or a "
        "larger region",
    )


def expand_layout(
    data: Mapping[str, Any], *, source: str = "<scene>", seed: int | None = None
) -> dict[str, Any]:
    """The scene table `data` with its `[random]` table drawn into `objects` (after the fixed
    ones) and removed; `seed` replaces the table's seed, and the scene records
    its seed in its description. A table without `[random]` comes back unchanged (a `seed` for it is an error)."""
    table = data.get("random")
    if table is None:
        if seed is not None:
            raise ConfigError(source, "random", f"seed {seed} given, but the scene has no layout")
        return dict(data)
    if not isinstance(table, Mapping):
        raise ConfigError(source, "random", f"must be a table, got {type(table).__name__}")
    if seed is not None:
        table = {**table, "seed": int(seed)}
    config = from_mapping(table, LayoutConfig, source=source, prefix="random")
    out = {k: v for k, v in data.items() if k != "random"}
    out["objects"] = [*data.get("objects", ()), *draw_layout(config, source)]
    what = data.get("description") or data.get("name", "scene")
    out["description"] = f"{what} (layout seed {config.seed})"
    return out
