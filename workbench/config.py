"""The composition root's configuration: which TOML files to read, and where the shipped ones are.

The validation machinery (`from_mapping`, `spec`, `ConfigError`, `read_toml`, `load_config`)
lives in the pure `workbench.schema`; the robot's dataclasses live with their drivers
(`drivers.robot_config`, `drivers.turret`, `drivers.lms2xx.config`). This module re-exports
them under their old names and adds what only the root decides: `CONFIG_DIR` (the shipped
configs, package data in a wheel) and `load_robot` (the paper's robot by default).
"""

from __future__ import annotations

from pathlib import Path

from drivers.robot_config import (
    LMSConfig,
    MountConfig,
    RobotConfig,
    TurretConfig,
    load_robot_config,
)
from workbench.resources import CONFIG_DIR
from workbench.schema import (
    ConfigError,
    ConfigValueError,
    from_mapping,
    load_config,
    read_toml,
    spec,
)

__all__ = [
    "CONFIG_DIR",
    "ConfigError",
    "ConfigValueError",
    "LMSConfig",
    "MountConfig",
    "RobotConfig",
    "TurretConfig",
    "from_mapping",
    "load_config",
    "load_robot",
    "read_toml",
    "spec",
]


def load_robot(path: str | Path | None = None) -> RobotConfig:
    """The robot config at `path`, or the paper's MORCS-1 (`configs/robot/morcs1.toml`)."""
    return load_robot_config(path or CONFIG_DIR / "robot" / "morcs1.toml")
