"""Multi-station registration: clouds of one site taken from several stations → one frame.

Each station's cloud comes in the frame of its initial guess (the pose its range log records:
the planned station, odometry, a 3DTK `.pose`; identity for a bare cloud). The first station is
the datum. The others are registered one after the other to the union of those already placed:
Open3D ICP, point-to-plane or generalised ICP, coarse to fine over three correspondence
distances; with ``global_init`` (no usable guess) FPFH features + RANSAC give the start. The
result per station: the correction T (4 × 4, applied to the guessed cloud), its pose
T · G (G the guess), the ICP fitness and inlier RMSE, and the overlap RMSE against the other
stations before and after.

Open3D is imported when used (DESIGN §1).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from workbench.errors import WorkbenchError
from workbench.geometry import pose_matrix

__all__ = [
    "RegistrationError",
    "StationFit",
    "overlap_rmse",
    "plane_rmse",
    "pose_from_matrix",
    "register_clouds",
]

Method = Literal["point-to-plane", "generalized"]


class RegistrationError(WorkbenchError, ValueError):
    """Registration cannot run (too few points, no overlap); the message names the station."""


def pose_from_matrix(m: np.ndarray) -> np.ndarray:
    """The inverse of `workbench.geometry.pose_matrix`: a (4, 4) rigid transform → our pose (6,)
    (x, y, z, heading, pitch, roll) with eq. (5)'s Rot(z, θ)·Rot(y, −α)·Rot(x, φ') and the roll
    stored as eq. (6) does (sin φ = sin φ'·cos α)."""
    r = np.asarray(m, dtype=np.float64)[:3, :3]
    pitch = math.asin(max(-1.0, min(1.0, float(r[2, 0]))))
    heading = math.atan2(float(r[1, 0]), float(r[0, 0]))
    roll_c = math.atan2(float(r[2, 1]), float(r[2, 2]))
    roll = math.asin(math.sin(roll_c) * math.cos(pitch))
    return np.array([*np.asarray(m, dtype=np.float64)[:3, 3], heading, pitch, roll])


@dataclass
class StationFit:
    """One station's registration (see the module text). Angles in the pose are radians."""

    name: str
    guess: np.ndarray  # (4, 4)
    correction: np.ndarray  # (4, 4)
    fitness: float
    inlier_rmse: float
    overlap_before: float
    rmse_before: float
    overlap_after: float
    rmse_after: float
    method: str
    global_init: bool
    points: int
    plane_rmse_before: float = math.nan
    plane_rmse_after: float = math.nan
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def matrix(self) -> np.ndarray:
        """(4, 4) the station's pose: correction · guess."""
        return self.correction @ self.guess

    @property
    def pose(self) -> np.ndarray:
        return pose_from_matrix(self.matrix)

    def as_dict(self) -> dict[str, Any]:
        p = self.pose
        c = pose_from_matrix(self.correction)
        return {
            "name": self.name,
            "pose": {
                "x": p[0],
                "y": p[1],
                "z": p[2],
                "heading_deg": math.degrees(p[3]),
                "pitch_deg": math.degrees(p[4]),
                "roll_deg": math.degrees(p[5]),
            },
            "matrix": self.matrix.tolist(),
            "guess_matrix": self.guess.tolist(),
            "correction": {
                "translation_m": float(np.linalg.norm(self.correction[:3, 3])),
                "rotation_deg": _angle_deg(self.correction),
                "heading_deg": math.degrees(c[3]),
            },
            "fitness": self.fitness,
            "inlier_rmse_m": self.inlier_rmse,
            "overlap_before": self.overlap_before,
            "rmse_before_m": self.rmse_before,
            "overlap_after": self.overlap_after,
            "rmse_after_m": self.rmse_after,
            "plane_rmse_before_m": self.plane_rmse_before,
            "plane_rmse_after_m": self.plane_rmse_after,
            "method": self.method,
            "global_init": self.global_init,
            "points": self.points,
            **self.extra,
        }


def _angle_deg(m: np.ndarray) -> float:
    c = (float(np.trace(np.asarray(m)[:3, :3])) - 1.0) / 2.0
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))


def _pcd(points: np.ndarray):
    import open3d as o3d

    pc = o3d.geometry.PointCloud()
    pts = np.asarray(points, dtype=np.float64)
    pc.points = o3d.utility.Vector3dVector(pts[np.isfinite(pts).all(axis=1)])
    return pc


def _down(points: np.ndarray, voxel: float):
    import open3d as o3d

    pc = _pcd(points).voxel_down_sample(voxel)
    pc.estimate_normals(o3d.geometry.KDTreeSearchParamHybrid(radius=2.5 * voxel, max_nn=30))
    return pc


def overlap_rmse(
    source: np.ndarray, target: np.ndarray, max_distance: float, transform: np.ndarray | None = None
) -> tuple[float, float]:
    """(overlap, RMSE): the share of `source` points (after `transform`) within `max_distance`
    of `target`, and the RMSE of their nearest-neighbour distances (Open3D
    `evaluate_registration`'s fitness and inlier RMSE)."""
    import open3d as o3d

    res = o3d.pipelines.registration.evaluate_registration(
        _pcd(source), _pcd(target), max_distance, np.eye(4) if transform is None else transform
    )
    return float(res.fitness), float(res.inlier_rmse) if res.fitness > 0 else math.nan


def plane_rmse(source: np.ndarray, target: np.ndarray, max_distance: float) -> float:
    """RMSE of the point-to-plane distances |n·(p − q)| of the `source` points p whose nearest
    `target` point q lies within `max_distance` (n: the target's normal at q, from its 20
    nearest neighbours): the alignment error without the sampling spacing of the clouds."""
    import open3d as o3d
    from scipy.spatial import cKDTree

    tgt = _pcd(target)
    if len(tgt.points) < 3 or len(source) == 0:
        return math.nan
    tgt.estimate_normals(o3d.geometry.KDTreeSearchParamKNN(knn=20))
    q = np.asarray(tgt.points)
    normals = np.asarray(tgt.normals)
    dist, idx = cKDTree(q).query(np.asarray(source, np.float64), distance_upper_bound=max_distance)
    ok = np.isfinite(dist)
    if not ok.any():
        return math.nan
    d = np.einsum("ij,ij->i", source[ok] - q[idx[ok]], normals[idx[ok]])
    return float(np.sqrt(np.mean(d * d)))


def _global(src, dst, voxel: float) -> np.ndarray:
    import open3d as o3d

    reg = o3d.pipelines.registration
    o3d.utility.random.seed(20050622)  # RANSAC draws: the same result on every run
    feats = []
    for pc in (src, dst):
        feats.append(
            reg.compute_fpfh_feature(
                pc, o3d.geometry.KDTreeSearchParamHybrid(radius=5.0 * voxel, max_nn=100)
            )
        )
    dist = 1.5 * voxel
    res = reg.registration_ransac_based_on_feature_matching(
        src,
        dst,
        feats[0],
        feats[1],
        True,
        dist,
        reg.TransformationEstimationPointToPoint(False),
        3,
        [
            reg.CorrespondenceCheckerBasedOnEdgeLength(0.9),
            reg.CorrespondenceCheckerBasedOnDistance(dist),
        ],
        reg.RANSACConvergenceCriteria(400_000, 0.999),
    )
    return np.asarray(res.transformation)


def _icp(src, dst, init: np.ndarray, voxel: float, method: Method, start: float):
    import open3d as o3d

    reg = o3d.pipelines.registration
    transform = np.asarray(init, dtype=np.float64)
    result = None
    for scale in (start, start / 2.0, 1.5 * voxel):
        dist = max(scale, 1.5 * voxel)
        crit = reg.ICPConvergenceCriteria(
            relative_fitness=1e-7, relative_rmse=1e-7, max_iteration=60
        )
        if method == "generalized":
            result = reg.registration_generalized_icp(
                src, dst, dist, transform, reg.TransformationEstimationForGeneralizedICP(), crit
            )
        else:
            result = reg.registration_icp(
                src, dst, dist, transform, reg.TransformationEstimationPointToPlane(), crit
            )
        transform = np.asarray(result.transformation)
    return transform, result


def register_clouds(
    clouds: Sequence[np.ndarray],
    guesses: Sequence[np.ndarray] | None = None,
    *,
    names: Sequence[str] | None = None,
    voxel: float = 0.05,
    method: Method = "point-to-plane",
    global_init: bool = False,
    max_correspondence: float | None = None,
    overlap_distance: float | None = None,
) -> list[StationFit]:
    """Register station clouds (each (n, 3) in its guessed frame) to the first one.

    Parameters
    ----------
    clouds : the stations' points, metres, already moved by their guesses.
    guesses : (4, 4) guess of each station's pose (only for reporting the pose T·G; default I).
    voxel : down-sampling voxel for registration (m); the final ICP distance is 1.5 voxels.
    method : "point-to-plane" (Open3D `registration_icp`) or "generalized" (G-ICP).
    global_init : start from FPFH + RANSAC instead of the guess.
    max_correspondence : the first ICP distance (default 6 voxels; 3 after a global start).
    overlap_distance : distance for the overlap RMSE before/after, on the full clouds
        (default 2 voxels).
    """
    if method not in ("point-to-plane", "generalized"):
        msg = f"register: method must be 'point-to-plane' or 'generalized', got {method!r}"
        raise RegistrationError(msg)
    if not clouds:
        msg = "register: no clouds"
        raise RegistrationError(msg)
    n = len(clouds)
    names = list(names) if names is not None else [f"station-{k + 1}" for k in range(n)]
    guesses = [np.eye(4) if g is None else np.asarray(g, float) for g in (guesses or [None] * n)]
    overlap_d = overlap_distance or 2.0 * voxel
    downs = []
    for name, pts in zip(names, clouds, strict=True):
        d = _down(pts, voxel)
        if len(d.points) < 10:
            msg = f"register: {name} has {len(d.points)} points after a {voxel} m voxel grid"
            raise RegistrationError(msg)
        downs.append(d)
    placed = np.asarray(downs[0].points)
    fits = [
        StationFit(
            names[0],
            guesses[0],
            np.eye(4),
            1.0,
            0.0,
            1.0,
            0.0,
            1.0,
            0.0,
            "datum",
            False,
            len(downs[0].points),
        )
    ]
    corrections = [np.eye(4)]
    for k in range(1, n):
        src = downs[k]
        dst = _down(placed, voxel)
        init = np.eye(4)
        if global_init:
            init = _global(src, dst, voxel)
        start = max_correspondence or (3.0 if global_init else 6.0) * voxel
        transform, result = _icp(src, dst, init, voxel, method, start)
        src_pts = np.asarray(src.points)
        before = overlap_rmse(src_pts, placed, overlap_d)
        after = overlap_rmse(src_pts, placed, overlap_d, transform)
        fits.append(
            StationFit(
                names[k],
                guesses[k],
                transform,
                float(result.fitness),
                float(result.inlier_rmse),
                before[0],
                before[1],
                after[0],
                after[1],
                method,
                global_init,
                len(src.points),
            )
        )
        corrections.append(transform)
        moved = src_pts @ transform[:3, :3].T + transform[:3, 3]
        placed = np.concatenate([placed, moved])
    # the final overlap of every station against all the others, all corrections applied, on
    # the full clouds (a voxel grid's own spacing would hide the alignment)
    raw = [np.asarray(c, np.float64)[np.isfinite(c).all(axis=1)] for c in clouds]
    final = [transform_points(p, c) for p, c in zip(raw, corrections, strict=True)]
    for k, fit in enumerate(fits):
        if n < 2:
            break
        others_before = np.concatenate([p for j, p in enumerate(raw) if j != k])
        others_after = np.concatenate([p for j, p in enumerate(final) if j != k])
        fit.overlap_before, fit.rmse_before = overlap_rmse(raw[k], others_before, overlap_d)
        fit.overlap_after, fit.rmse_after = overlap_rmse(final[k], others_after, overlap_d)
        fit.plane_rmse_before = plane_rmse(raw[k], others_before, overlap_d)
        fit.plane_rmse_after = plane_rmse(final[k], others_after, overlap_d)
    return fits


def transform_points(points: np.ndarray, m: np.ndarray) -> np.ndarray:
    """(n, 3) points moved by the (4, 4) transform `m`."""
    return np.asarray(points, np.float64) @ np.asarray(m)[:3, :3].T + np.asarray(m)[:3, 3]


def guess_matrix(pose: np.ndarray | None) -> np.ndarray:
    """(4, 4) of a (6,) pose (eq. 5), identity for None."""
    return np.eye(4) if pose is None else pose_matrix(np.asarray(pose, dtype=np.float64))
