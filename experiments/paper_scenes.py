"""The labelled scenes of the paper's filter study (`experiments.filter_scores`), ray cast and
measured by the simulator: boxes, a walking cylinder, the LMS291 beam model with mixed pixels at
depth edges, and the three scenes of Fig. 4, Fig. 5 and the dynamic pedestrian."""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from drivers.lms2xx.timing import beam_layout
from workbench.geometry import Mount, interpolate_at
from workbench.scan import Label, ScanBlock

#: the paper's poll cycle: one scan every 40 ms (its 1/25 s)
PERIOD = 0.04
#: range noise of the synthetic LMS291 (datasheet order, reference/filters.md §2.3)
SIGMA = 0.01
#: how far the footprint's outer sub-rays lie from the beam's centre (°): about half the 0.5°
#: beam spacing
FOOTPRINT_DEG = 0.12

# -- the scenes, ray cast and measured by the simulator --------------------------------------------


@dataclass(frozen=True)
class Box:
    """An axis-aligned box standing at `lo[2]` above the ground, world metres."""

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]
    name: str = "box"
    obstacle: bool = True

    def spec(self) -> dict[str, Any]:
        """The simulator's `box` object (`drivers.sim.spec.BoxSpec`) of this box."""
        lo, hi = np.asarray(self.lo, float), np.asarray(self.hi, float)
        return {
            "kind": "box",
            "name": self.name,
            "obstacle": self.obstacle,
            "center": [float((lo[0] + hi[0]) / 2), float((lo[1] + hi[1]) / 2)],
            "size": [float(v) for v in hi - lo],
            "z": float(lo[2]),
        }


@dataclass(frozen=True)
class Walker:
    """A vertical cylinder moving at constant velocity from `start` at t = 0 (a pedestrian's
    body; at most 1 m/s), world metres."""

    start: tuple[float, float]
    velocity: tuple[float, float]
    radius: float = 0.2
    height: float = 1.8
    name: str = "pedestrian"
    obstacle: bool = True

    def spec(self) -> dict[str, Any]:
        """The simulator's `pedestrian` (`drivers.sim.spec.PedestrianSpec`) walking for an hour;
        a standing walker is a `cylinder`."""
        speed = math.hypot(*self.velocity)
        common = {"name": self.name, "obstacle": self.obstacle, "radius": self.radius}
        if speed == 0:
            return {"kind": "cylinder", "center": list(self.start), "height": self.height, **common}
        end = np.asarray(self.start) + np.asarray(self.velocity) * WALK_S
        return {
            "kind": "pedestrian",
            "waypoints": [list(self.start), [float(v) for v in end]],
            "speed_m_s": speed,
            "height": self.height,
            "mode": "once",
            **common,
        }


#: how long a `Walker` walks (s): longer than any study here
WALK_S = 3600.0


@dataclass(frozen=True)
class Scene:
    """Ground plane z = 0 (id 0) plus objects (ids 1, 2, … in order), as a simulator scene
    (`drivers.sim`: Open3D ray casting, pedestrians at each ray's own time); ranges beyond
    `max_range` are no return. `ground=False` moves the ground's mesh out of sight (objects
    still stand at z = 0)."""

    objects: tuple[Box | Walker, ...] = ()
    ground: bool = True
    max_range: float = 81.9
    names: tuple[str, ...] = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "names", ("ground", *(o.name for o in self.objects)))

    @functools.cached_property
    def sim(self):  # -> drivers.sim.raycast.Scene
        """The simulator's scene: a plane out to ±(max_range + 20) m and the objects."""
        from drivers.sim.scene import scene_from_mapping

        r = self.max_range + 20.0
        extent = [-r, r, -r, r] if self.ground else [1e4, 1e4 + 1.0, 1e4, 1e4 + 1.0]
        return scene_from_mapping(
            {
                "name": "filters-paper",
                "ground": {"kind": "plane", "extent": extent},
                "objects": [o.spec() for o in self.objects],
            },
            source="experiments/filter_scores.py",
        )

    def cast(
        self, origin: np.ndarray, direction: np.ndarray, times: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """First hits of rays `origin + ρ·direction` (…, 3) at times (…): (ρ, object id; −1 none)."""
        shape = np.shape(origin)[:-1]
        hits = self.sim.cast(origin, direction, np.broadcast_to(times, shape).ravel())
        rho = hits.t.reshape(shape)
        hit = hits.object_id.reshape(shape).astype(np.int64)
        far = ~(rho <= self.max_range)
        rho = np.where(far, np.nan, rho)
        hit[far] = -1
        return rho, hit

    def is_obstacle(self, hit: np.ndarray) -> np.ndarray:
        flags = np.array([False, *(o.obstacle for o in self.objects)])
        return np.where(hit >= 0, flags[np.clip(hit, 0, None)], False)


def beam_model(
    *, sigma: float = SIGMA, impulse: float = 0.005, dropout: float = 0.005, units: str = "cm"
):  # -> drivers.sim.beam.BeamModel
    """The simulator's LMS291 beam model (a footprint of 7 sub-rays, mixed pixels at straddled
    edges, codes, quantum) with what these studies assume: the footprint reaching 0.12° from the
    beam's centre (no exit window; about half the 0.5° beam spacing), every straddled edge a
    mixed pixel uniformly between the near and the far surface (PAPER §3.3), σ flat (no range or
    reflectivity term), `impulse` false echoes uniform in [0.3, 20] m, `dropout` random losses,
    and every other echo detected (no range, reflectivity or grazing losses)."""
    from drivers.sim.beam import BeamModel, footprint_pattern

    offsets, _ = footprint_pattern(1)
    outer = float(np.hypot(*offsets.T).max())  # the outer sub-rays, in footprint radii
    return BeamModel(
        units=units,
        aperture_m=0.0,
        divergence_deg=2.0 * FOOTPRINT_DEG / outer,
        sigma0_m=sigma,
        sigma_per_m=0.0,
        sigma_reflectivity_ref=0.0,
        impulse_rate=impulse,
        impulse_max_m=20.0,
        min_range_m=0.3,
        dropout_rate=dropout,
        range_10pct_m=1000.0,
        grazing_limit_deg=90.0,
        grazing_width_deg=0.01,
        mixed_prob=1.0,
        mixed_value="uniform",
        impulse_range="anywhere",
    )


def render(
    template: ScanBlock,
    scene: Scene,
    mount: Mount,
    *,
    seed: int,
    sigma: float = SIGMA,
    impulse: float = 0.005,
    dropout: float = 0.005,
    units: str = "cm",
) -> tuple[ScanBlock, np.ndarray, np.ndarray]:
    """Measure `scene` with the scans of `template` (its t, pan, tilt, pose, beam timing) through
    the simulator's beam model (`beam_model`): each beam placed by `drivers.sim.rays.beam_rays`
    with pan, tilt and pose at its own time, its footprint cast by the simulator's ray caster.

    Returns the block (ranges, labels), the obstacle mask (valid readings whose surface is an
    obstacle) and the id of the object each valid reading measured (−1: none; at an edge the
    surface the reading lies nearer to).
    """
    from drivers.sim.beam import draw_randomness, simulate_readings
    from drivers.sim.rays import beam_rays

    times = template.beam_times()
    shape = times.shape
    pan = interpolate_at(template.t, template.pan, times)
    tilt = interpolate_at(template.t, template.tilt, times)
    pose = interpolate_at(template.t, template.poses(), times)
    angles = np.broadcast_to(template.angles, shape)
    origins, directions, across, normal = beam_rays(
        angles.ravel(), pan.ravel(), tilt.ravel(), pose.reshape(-1, 6), mount
    )
    uniforms, normals = draw_randomness(np.random.default_rng(seed), times.size)
    model = beam_model(sigma=sigma, impulse=impulse, dropout=dropout, units=units)
    rd = simulate_readings(
        scene.sim, origins, directions, across, normal, times.ravel(), model, uniforms, normals
    )
    ranges = rd.ranges.reshape(shape)
    labels = rd.labels.reshape(shape)
    # a reading at an edge belongs to the surface it lies nearer to (a mixed one to neither)
    with np.errstate(invalid="ignore"):
        nearer_bg = np.abs(rd.ranges - rd.bg) < np.abs(rd.ranges - rd.fg)
    owner = np.where(
        np.isfinite(rd.fg), np.where(nearer_bg, rd.bg_object, rd.fg_object), rd.object_id
    ).reshape(shape)
    valid = labels == Label.VALID
    block = template.replace(ranges=ranges, labels=labels)
    obstacle = valid & scene.is_obstacle(owner)
    return block, obstacle, np.where(valid, owner, -1)


def _template(n_scans: int, *, pan=0.0, tilt=0.0, pose=None, period: float = PERIOD) -> ScanBlock:
    layout = beam_layout(180.0, 0.5)
    t = np.arange(n_scans) * period
    return ScanBlock(
        t=t,
        ranges=np.zeros((n_scans, layout.n_beams)),
        angles=layout.angles,
        pan=np.broadcast_to(np.asarray(pan, float), (n_scans,)).copy(),
        tilt=np.broadcast_to(np.asarray(tilt, float), (n_scans,)).copy(),
        beam_time=layout.beam_time,
        pose=pose,
        meta={"sensor": "synthetic LMS291 (experiments/filter_scores.py)"},
    )


# -- the three scenes ---------------------------------------------------------------------------------


def _room(back: float = 6.0, side: float = 5.0) -> tuple[Box, ...]:
    return (
        Box((back, -side, 0.0), (back + 0.2, side, 2.5), "back wall"),
        Box((-side, side, 0.0), (back, side + 0.2, 2.5), "left wall"),
        Box((-side, -side - 0.2, 0.0), (back, -side, 2.5), "right wall"),
    )


#: Fig. 4: the depth gaps behind the edge studied (m): the background wall this far behind the
#: box's front face; 3 m is the default scene (back wall at 6 m)
GAPS = (0.5, 1.0, 3.0)


def static_scene(seed: int = 0, *, n_scans: int = 400, sigma: float = SIGMA, gap: float = 3.0):
    """Fig. 4: scanner still and level (tilt 0, 0.8 m up); a box whose left edge lies exactly in
    the λ = 2° direction 3 m ahead, walls around and the back wall `gap` metres behind the box's
    front face (the depth gap a mixed pixel at the edge spans). Returns (block, obstacle_mask,
    owner)."""
    if not gap > 0.4:  # the box is 0.4 m deep
        msg = f"static_scene: gap must exceed the box's 0.4 m depth, got {gap!r}"
        raise ValueError(msg)
    edge_y = 3.0 * math.tan(math.radians(2.0))
    box = Box((3.0, -1.0, 0.0), (3.4, edge_y, 1.5), "target")
    scene = Scene(objects=(box, *_room(back=3.0 + gap)))
    return render(_template(n_scans), scene, Mount(), seed=seed, sigma=sigma)


def turret_scene(seed: int = 0, *, n_scans: int = 190):
    """Fig. 5: robot still, the turret panning at 16°/s (the paper's cap) from −60° at tilt
    −30°, over flat ground with boxes 5–40 cm high and a wall."""
    pan = np.deg2rad(-60.0 + 16.0 * np.arange(n_scans) * PERIOD)
    boxes = (
        Box((1.2, -0.9, 0.0), (1.6, -0.5, 0.05), "box 5 cm"),
        Box((1.6, 0.3, 0.0), (2.0, 0.7, 0.10), "box 10 cm"),
        Box((1.0, 1.0, 0.0), (1.3, 1.4, 0.20), "box 20 cm"),
        Box((2.2, -0.3, 0.0), (2.6, 0.1, 0.40), "box 40 cm"),
        Box((3.5, -4.0, 0.0), (3.7, 4.0, 2.0), "wall"),
    )
    scene = Scene(objects=boxes)
    return render(_template(n_scans, pan=pan, tilt=np.deg2rad(-30.0)), scene, Mount(), seed=seed)


def dynamic_scene(seed: int = 0, *, n_scans: int = 100, v_robot: float = 0.25):
    """The dynamic scene: the robot drives along +x at `v_robot`, scanner level; a pedestrian
    walks at 1 m/s diagonally towards the path; walls around."""
    t = np.arange(n_scans) * PERIOD
    pose = np.zeros((n_scans, 6))
    pose[:, 0] = v_robot * t
    walker = Walker(start=(4.0, 2.2), velocity=(-math.sqrt(0.5), -math.sqrt(0.5)))
    scene = Scene(objects=(walker, *_room(back=9.0, side=4.0)))
    return render(_template(n_scans, pose=pose), scene, Mount(), seed=seed)
