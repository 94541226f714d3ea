"""Operations on clouds before they are written: map classes, voxel down-sampling, normals.

A cloud is a dict of per-point fields `{name: (n_points,) array}` with at least `x y z` (metres,
world frame of eq. 5), as `workbench.cloud.block_to_cloud` makes it (`workbench.io.cloud_fields`).
The formats have a module each: PLY `workbench.io.ply`, PCD `workbench.io.pcd`, LAS
`workbench.io.las`; their readers and writers are re-exported here for the old import path.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from workbench.io.cloud_fields import CloudFileError, check_cloud, finite_cloud, xyz_of
from workbench.io.las import LAS_CLASSIFICATION, LAS_REMOVED, read_las, write_las
from workbench.io.pcd import read_pcd, write_pcd

__all__ = [
    "LAS_CLASSIFICATION",
    "LAS_REMOVED",
    "POINT_CLASSES",
    "CloudFileError",
    "classify_points",
    "estimate_normals",
    "finite_cloud",
    "read_las",
    "read_pcd",
    "voxel_downsample",
    "write_las",
    "write_pcd",
]

#: per-point `class` field: where the point fell on the obstacle map (eq. 13)
POINT_CLASSES = {0: "unknown", 1: "ground", 2: "obstacle"}


# --------------------------------------------------------------------------- classification


def classify_points(cloud: dict[str, np.ndarray], layers: Any) -> tuple[np.ndarray, np.ndarray]:
    """The obstacle-map class of every point: the memory (eq. 13) of the cell it falls in.

    Parameters
    ----------
    cloud : dict of (n_points,) arrays with x, y (metres, world).
    layers : `workbench.maps.layers.MapLayers` with a `memory` layer.

    Returns
    -------
    point_class : (n_points,) uint8 — 0 unknown (outside the map or unknown cell), 1 ground
        (memory 0), 2 obstacle (memory ≥ 1); see POINT_CLASSES.
    obstacle : (n_points,) int32 — id of the segmented obstacle whose cells hold the point, 0 none.
    """
    from workbench.io.obstacles import obstacle_label_grid

    if "memory" not in layers.layers:
        msg = "classify_points: the map has no 'memory' layer"
        raise CloudFileError(msg)
    memory = layers.layers["memory"]
    n_x, n_y = memory.shape
    m = np.floor((np.asarray(cloud["x"], np.float64) - layers.origin[0]) / layers.cell)
    n = np.floor((np.asarray(cloud["y"], np.float64) - layers.origin[1]) / layers.cell)
    inside = (m >= 0) & (m < n_x) & (n >= 0) & (n < n_y)
    mi, ni = m[inside].astype(np.intp), n[inside].astype(np.intp)
    cell_memory = memory[mi, ni]
    point_class = np.zeros(m.size, np.uint8)
    point_class[inside] = np.where(cell_memory < 0, 0, np.where(cell_memory == 0, 1, 2))
    obstacle = np.zeros(m.size, np.int32)
    obstacle[inside] = obstacle_label_grid(layers)[mi, ni]
    return point_class, obstacle


# --------------------------------------------------------------------------- down-sampling, normals


def voxel_downsample(
    cloud: dict[str, np.ndarray], voxel: float
) -> tuple[dict[str, np.ndarray], np.ndarray]:
    """One point per occupied voxel of edge `voxel` metres (a grid anchored at the world origin).

    The point's x y z are the mean of the voxel's points; every other field is taken from the
    reading nearest that mean, so time, range, beam and scan still name a real reading. A point
    with a NaN or inf coordinate is in no voxel (dropped).

    Returns the reduced cloud and `index` (n_voxels,) int64, the reading each point came from.
    """
    n = check_cloud(cloud, "voxel_downsample")
    if not voxel > 0:
        msg = f"voxel_downsample: voxel must be > 0 m, got {voxel!r}"
        raise CloudFileError(msg)
    xyz = xyz_of(cloud)
    finite = np.flatnonzero(np.isfinite(xyz).all(axis=1))
    if finite.size < n:  # a NaN point is in no voxel
        reduced, index = voxel_downsample(
            {k: np.asarray(v)[finite] for k, v in cloud.items()}, voxel
        )
        return reduced, finite[index].astype(np.int64)
    if n == 0:
        return {k: np.asarray(v)[:0] for k, v in cloud.items()}, np.zeros(0, np.int64)
    keys = np.floor(xyz / voxel).astype(np.int64)
    _, inverse, counts = np.unique(keys, axis=0, return_inverse=True, return_counts=True)
    inverse = inverse.ravel()
    n_vox = counts.size
    sums = np.zeros((n_vox, 3))
    np.add.at(sums, inverse, xyz)
    centroid = sums / counts[:, None]
    dist = np.linalg.norm(xyz - centroid[inverse], axis=1)
    # nearest reading per voxel: sort by (voxel, distance, index) and take the first of each
    order = np.lexsort((np.arange(n), dist, inverse))
    first = np.ones(n, bool)
    first[1:] = inverse[order][1:] != inverse[order][:-1]
    index = order[first]
    index = index[np.argsort(inverse[index])]
    out = {k: np.asarray(v)[index] for k, v in cloud.items()}
    out["x"], out["y"], out["z"] = centroid[:, 0], centroid[:, 1], centroid[:, 2]
    return out, index.astype(np.int64)


def estimate_normals(
    cloud: dict[str, np.ndarray],
    *,
    radius: float = 0.1,
    max_nn: int = 30,
    viewpoint: tuple[float, float, float] | None = None,
) -> dict[str, np.ndarray]:
    """Add unit normals `nx ny nz` (float32) from Open3D's hybrid KD-tree PCA.

    Normals point towards `viewpoint` (world metres, e.g. the scanner of a survey) when given,
    else upwards (+z), so a ground cloud's normals all face the sky. A point with a non-finite
    coordinate gets a NaN normal (Open3D never sees it).
    """
    import open3d as o3d

    from workbench.io.o3d import normals_of, to_pointcloud

    n = check_cloud(cloud, "estimate_normals")
    xyz = xyz_of(cloud)
    finite = np.isfinite(xyz).all(axis=1)
    pcd = to_pointcloud(xyz[finite])
    pcd.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=radius, max_nn=max_nn))
    if viewpoint is not None:
        pcd.orient_normals_towards_camera_location(np.asarray(viewpoint, np.float64))
    else:
        pcd.orient_normals_to_align_with_direction(np.array([0.0, 0.0, 1.0]))
    normals = np.full((n, 3), np.nan, np.float32)
    normals[finite] = normals_of(pcd)
    out = dict(cloud)
    out["nx"], out["ny"], out["nz"] = normals[:, 0], normals[:, 1], normals[:, 2]
    return out
