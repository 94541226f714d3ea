"""Scene meshes: the ground (a regular grid, a triangulation around holes with their pits, or a
mesh file) and the static objects (trimesh primitives), as vertex and face arrays.

Nothing here ray casts: `drivers.sim.raycast` loads these arrays into Open3D. Heights come from
a `ground_level(x, y)` callable (the scene's intact ground), so an object stands on the lowest
ground under its footprint and a pit's rim follows the ground around it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path

import numpy as np

from drivers.sim.spec import (
    MESH_SUFFIXES,
    BoxSpec,
    CylinderSpec,
    GroundConfig,
    HoleSpec,
    ObjectSpec,
    RampSpec,
    SphereSpec,
    WallSpec,
    _rot2,
    rect_corners,
)
from workbench.schema import ConfigError

__all__ = [
    "GroundLevel",
    "ground_mesh",
    "inside_rect",
    "object_base",
    "object_mesh",
    "read_mesh",
    "rect_boundary",
    "transform",
]

#: the intact ground under (x, y), metres, the broadcast shape of x and y
GroundLevel = Callable[[np.ndarray, np.ndarray], np.ndarray]
#: ground vertices (m, 3), faces (k, 3), and per hole (object id, pit vertices, pit faces)
GroundMesh = tuple[np.ndarray, np.ndarray, list[tuple[int, np.ndarray, np.ndarray]]]


def transform(x: float, y: float, z: float, yaw: float = 0.0) -> np.ndarray:
    """4 × 4: a turn by `yaw` (rad) about z, then a translation to (x, y, z)."""
    m = np.eye(4)
    m[:2, :2] = _rot2(yaw)
    m[:3, 3] = (x, y, z)
    return m


def inside_rect(
    xy: np.ndarray,
    center: tuple[float, float],
    length: float,
    width: float,
    yaw: float,
    grow: float = 0.0,
) -> np.ndarray:
    """(n,) bool: the points (n, 2) strictly inside the rectangle grown by `grow` on each side."""
    local = (xy - np.asarray(center)) @ _rot2(yaw)
    return (np.abs(local[:, 0]) < length / 2 + grow) & (np.abs(local[:, 1]) < width / 2 + grow)


def rect_boundary(
    center: tuple[float, float], length: float, width: float, yaw: float, spacing: float
) -> np.ndarray:
    """Points around a rectangle's boundary, counter-clockwise, corners included, closed=False."""
    corners = rect_corners(center, length, width, yaw)
    pts = []
    for a, b in zip(corners, np.roll(corners, -1, axis=0), strict=True):
        n = max(1, math.ceil(math.dist(a, b) / spacing))
        s = np.arange(n) / n
        pts.append(a + s[:, None] * (b - a))
    return np.concatenate(pts)


def read_mesh(
    path: Path, *, source: str, key: str = "ground.mesh"
) -> tuple[np.ndarray, np.ndarray]:
    """Vertices (m, 3) float64 and faces (k, 3) int64 of a mesh file trimesh reads (`.ply`,
    `.obj`, `.stl`, `.glb`, `.gltf`, `.off`; glTF's +Y up turned to the scene's Z up); anything else is a ConfigError naming `source`."""
    import trimesh

    if path.suffix.lower() not in MESH_SUFFIXES:
        raise ConfigError(
            source,
            key,
            f"{str(path)!r} is not a mesh file: the suffix must be one of {', '.join(MESH_SUFFIXES)}",
        )
    try:
        mesh = trimesh.load(path, force="mesh")
    except Exception as err:  # trimesh's parsers raise anything (IndexError, KeyError, ...)
        raise ConfigError(source, key, f"cannot read {str(path)!r}: {err}") from err
    verts = np.asarray(getattr(mesh, "vertices", np.empty((0, 3))), float).reshape(-1, 3)
    if path.suffix.lower() in (".glb", ".gltf"):
        verts = np.column_stack([verts[:, 0], -verts[:, 2], verts[:, 1]])  # glTF +Y up → Z up
    faces = np.asarray(getattr(mesh, "faces", np.empty((0, 3))), np.int64).reshape(-1, 3)
    if len(faces) == 0 or not np.isfinite(verts).all():
        raise ConfigError(
            source, key, f"{str(path)!r} holds no triangles or has non-finite vertices"
        )
    return verts, faces


def object_base(o: ObjectSpec, ground_level: GroundLevel) -> float:
    """Lowest intact-ground height under the object's footprint, plus its `z` offset."""
    if isinstance(o, WallSpec):
        pts = np.array([o.start, o.end, np.add(o.start, o.end) / 2])
    elif isinstance(o, BoxSpec | RampSpec):
        pts = np.vstack(
            [rect_corners(o.center, o.size[0], o.size[1], math.radians(o.yaw_deg)), o.center]
        )
    elif isinstance(o, CylinderSpec | SphereSpec):
        r = o.radius
        pts = np.asarray(o.center) + np.array([[0, 0], [r, 0], [-r, 0], [0, r], [0, -r]])
    else:
        pts = np.array([o.center])
    base = float(np.min(ground_level(pts[:, 0], pts[:, 1])))
    return base + float(getattr(o, "z", 0.0))


def object_mesh(o: ObjectSpec, base: float):  # -> trimesh.Trimesh
    """The static object `o` standing at height `base` (see `object_base`)."""
    import trimesh

    if isinstance(o, BoxSpec):  # and StepSpec
        L, W, H = o.size
        return trimesh.creation.box(
            extents=(L, W, H),
            transform=transform(o.center[0], o.center[1], base + H / 2, math.radians(o.yaw_deg)),
        )
    if isinstance(o, CylinderSpec):
        return trimesh.creation.cylinder(
            radius=o.radius,
            height=o.height,
            sections=48,
            transform=transform(o.center[0], o.center[1], base + o.height / 2),
        )
    if isinstance(o, SphereSpec):
        m = trimesh.creation.icosphere(subdivisions=3, radius=o.radius)
        m.apply_translation((o.center[0], o.center[1], base + o.radius))
        return m
    if isinstance(o, RampSpec):
        L, W, H = o.size
        v = np.array(
            [[-L / 2, -W / 2, 0], [L / 2, -W / 2, 0], [L / 2, W / 2, 0], [-L / 2, W / 2, 0],
             [L / 2, -W / 2, H], [L / 2, W / 2, H]]
        )  # fmt: skip
        f = np.array(
            [[0, 2, 1], [0, 3, 2], [0, 1, 4], [3, 5, 2], [1, 2, 5], [1, 5, 4], [0, 4, 5], [0, 5, 3]]
        )
        m = trimesh.Trimesh(vertices=v, faces=f, process=False)
        m.apply_transform(transform(o.center[0], o.center[1], base, math.radians(o.yaw_deg)))
        return m
    if isinstance(o, WallSpec):
        (xa, ya), (xb, yb) = o.start, o.end
        length = math.dist(o.start, o.end)
        yaw = math.atan2(yb - ya, xb - xa)
        return trimesh.creation.box(
            extents=(length + o.thickness, o.thickness, o.height),
            transform=transform((xa + xb) / 2, (ya + yb) / 2, base + o.height / 2, yaw),
        )
    msg = f"no static mesh for {o.kind}"
    raise TypeError(msg)


def ground_mesh(
    ground: GroundConfig,
    objects: tuple[ObjectSpec, ...],
    ground_level: GroundLevel,
    *,
    base_dir: Path,
    source: str,
) -> GroundMesh:
    """Ground vertices (m, 3), faces (k, 3) and, per hole, (object id, pit vertices, faces).

    A mesh ground is read from `base_dir / ground.mesh`; a flat ground is two triangles (a
    0.5 m grid when it has holes); a height field a grid every `cell_m`. Holes are cut by a
    Delaunay triangulation of the grid points outside them and points along their rims.
    """
    g = ground
    x0, x1, y0, y1 = g.extent
    holes = [(k + 1, o) for k, o in enumerate(objects) if isinstance(o, HoleSpec)]
    if g.kind == "mesh":
        verts, faces = read_mesh((base_dir / g.mesh).resolve(), source=source)
        return verts, faces, []
    if g.kind == "heightfield":
        cell = g.cell_m
    elif holes:
        cell = 0.5  # a flat ground only needs vertices around its holes
    else:
        cell = max(x1 - x0, y1 - y0)  # two triangles
    nx = max(2, math.ceil((x1 - x0) / cell) + 1)
    ny = max(2, math.ceil((y1 - y0) / cell) + 1)
    gx, gy = np.meshgrid(np.linspace(x0, x1, nx), np.linspace(y0, y1, ny), indexing="ij")
    grid = np.stack([gx.ravel(), gy.ravel()], axis=1)
    pits = []
    if not holes:
        # a regular grid: two triangles per cell
        idx = np.arange(nx * ny).reshape(nx, ny)
        a, b, c, d = idx[:-1, :-1], idx[1:, :-1], idx[1:, 1:], idx[:-1, 1:]
        faces = np.concatenate(
            [np.stack([a, b, c], -1).reshape(-1, 3), np.stack([a, c, d], -1).reshape(-1, 3)]
        )
        pts2 = grid
    else:
        from scipy.spatial import Delaunay

        spacing = min(0.05, cell / 2)
        boundary = []
        keep = np.ones(len(grid), bool)
        for _, h in holes:
            yaw = math.radians(h.yaw_deg)
            keep &= ~inside_rect(grid, h.center, h.size[0], h.size[1], yaw, grow=spacing)
            boundary.append(rect_boundary(h.center, h.size[0], h.size[1], yaw, spacing))
        pts2 = np.vstack([grid[keep], *boundary])
        tri = Delaunay(pts2)
        faces = tri.simplices.astype(np.int64)
        centroids = pts2[faces].mean(axis=1)
        inside = np.zeros(len(faces), bool)
        for _, h in holes:
            inside |= inside_rect(
                centroids, h.center, h.size[0], h.size[1], math.radians(h.yaw_deg)
            )
        faces = faces[~inside]
        for (oid, h), ring in zip(holes, boundary, strict=True):
            top = ground_level(ring[:, 0], ring[:, 1])
            floor = float(ground_level(np.array(h.center[0]), np.array(h.center[1]))) - h.size[2]
            n = len(ring)
            verts = np.vstack(
                [np.column_stack([ring, top]), np.column_stack([ring, np.full(n, floor)])]
            )
            i = np.arange(n)
            j = (i + 1) % n
            walls = np.concatenate([np.stack([i, j, j + n], 1), np.stack([i, j + n, i + n], 1)])
            corners = rect_corners(h.center, h.size[0], h.size[1], math.radians(h.yaw_deg))
            k0 = len(verts)
            verts = np.vstack([verts, np.column_stack([corners, np.full(4, floor)])])
            floor_faces = np.array([[k0, k0 + 1, k0 + 2], [k0, k0 + 2, k0 + 3]])
            pits.append((oid, verts, np.vstack([walls, floor_faces])))
    z = ground_level(pts2[:, 0], pts2[:, 1])
    if not np.isfinite(z).all():
        i = int(np.flatnonzero(~np.isfinite(z))[0])
        raise ConfigError(
            source,
            "ground.formula",
            f"{g.formula!r} is not finite at x = {pts2[i, 0]:g}, y = {pts2[i, 1]:g}",
        )
    return np.column_stack([pts2, z]), faces, pits
