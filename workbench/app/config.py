"""The composition root's configuration: which TOML files to read, and where the shipped ones are.

The validation machinery (`from_mapping`, `spec`, `ConfigError`, `read_toml`, `load_config`) is
the pure `workbench.schema`; the shipped configs' folder is `workbench.resources.CONFIG_DIR`; the
robot's dataclasses live with their drivers (`drivers.robot_config`, `drivers.turret`,
`drivers.lms2xx.config`). What only the root decides is here: `load_robot` (the paper's robot by
default).
"""

from __future__ import annotations

from pathlib import Path

from drivers.robot_config import RobotConfig, load_robot_config
from workbench.resources import CONFIG_DIR

__all__ = ["load_robot"]


def load_robot(path: str | Path | None = None) -> RobotConfig:
    """The robot config at `path`, or the paper's MORCS-1 (`configs/robot/morcs1.toml`)."""
    return load_robot_config(path or CONFIG_DIR / "robot" / "morcs1.toml")
