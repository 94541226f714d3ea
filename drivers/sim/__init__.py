"""The simulator: scenes ray cast with Open3D, the LMS291 beam model, the robot, and the
`RangeSource` that feeds the virtual LMS291 (DESIGN §6). Open3D and trimesh are imported when a
scene is first built."""

from drivers.sim.beam import BeamModel, Readings, quantise, simulate_readings
from drivers.sim.rays import beam_rays
from drivers.sim.robot import OdometryConfig, PathConfig, Robot, load_path
from drivers.sim.scene import GroundTruth, Hits, Scene, load_scene, scene_from_mapping
from drivers.sim.simulated import SimSource, TurnTruth

__all__ = [
    "BeamModel",
    "GroundTruth",
    "Hits",
    "OdometryConfig",
    "PathConfig",
    "Readings",
    "Robot",
    "Scene",
    "SimSource",
    "TurnTruth",
    "beam_rays",
    "load_path",
    "load_scene",
    "quantise",
    "scene_from_mapping",
    "simulate_readings",
]
