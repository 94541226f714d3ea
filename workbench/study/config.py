"""The comparative study's configuration: `configs/experiments/compare.toml` as frozen dataclasses
(scenes, artifact levels of the beam model, speeds, filter sweeps), checked in full when read so a
run cannot fail half-way on a typo; and the scenes it names."""

from __future__ import annotations

import dataclasses
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from workbench.resources import CONFIG_DIR
from workbench.schema import ConfigError, ConfigValueError, from_mapping, read_toml, spec

__all__ = [
    "ArtifactLevel",
    "CompareConfig",
    "FilterSweep",
    "load_compare_config",
    "scene_for",
    "scene_path",
]


@dataclass(frozen=True)
class ArtifactLevel:
    """One artifact level: a name and overrides of the simulator's beam model (`BeamModel`
    fields, e.g. ``impulse_rate``, ``dropout_rate``, ``mixed_prob``, ``footprint_scale``)."""

    name: str
    model: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class FilterSweep:
    """A filter and the parameter values to run it with (a sweep: one curve, or a grid).

    method : a registered filter name. name : the curve's name in tables and plots (default the
    method; give one when a method is swept twice, e.g. the DAF with and without its velocity
    term). param : the swept parameter (omit for a single run at `fixed`). values : its values,
    in the order of the curve. grid : instead of param/values, several parameters swept together
    — ``{k = [2.0, 3.0], sigma = [0.01, 0.02]}`` runs every combination (the last key varies
    fastest). fixed : the other parameters. dedup : run `sor` / `ror` on the cloud's unique
    points (`workbench.study.dedup`: Open3D's SOR drops exact copies).
    family : the group whose settings are compared in the Pareto plots (default the method:
    the DAF with and without its velocity term are one family).
    """

    method: str
    name: str = ""
    param: str = ""
    values: tuple[Any, ...] = ()
    grid: dict[str, Any] = field(default_factory=dict)
    fixed: dict[str, Any] = field(default_factory=dict)
    dedup: bool = False
    family: str = ""

    def __post_init__(self) -> None:
        if not self.name:
            object.__setattr__(self, "name", self.method)
        if not self.family:
            object.__setattr__(self, "family", self.method)
        if bool(self.param) != bool(self.values):
            raise ConfigValueError(
                "values",
                f"param and values go together: param={self.param!r}, values={self.values!r}",
            )
        if self.grid and self.param:
            raise ConfigValueError("grid", "give either param/values or grid, not both")
        for key, vals in self.grid.items():
            if not isinstance(vals, list | tuple) or not vals:
                raise ConfigValueError(
                    f"grid.{key}", f"must be a non-empty list of values, got {vals!r}"
                )
            if key in self.fixed:
                raise ConfigValueError(f"grid.{key}", "is also in fixed")
        if self.dedup:
            from workbench.study.dedup import DEDUP_METHODS

            if self.method not in DEDUP_METHODS:
                raise ConfigValueError(
                    "dedup", f"only {', '.join(DEDUP_METHODS)} run on de-duplicated points"
                )

    def settings(self) -> list[dict[str, Any]]:
        """Every parameter set of the sweep, in order: ``{"swept": {name: value}, "params":
        {...fixed, ...swept}}``."""
        import itertools

        if self.grid:
            keys = list(self.grid)
            combos = [
                dict(zip(keys, c, strict=True)) for c in itertools.product(*self.grid.values())
            ]
        elif self.param:
            combos = [{self.param: v} for v in self.values]
        else:
            combos = [{}]
        return [{"swept": c, "params": {**self.fixed, **c}} for c in combos]


@dataclass(frozen=True)
class CompareConfig:
    """`configs/experiments/compare.toml` (every key documented in docs/study.md)."""

    scenes: tuple[str, ...]
    filters: tuple[FilterSweep, ...]
    artifacts: tuple[ArtifactLevel, ...] = (ArtifactLevel("nominal"),)
    robot_speeds: tuple[float, ...] = (0.25,)
    target_speeds: tuple[float, ...] = ()
    seconds: float = field(default=20.0, metadata=spec(lo=0.5, hi=3600.0))
    tilt_deg: float = field(default=-45.0, metadata=spec(lo=-50.0, hi=15.0))
    seed: int = 0
    repeats: int = field(default=1, metadata=spec(lo=1, hi=100))
    description: str = ""
    map_config: str = ""

    def __post_init__(self) -> None:
        if not self.scenes:
            raise ConfigValueError("scenes", "at least one scene is needed")
        if not self.filters:
            raise ConfigValueError("filters", "at least one [[filters]] table is needed")
        for i, v in enumerate(self.robot_speeds):
            if not 0.0 < v <= 2.0:
                raise ConfigValueError(f"robot_speeds[{i}]", f"must be in (0, 2] m/s, got {v!r}")
        for i, v in enumerate(self.target_speeds):
            if not 0.0 <= v <= 5.0:
                raise ConfigValueError(f"target_speeds[{i}]", f"must be in [0, 5] m/s, got {v!r}")
        curves = [f.name or f.method for f in self.filters]
        if len(set(curves)) != len(curves):
            raise ConfigValueError(
                "filters", f"two [[filters]] share a name, give each a distinct name: {curves}"
            )
        names = [a.name for a in self.artifacts]
        if len(set(names)) != len(names):
            raise ConfigValueError("artifacts", f"artifact level names must be unique, got {names}")


def load_compare_config(path: str | Path) -> CompareConfig:
    """Read and check a compare config; errors name the file and the key (`ConfigError`).

    Filters and their parameters, scenes, target speeds and beam-model keys are all checked
    now, not mid-run."""
    from workbench import filters as registry

    path = Path(path)
    source = str(path)
    data = read_toml(path)
    config = from_mapping(data, CompareConfig, source=source)
    for i, sweep in enumerate(config.filters):
        prefix = f"filters[{i}]"
        if sweep.method not in registry.REGISTRY:
            raise ConfigError(
                source,
                f"{prefix}.method",
                f"unknown filter {sweep.method!r}; known filters: {', '.join(registry.REGISTRY)}",
            )
        spec_ = registry.get(sweep.method)
        for setting in sweep.settings():
            params = spec_.make_params(setting["params"], source=source, prefix=prefix)
            if sweep.dedup and getattr(params, "window", 0):
                raise ConfigError(source, f"{prefix}.dedup", "needs window = 0 (the whole cloud)")
    for i, scene in enumerate(config.scenes):
        if not scene_path(scene).exists():
            raise ConfigError(source, f"scenes[{i}]", f"no scene {scene!r} ({scene_path(scene)})")
        for j, speed in enumerate(config.target_speeds or (None,)):
            try:
                scene_for({"scene": scene, "target_speed": speed})
            except ConfigError as err:
                key = f"target_speeds[{j}]" if speed is not None else f"scenes[{i}]"
                raise ConfigError(source, key, f"scene {scene!r} refuses it: {err}") from err
    from drivers.sim.beam import BeamModel

    known = {f.name for f in dataclasses.fields(BeamModel)}
    for i, level in enumerate(config.artifacts):
        for key in level.model:
            if key not in known:
                raise ConfigError(
                    source,
                    f"artifacts[{i}].model.{key}",
                    f"unknown beam model key; known: {', '.join(sorted(known))}",
                )
    return config


def scene_path(scene: str) -> Path:
    p = Path(scene)
    if p.suffix == ".toml":
        return p if p.is_absolute() or p.exists() else CONFIG_DIR.parent / p
    return CONFIG_DIR / "scenes" / f"{scene}.toml"


def scene_for(cell: dict[str, Any]) -> Any:
    from drivers.sim.scene import scene_from_mapping

    path = scene_path(cell["scene"])
    data = tomllib.loads(path.read_text())
    if cell.get("target_speed") is not None:
        for obj in data.get("objects", []):
            if obj.get("kind") == "pedestrian":
                obj["speed_m_s"] = cell["target_speed"]
    return scene_from_mapping(data, source=str(path), base_dir=path.parent)
