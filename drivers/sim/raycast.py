"""The ray caster: a scene's static geometry in an Open3D `RaycastingScene`, pedestrians
intersected analytically at each ray's own time, and `Scene`, the loaded scene that ties the
spec, the ground's height, the meshes, the ray caster and the ground truth together.

`Scene.cast_rays(rays, times, repeat=k)` is the one ray caster of the project: the beam model
(`drivers.sim.beam`) casts every footprint through it, and so do the experiments.
"""

from __future__ import annotations

import dataclasses
from pathlib import Path
from typing import Any, NamedTuple

import numpy as np

from drivers.sim import mesh as _mesh
from drivers.sim import truth as _truth
from drivers.sim.formula import HeightField
from drivers.sim.spec import (
    GROUND_ID,
    NO_SURFACE,
    HoleSpec,
    ObjectSpec,
    PedestrianSpec,
    SceneConfig,
    StationConfig,
    validate_layout,
)
from drivers.sim.truth import GroundTruth

__all__ = ["Hits", "Scene", "Walker", "cast_pedestrian"]


class Hits(NamedTuple):
    """Where rays meet the scene.

    t : (n,) float64 — distance along the (unit) ray in metres; inf where nothing is hit.
    object_id : (n,) int32 — 0 the ground, k ≥ 1 objects[k-1], -1 nothing.
    cos_incidence : (n,) float64 — |cos| of the angle between ray and surface normal (0 on a miss).
    reflectivity : (n,) float64 — the surface's reflectivity (0 on a miss).
    """

    t: np.ndarray
    object_id: np.ndarray
    cos_incidence: np.ndarray
    reflectivity: np.ndarray


class Walker:
    """A pedestrian's position as a function of time along its waypoints."""

    def __init__(self, p: PedestrianSpec) -> None:
        pts = np.asarray(p.waypoints, dtype=np.float64)
        if p.mode == "loop":
            pts = np.vstack([pts, pts[:1]])
        elif p.mode == "pingpong":
            pts = np.vstack([pts, pts[-2::-1]])
        seg = np.linalg.norm(np.diff(pts, axis=0), axis=1)
        self.pts, self.cum = pts, np.concatenate([[0.0], np.cumsum(seg)])
        self.spec = p

    def position(self, t: np.ndarray) -> np.ndarray:
        """(n, 2) float64 — centre of the person at times t (s)."""
        t = np.asarray(t, dtype=np.float64)
        s = np.maximum(t - self.spec.start_s, 0.0) * self.spec.speed_m_s
        total = self.cum[-1]
        s = np.minimum(s, total) if self.spec.mode == "once" else np.mod(s, total)
        x = np.interp(s, self.cum, self.pts[:, 0])
        y = np.interp(s, self.cum, self.pts[:, 1])
        return np.stack([x, y], axis=-1)


def cast_pedestrian(
    walker: Walker, rays: np.ndarray, centre: np.ndarray, ground_level: _mesh.GroundLevel
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Analytic ray / vertical capped cylinder, the walker at `centre` (n, 2) for each ray,
    standing on `ground_level` under its centre.

    Returns (indices of the rays that hit, their t, their |cos incidence|).
    """
    spec_ = walker.spec
    r = spec_.radius
    # cull (float32): a ray whose line passes farther than r from the walker cannot hit;
    # the few others are intersected exactly
    c32 = centre.astype(np.float32)
    px, py = rays[:, 0] - c32[:, 0], rays[:, 1] - c32[:, 1]
    dx, dy = rays[:, 3], rays[:, 4]
    cross = px * dy - py * dx
    a = dx * dx + dy * dy
    sel = np.flatnonzero((cross * cross <= (1.01 * r * r + 1e-4) * a) | (a <= 1e-6))
    if sel.size == 0:
        return sel, np.empty(0), np.empty(0)
    o = rays[sel, :3].astype(np.float64)
    d = rays[sel, 3:].astype(np.float64)
    c = centre[sel]
    base = ground_level(c[:, 0], c[:, 1])
    top = base + spec_.height
    px, py = o[:, 0] - c[:, 0], o[:, 1] - c[:, 1]
    dx, dy = d[:, 0], d[:, 1]
    a = dx * dx + dy * dy
    b = 2 * (px * dx + py * dy)
    cc = px * px + py * py - r * r
    disc = b * b - 4 * a * cc
    t_side = np.full(len(o), np.inf)
    cos_side = np.zeros(len(o))
    ok = (disc >= 0) & (a > 1e-12)
    with np.errstate(invalid="ignore", divide="ignore"):
        sq = np.sqrt(np.where(ok, disc, 0.0))
        t1 = (-b - sq) / (2 * a)
        t2 = (-b + sq) / (2 * a)
    for tc in (t2, t1):  # t1 (entry) wins where valid
        z = o[:, 2] + tc * d[:, 2]
        good = ok & (tc > 1e-9) & (z >= base) & (z <= top)
        t_side = np.where(good, tc, t_side)
        hx, hy = px + tc * dx, py + tc * dy
        cos_side = np.where(good, np.abs(hx * dx + hy * dy) / r, cos_side)
    with np.errstate(invalid="ignore", divide="ignore"):
        t_top = (top - o[:, 2]) / d[:, 2]
        hx, hy = px + t_top * dx, py + t_top * dy
        on_top = (t_top > 1e-9) & np.isfinite(t_top) & (hx * hx + hy * hy <= r * r)
    t_cap = np.where(on_top, t_top, np.inf)
    use_cap = t_cap < t_side
    t_hit = np.where(use_cap, t_cap, t_side)
    cos = np.clip(np.where(use_cap, np.abs(d[:, 2]), cos_side), 0.0, 1.0)
    hit = np.isfinite(t_hit)
    return sel[hit], t_hit[hit], cos[hit]


def _add_triangles(scene: Any, verts: np.ndarray, faces: np.ndarray) -> int:
    import open3d as o3d

    return scene.add_triangles(
        o3d.core.Tensor(np.ascontiguousarray(verts, np.float32)),
        o3d.core.Tensor(np.ascontiguousarray(faces, np.uint32)),
    )


class Scene:
    """A loaded scene: configuration, geometry (built on first use) and ground truth.

    Use `drivers.sim.scene.load_scene(path)`; `Scene(config, objects)` builds one from
    validated parts (`drivers.sim.spec`).
    """

    def __init__(
        self,
        config: SceneConfig,
        objects: tuple[ObjectSpec, ...],
        *,
        source: str = "<scene>",
        base_dir: Path | None = None,
    ) -> None:
        self.config = config
        self.objects = objects
        self.source = source
        self.base_dir = base_dir or Path.cwd()
        validate_layout(config, objects, source)
        self._height = HeightField(config.ground)
        self._built: dict[str, Any] | None = None
        self._ground_only: tuple[Any, float] | None = None
        self._ground_parts: _mesh.GroundMesh | None = None
        self._walkers = {
            k + 1: Walker(o) for k, o in enumerate(objects) if isinstance(o, PedestrianSpec)
        }

    # -- description ---------------------------------------------------------------------------
    @property
    def name(self) -> str:
        return self.config.name

    @property
    def extent(self) -> tuple[float, float, float, float]:
        """(x_min, x_max, y_min, y_max) of the ground, metres."""
        return self.config.ground.extent

    @property
    def station(self) -> StationConfig:
        return self.config.station

    def object_name(self, object_id: int) -> str:
        if object_id == GROUND_ID:
            return "ground"
        if object_id < 1 or object_id > len(self.objects):
            return "none"
        o = self.objects[object_id - 1]
        return o.name or f"{o.kind}{object_id}"

    def __repr__(self) -> str:
        kinds = ", ".join(o.kind for o in self.objects)
        return f"Scene({self.name!r}, ground={self.config.ground.kind}, objects=[{kinds}])"

    def to_dict(self) -> dict[str, Any]:
        """The validated scene as plain data (for manifests)."""
        return {
            **{k: v for k, v in dataclasses.asdict(self.config).items() if k != "objects"},
            "objects": [dataclasses.asdict(o) for o in self.objects],
            "source": self.source,
        }

    # -- the ground ----------------------------------------------------------------------------
    def ground_level(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """The intact ground (no objects, no holes) under (x, y): metres, same shape as x."""
        x = np.asarray(x, dtype=np.float64)
        y = np.asarray(y, dtype=np.float64)
        if self.config.ground.kind == "mesh":
            return self._cast_down(x, y, which="ground")[0]
        return self._height(x, y)

    def _ground_mesh(self) -> _mesh.GroundMesh:
        if self._ground_parts is None:
            self._ground_parts = _mesh.ground_mesh(
                self.config.ground,
                self.objects,
                self.ground_level,
                base_dir=self.base_dir,
                source=self.source,
            )
        return self._ground_parts

    # -- building the ray-casting scene --------------------------------------------------------
    def build(self) -> dict[str, Any]:
        """Build (once) the Open3D scene of the static geometry (ground, pits, static objects)
        and the tables from geometry id to object id and reflectivity. Returns the cached parts."""
        if self._built is not None:
            return self._built
        import open3d as o3d

        static = o3d.t.geometry.RaycastingScene()
        z_max = -np.inf

        def add(verts: np.ndarray, faces: np.ndarray) -> int:
            nonlocal z_max
            z_max = max(z_max, float(verts[:, 2].max()))
            return _add_triangles(static, verts, faces)

        gv, gf, pits = self._ground_mesh()
        gid = add(gv, gf)
        table = {gid: (GROUND_ID, self.config.ground.reflectivity)}
        for oid, pv, pf in pits:
            table[add(pv, pf)] = (oid, self.objects[oid - 1].reflectivity)
        for k, o in enumerate(self.objects):
            if isinstance(o, HoleSpec | PedestrianSpec):
                continue
            m = _mesh.object_mesh(o, _mesh.object_base(o, self.ground_level))
            table[add(np.asarray(m.vertices), np.asarray(m.faces))] = (k + 1, o.reflectivity)
        n_geom = max(table) + 1
        ids = np.full(n_geom + 1, NO_SURFACE, np.int32)
        refl = np.zeros(n_geom + 1)
        for g, (oid, r) in table.items():
            ids[g], refl[g] = oid, r
        ped_top = max(
            (o.height for o in self.objects if isinstance(o, PedestrianSpec)), default=0.0
        )
        self._built = {
            "static": static,
            "ids": ids,
            "refl": refl,
            "invalid": int(o3d.t.geometry.RaycastingScene.INVALID_ID),
            "z_top": z_max + ped_top + 1.0,
            "n_triangles": int(len(gf) + sum(len(p[2]) for p in pits)),
        }
        return self._built

    # -- ray casting ---------------------------------------------------------------------------
    def cast(
        self,
        origins: np.ndarray,
        directions: np.ndarray,
        times: np.ndarray | float | None = None,
        *,
        nthreads: int = 0,
        pedestrians: bool = True,
    ) -> Hits:
        """Intersect rays with the scene at their own times (pedestrians move).

        Parameters
        ----------
        origins, directions : (n, 3) float — world metres; directions unit length.
        times : (n,) float or scalar — seconds (scene time); None leaves pedestrians out.
        nthreads : Open3D threads (0 = all cores).
        """
        o = np.asarray(origins, dtype=np.float64).reshape(-1, 3)
        d = np.asarray(directions, dtype=np.float64).reshape(-1, 3)
        rays = np.empty((len(o), 6), np.float32)
        rays[:, :3] = o
        rays[:, 3:] = d
        if times is not None:
            times = np.broadcast_to(np.asarray(times, dtype=np.float64), (len(o),))
        return self.cast_rays(rays, times, nthreads=nthreads, pedestrians=pedestrians)

    def cast_rays(
        self,
        rays: np.ndarray,
        times: np.ndarray | None = None,
        *,
        repeat: int = 1,
        nthreads: int = 0,
        pedestrians: bool = True,
    ) -> Hits:
        """`cast` for prepared rays: (n, 6) float32 (origin, unit direction), Open3D's layout.

        `times` has n / `repeat` entries when the rays come in `repeat` consecutive blocks that
        share the same times (the sub-rays of a footprint): time[i] applies to rays i,
        i + n/repeat, ... (seconds; None leaves pedestrians out).
        """
        built = self.build()
        res = built["static"].cast_rays(rays, nthreads=nthreads)
        t = res["t_hit"].numpy().astype(np.float64)
        # INVALID_ID (a miss) clamps onto the table's last entry: no surface, reflectivity 0
        gids = np.minimum(res["geometry_ids"].numpy(), len(built["ids"]) - 1)
        normals = res["primitive_normals"].numpy()
        oid = built["ids"][gids]
        refl = built["refl"][gids]
        cos = np.abs(np.einsum("ij,ij->i", normals, rays[:, 3:])).astype(np.float64)
        miss = oid == NO_SURFACE
        if miss.any():
            t[miss] = np.inf
            cos[miss] = 0.0
        if pedestrians and times is not None and self._walkers:
            times = np.asarray(times, dtype=np.float64)
            for pid, walker in self._walkers.items():
                centre = np.tile(walker.position(times), (repeat, 1))
                sel, tp, cp = cast_pedestrian(walker, rays, centre, self.ground_level)
                closer = tp < t[sel]
                idx = sel[closer]
                t[idx] = tp[closer]
                oid[idx] = pid
                refl[idx] = walker.spec.reflectivity
                cos[idx] = cp[closer]
        return Hits(t=t, object_id=oid.astype(np.int32), cos_incidence=cos, reflectivity=refl)

    def _ground_scene(self) -> tuple[Any, float]:
        """A mesh ground on its own (objects stand on it, so it is built before them)."""
        if self._ground_only is None:
            import open3d as o3d

            gv, gf, _ = self._ground_mesh()
            scene = o3d.t.geometry.RaycastingScene()
            _add_triangles(scene, gv, gf)
            self._ground_only = (scene, float(gv[:, 2].max()) + 1.0)
        return self._ground_only

    def _cast_down(
        self, x: np.ndarray, y: np.ndarray, *, which: str = "static", t: float | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(z, object id) of the first surface straight down at (x, y): the scene (with the
        pedestrians at time t) or, `which="ground"`, a mesh ground alone."""
        shape = np.broadcast(x, y).shape
        xf = np.broadcast_to(x, shape).ravel()
        yf = np.broadcast_to(y, shape).ravel()
        if which == "ground":
            scene, z0 = self._ground_scene()
        else:
            z0 = self.build()["z_top"]
        o = np.column_stack([xf, yf, np.full(xf.size, z0)])
        d = np.tile([0.0, 0.0, -1.0], (xf.size, 1))
        if which == "ground":
            res = scene.cast_rays(np.concatenate([o, d], 1).astype(np.float32))
            th = res["t_hit"].numpy().astype(np.float64)
            ids = np.where(np.isfinite(th), GROUND_ID, NO_SURFACE).astype(np.int32)
        else:
            hits = self.cast(o, d, None if t is None else np.full(xf.size, float(t)))
            th, ids = hits.t, hits.object_id
        z = np.where(np.isfinite(th), z0 - th, np.nan)
        return z.reshape(shape), ids.reshape(shape)

    # -- ground truth (drivers.sim.truth) ------------------------------------------------------
    def cast_down(
        self, x: np.ndarray, y: np.ndarray, t: float | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """(z, object id), each the broadcast shape of x and y: the first surface straight down
        at (x, y) (NaN and -1 where there is none), pedestrians at time t (None: left out)."""
        return self._cast_down(x, y, t=t)

    def height_at(self, x: np.ndarray, y: np.ndarray, t: float | None = None) -> np.ndarray:
        """The true top surface under (x, y) in metres (NaN outside the scene); pedestrians are
        included at time `t` (s) and left out when `t` is None."""
        return self._cast_down(np.asarray(x, float), np.asarray(y, float), t=t)[0]

    def ground_truth(
        self,
        origin: tuple[float, float] | np.ndarray,
        cell: float,
        shape: tuple[int, int],
        t: float | None = None,
        *,
        min_height: float | None = None,
    ) -> GroundTruth:
        """The true height field, obstacle cells and object ids on a grid: see
        `drivers.sim.truth.ground_truth`."""
        return _truth.ground_truth(self, origin, cell, shape, t, min_height=min_height)

    def objects_truth(self, t: float | None = None) -> list[dict[str, Any]]:
        """One record per object: see `drivers.sim.truth.objects_truth`."""
        return _truth.objects_truth(self, t)

    def pedestrian_positions(self, times: np.ndarray) -> dict[int, np.ndarray]:
        """{object id: (n, 2) positions} of every pedestrian at `times` (s)."""
        return {pid: w.position(np.asarray(times, float)) for pid, w in self._walkers.items()}
