"""The one numpy ⇄ Open3D adapter: points, colours, normals and triangle meshes.

Open3D is imported inside each function, so importing this module costs nothing. Open3D crashes
(segfaults) or hangs on NaN/inf coordinates, so `to_pointcloud` and `to_trianglemesh` refuse them
with a `NonFiniteError`; callers drop non-finite points first with
`workbench.io.cloud_fields.finite_cloud`, which says how many went.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from workbench.io.errors import FormatError

__all__ = [
    "NonFiniteError",
    "mesh_arrays",
    "normals_of",
    "points_of",
    "set_points",
    "set_trianglemesh",
    "to_pointcloud",
    "to_trianglemesh",
]


class NonFiniteError(FormatError):
    """NaN or inf coordinates on their way into Open3D (which would crash on them)."""


def _check_finite(values: np.ndarray, what: str) -> None:
    if values.size and not np.isfinite(values).all():
        bad = int((~np.isfinite(values).all(axis=1)).sum())
        msg = f"{bad} {what} have a NaN or inf coordinate (Open3D would crash): drop them first"
        raise NonFiniteError(msg, field=what)


def to_pointcloud(
    xyz: np.ndarray, colors: np.ndarray | None = None, normals: np.ndarray | None = None
) -> Any:
    """An `open3d.geometry.PointCloud` of `xyz` (n, 3) m, colours (n, 3) in [0, 1], normals (n, 3).

    Raises NonFiniteError when a coordinate is NaN or inf.
    """
    import open3d as o3d

    xyz = np.ascontiguousarray(xyz, dtype=np.float64).reshape(-1, 3)
    _check_finite(xyz, "points")
    pcd = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(xyz))
    if colors is not None:
        pcd.colors = o3d.utility.Vector3dVector(np.ascontiguousarray(colors, np.float64))
    if normals is not None:
        pcd.normals = o3d.utility.Vector3dVector(np.ascontiguousarray(normals, np.float64))
    return pcd


def set_points(pcd: Any, xyz: np.ndarray, colors: np.ndarray | None = None) -> Any:
    """Replace the points (and colours) of an existing PointCloud in place (a viewer's redraw)."""
    import open3d as o3d

    xyz = np.ascontiguousarray(xyz, dtype=np.float64).reshape(-1, 3)
    _check_finite(xyz, "points")
    pcd.points = o3d.utility.Vector3dVector(xyz)
    if colors is not None:
        pcd.colors = o3d.utility.Vector3dVector(np.ascontiguousarray(colors, np.float64))
    return pcd


def points_of(pcd: Any) -> np.ndarray:
    """(n, 3) float64 copy of a PointCloud's points."""
    return np.array(pcd.points, dtype=np.float64).reshape(-1, 3)


def normals_of(pcd: Any) -> np.ndarray:
    """(n, 3) float64 copy of a PointCloud's normals (empty when it has none)."""
    return np.array(pcd.normals, dtype=np.float64).reshape(-1, 3)


def to_trianglemesh(
    vertices: np.ndarray, faces: np.ndarray, vertex_colors: np.ndarray | None = None
) -> Any:
    """An `open3d.geometry.TriangleMesh` of vertices (n, 3) m, faces (k, 3) and colours in [0, 1]."""
    import open3d as o3d

    return set_trianglemesh(o3d.geometry.TriangleMesh(), vertices, faces, vertex_colors)


def set_trianglemesh(
    mesh: Any, vertices: np.ndarray, faces: np.ndarray, vertex_colors: np.ndarray | None = None
) -> Any:
    """Replace the vertices, triangles (and colours) of an existing TriangleMesh in place."""
    import open3d as o3d

    vertices = np.ascontiguousarray(vertices, dtype=np.float64).reshape(-1, 3)
    _check_finite(vertices, "vertices")
    mesh.vertices = o3d.utility.Vector3dVector(vertices)
    mesh.triangles = o3d.utility.Vector3iVector(
        np.ascontiguousarray(faces, np.int32).reshape(-1, 3)
    )
    if vertex_colors is not None:
        mesh.vertex_colors = o3d.utility.Vector3dVector(
            np.ascontiguousarray(vertex_colors, np.float64)
        )
    return mesh


def mesh_arrays(mesh: Any) -> tuple[np.ndarray, np.ndarray]:
    """(vertices (n, 3) float64, faces (k, 3) int64) of an Open3D TriangleMesh."""
    vertices = np.array(mesh.vertices, dtype=np.float64).reshape(-1, 3)
    faces = np.array(mesh.triangles, dtype=np.int64).reshape(-1, 3)
    return vertices, faces
