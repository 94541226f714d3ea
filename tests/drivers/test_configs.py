"""The drivers' config dataclasses: the documented defaults are the shipped robot file."""

from __future__ import annotations

import dataclasses
import math

from drivers.robot_config import MORCS1, load_robot_config
from drivers.turret import MORCS1_TURRET, VirtualTurret
from workbench.app.config import load_robot
from workbench.resources import CONFIG_DIR


def test_morcs1_in_code_is_the_shipped_robot_file() -> None:
    assert load_robot() == MORCS1
    assert load_robot_config(CONFIG_DIR / "robot" / "morcs1.toml") == MORCS1
    assert load_robot_config(None) is MORCS1
    assert MORCS1.turret is MORCS1_TURRET


def test_the_virtual_turret_defaults_to_the_paper_turret() -> None:
    lim = VirtualTurret().limits
    assert (math.degrees(lim.pan_min), math.degrees(lim.pan_max)) == (-150.0, 150.0)
    assert math.degrees(lim.tilt_speed_max) == 8.0
    custom = dataclasses.replace(MORCS1_TURRET, pan_speed_max_deg_s=4.0)
    assert math.degrees(VirtualTurret(custom).limits.pan_speed_max) == 4.0
