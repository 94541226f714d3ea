"""A robot carrying a turret-mounted LMS (`configs/robot/*.toml`) as plain dataclasses.

The drivers take these; the composition root (`workbench.app.config.load_robot`) reads the files.
`MORCS1` is the paper's robot written out in code: the documented default wherever a driver is
not given a robot (a test holds it equal to the shipped `configs/robot/morcs1.toml`).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from drivers.lms2xx.config import LMSConfig
from drivers.turret.base import MORCS1_TURRET, TurretConfig
from workbench.geometry import Mount
from workbench.schema import load_config, spec

__all__ = [
    "MORCS1",
    "LMSConfig",
    "MountConfig",
    "RobotConfig",
    "TurretConfig",
    "load_robot_config",
]


@dataclass(frozen=True)
class MountConfig:
    """Scanner mount in metres (PAPER §2)."""

    d0: float = field(metadata=spec(lo=0.0, hi=5.0, doc="tilt axis above the robot frame"))
    d1: float = field(metadata=spec(lo=-1.0, hi=1.0, doc="scan centre along z1"))
    d2: float = field(metadata=spec(lo=-1.0, hi=1.0, doc="scan centre along x1"))

    def to_mount(self) -> Mount:
        return Mount(d0=self.d0, d1=self.d1, d2=self.d2)


@dataclass(frozen=True)
class RobotConfig:
    """A robot with a turret-mounted LMS: `configs/robot/*.toml`."""

    name: str
    mount: MountConfig
    turret: TurretConfig
    lms: LMSConfig


#: MORCS-1 (PAPER §1): d1 = 2.5 cm and d2 = 7.5 cm from the paper, the tilt axis 0.80 m above
#: the ground plane (our choice); the turret of `MORCS1_TURRET`; a 180°/0.5° LMS291 in cm at
#: 500 kBd on RS-422, mirror at 75 Hz.
MORCS1 = RobotConfig(
    name="MORCS-1",
    mount=MountConfig(d0=0.80, d1=0.025, d2=0.075),
    turret=MORCS1_TURRET,
    lms=LMSConfig(
        field_of_view_deg=180, resolution_deg=0.5, units="cm", baud=500000, scan_rate_hz=75.0
    ),
)


def load_robot_config(path: str | Path | None = None) -> RobotConfig:
    """The robot file at `path` (errors name the file and key); None: `MORCS1`."""
    return MORCS1 if path is None else load_config(path, RobotConfig)
