"""Acquisition: plan and run turret surveys and ground-looking drives, delivering `ScanBlock`s.

`survey` (robot still; tilt sweeps at pan stops covering a field of view within the turret's
limits and caps → one full 3D cloud) and `drive` (robot moving at 0.20–0.35 m/s with the tilt at
−45° → an accumulated world cloud), PAPER §1 and §7. Each runs (a) through the virtual LMS291 on
a pseudo-terminal with the real client (`via="pty"`), (b) in-process (`via="inprocess"`: the same
`SimSource` called exactly as the device calls it, turn k at k/75 s), giving identical output for
the same seed, or (c) against a real device URL (`via="lms:///dev/ttyUSB0"`) with a turret
object. Per-beam times, turret encoder angles and robot poses are attached to every scan.

One job a module: `plan` (survey planning), `run` (`Acquisition`, `survey`, `drive`),
`wiring` (in-process, pseudo-terminal and device feeds), `truth` (the observed ground truth),
`errors`.
"""

from __future__ import annotations

from drivers.acquire.errors import AcquisitionError
from drivers.acquire.plan import (
    SurveyPlan,
    SurveyPlanConfig,
    load_plan,
    plan_from_config,
    plan_survey,
)
from drivers.acquire.run import (
    PAPER_SPEEDS,
    VIA_SIM,
    Acquisition,
    as_scene,
    default_path,
    drive,
    survey,
)
from drivers.acquire.truth import observed_ground_truth
from drivers.robot_config import load_robot_config
from drivers.sim.robot import load_path

__all__ = [
    "PAPER_SPEEDS",
    "VIA_SIM",
    "Acquisition",
    "AcquisitionError",
    "SurveyPlan",
    "SurveyPlanConfig",
    "as_scene",
    "default_path",
    "drive",
    "load_path",
    "load_plan",
    "load_robot_config",
    "observed_ground_truth",
    "plan_from_config",
    "plan_survey",
    "survey",
]
