"""The map configuration (`configs/maps/*.toml`) as plain frozen dataclasses: ``[grid]`` (eq. 7),
``[smoothing]`` (eq. 11), ``[terrain]`` (eq. 12, 13), ``[obstacles]`` (segmentation).
`load_map_config` reads a file (the composition root's job; the maths takes the dataclasses).
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any, Literal

from workbench.resources import CONFIG_DIR
from workbench.schema import ConfigValueError, load_config, spec

__all__ = [
    "GridConfig",
    "MapConfig",
    "ObstacleConfig",
    "SmoothingConfig",
    "TerrainConfig",
    "load_map_config",
]

#: the shipped map configs
MAP_CONFIG_DIR = CONFIG_DIR / "maps"


@dataclass(frozen=True)
class GridConfig:
    """``[grid]``: the height map of eq. (7)."""

    cell: float = field(default=0.03, metadata=spec(lo=0.0, hi=10.0, lo_open=True, doc="m"))
    quantum: float = field(default=0.02, metadata=spec(lo=0.0, hi=10.0, lo_open=True, doc="m"))
    aggregate: Literal["max", "mean", "last"] = "max"
    revisit_gap: float = field(
        default=1.0, metadata=spec(lo=0.0, doc="s; a later hit starts a new visit; 0 = never")
    )
    tile: int = field(default=64, metadata=spec(lo=4, hi=1024, doc="cells per tile side"))
    range_max: float = field(
        default=80.0,
        metadata=spec(
            lo=0.0, doc="m; readings farther are dropped (counted), LMS291: 80; 0 = no limit"
        ),
    )
    window: float = field(
        default=0.0,
        metadata=spec(
            lo=0.0, doc="m; points farther from the robot (horizontally) are dropped; 0 = none"
        ),
    )

    def __post_init__(self) -> None:
        if self.tile & (self.tile - 1):
            raise ConfigValueError("tile", f"must be a power of two, got {self.tile!r}")


@dataclass(frozen=True)
class SmoothingConfig:
    """``[smoothing]``: eq. (11)."""

    radius: int = field(default=1, metadata=spec(lo=1, hi=10, doc="R"))
    k: float = field(default=1.0, metadata=spec(lo=0.0, hi=100.0, lo_open=True))
    min_weight: float = field(
        default=0.4, metadata=spec(lo=0.0, hi=1.0, doc="known weight fraction to fill a gap")
    )


@dataclass(frozen=True)
class TerrainConfig:
    """``[terrain]``: eq. (12) and the obstacle memory of eq. (13)."""

    threshold: float = field(default=0.04, metadata=spec(lo=0.0, hi=10.0, doc="m (2 quanta)"))
    increment: int = field(default=2, metadata=spec(lo=1, hi=127))
    cap: int = field(default=9, metadata=spec(lo=1, hi=127))
    forget_period: float = field(default=10.0, metadata=spec(lo=0.0, lo_open=True, doc="s"))
    forget_window: int = field(default=300, metadata=spec(lo=1, hi=100_000, doc="cells"))
    update_period: float = field(
        default=0.04, metadata=spec(lo=0.0, hi=60.0, doc="s of data time per tick; 0 = per scan")
    )
    min_hits: int = field(
        default=2, metadata=spec(lo=1, hi=1000, doc="points before a cell enters eq. (12)")
    )


@dataclass(frozen=True)
class ObstacleConfig:
    """``[obstacles]``: segmentation of the memory layer."""

    min_memory: int = field(default=1, metadata=spec(lo=1, hi=127))
    min_cells: int = field(
        default=4, metadata=spec(lo=1, doc="cells; smaller components are not obstacles")
    )
    connectivity: Literal[4, 8] = 8


@dataclass(frozen=True)
class MapConfig:
    """A map configuration (`configs/maps/*.toml`); every table and key is optional.

    mode : ``"metric"`` (default: g on metric, gap-filled heights against `threshold` metres) or
        ``"paper"`` (eq. 11 with unknown = 0, g on quantised heights against threshold/quantum
        quanta).
    """

    mode: Literal["metric", "paper"] = "metric"
    grid: GridConfig = field(default_factory=GridConfig)
    smoothing: SmoothingConfig = field(default_factory=SmoothingConfig)
    terrain: TerrainConfig = field(default_factory=TerrainConfig)
    obstacles: ObstacleConfig = field(default_factory=ObstacleConfig)

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


def load_map_config(path: str | Path | None = None) -> MapConfig:
    """The map config at `path`, or the defaults (`configs/maps/default.toml`)."""
    if path is None:
        return MapConfig()
    return load_config(path, MapConfig)
