"""The simulator: scenes ray cast with Open3D, the LMS291 beam model, the robot, and the
`RangeSource` that feeds the virtual LMS291 (DESIGN §6)."""

from drivers.sim.scene import GroundTruth, Hits, Scene, load_scene, scene_from_mapping

__all__ = ["GroundTruth", "Hits", "Scene", "load_scene", "scene_from_mapping"]
