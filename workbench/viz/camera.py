"""Cameras: fixed presets framed on the data's robust bounds, so the same input gives the same
picture byte for byte, and a few far impulse-noise points do not shrink the scene to a dot."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from workbench.errors import InputError

__all__ = [
    "DEFAULT_SIZE",
    "VIEWS",
    "Camera",
    "bounds",
    "camera_for",
    "cell_pixels",
    "nice_step",
    "project",
]

#: camera presets: (azimuth °, elevation °) of the eye around the data, or 'top' (orthographic)
VIEWS = {
    "iso": (-60.0, 35.0),
    "front": (180.0, 12.0),  # from behind the scanner, looking along +x
    "side": (-90.0, 12.0),  # from −y, looking along +y
    "oblique": (-120.0, 50.0),
    "top": None,
}
DEFAULT_SIZE = (1024, 768)


@dataclass(frozen=True)
class Camera:
    """Where the eye is, what it looks at, and the projection (perspective, or ortho for top)."""

    centre: np.ndarray
    eye: np.ndarray
    up: np.ndarray
    fov_deg: float
    ortho: tuple[float, float, float, float] | None  # left, right, bottom, top (top view)
    azim: float
    elev: float


def bounds(xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Robust bounds: 0.5–99.5 percentiles, so a few far impulse-noise points do not shrink the
    scene to a dot."""
    if xyz.shape[0] > 200:
        lo, hi = np.percentile(xyz, [0.5, 99.5], axis=0)
    else:
        lo, hi = xyz.min(axis=0), xyz.max(axis=0)
    return lo, hi


def camera_for(xyz: np.ndarray, view: str, size: tuple[int, int]) -> Camera:
    """The fixed camera of preset `view` for points `xyz` (n, 3) m."""
    if view not in VIEWS:
        msg = f"view must be one of {', '.join(VIEWS)}, got {view!r}"
        raise InputError(msg)
    lo, hi = bounds(xyz)
    centre = (lo + hi) / 2
    half = np.maximum((hi - lo) / 2, 1e-3)
    aspect = size[0] / size[1]
    if VIEWS[view] is None:
        hx, hy = half[0] * 1.08, half[1] * 1.08
        if hx / hy < aspect:
            hx = hy * aspect
        else:
            hy = hx / aspect
        eye = centre + np.array([0.0, 0.0, 2 * float(np.linalg.norm(half)) + 1.0])
        return Camera(centre, eye, np.array([0.0, 1.0, 0.0]), 0.0, (-hx, hx, -hy, hy), -90.0, 90.0)
    azim, elev = VIEWS[view]
    a, e = np.deg2rad(azim), np.deg2rad(elev)
    direction = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
    radius = float(np.linalg.norm(half))
    fov = 40.0
    # the bounding sphere inside the narrower of the two fields of view
    half_fov = np.deg2rad(fov / 2)
    if aspect < 1:
        half_fov = np.arctan(np.tan(half_fov) * aspect)
    dist = radius / np.sin(half_fov) * 0.97
    return Camera(
        centre, centre + dist * direction, np.array([0.0, 0.0, 1.0]), fov, None, azim, elev
    )


def cell_pixels(camera: Camera, size: tuple[int, int], cell: float) -> float:
    """Point size (px) that covers one map cell at the scene's centre."""
    if camera.ortho is not None:
        left, right, _, _ = camera.ortho
        px_per_m = size[0] / (right - left)
    else:
        focal = (size[1] / 2) / np.tan(np.deg2rad(camera.fov_deg / 2))
        px_per_m = focal / float(np.linalg.norm(camera.eye - camera.centre))
    return float(max(1.0, np.ceil(1.5 * cell * px_per_m)))


def project(camera: Camera, size: tuple[int, int], xyz: np.ndarray) -> np.ndarray:
    """(n, 2) pixel (u right, v down) of world points `xyz` (n, 3) in a (width, height) picture
    drawn by Open3D with `camera` (vertical field of view; orthographic for the top view).
    Points behind the eye get NaN."""
    xyz = np.atleast_2d(np.asarray(xyz, np.float64))
    w, h = size
    if camera.ortho is not None:
        left, right, bottom, top = camera.ortho
        u = (xyz[:, 0] - camera.centre[0] - left) / (right - left) * w
        v = (camera.centre[1] + top - xyz[:, 1]) / (top - bottom) * h
        return np.column_stack([u, v]) - 0.5
    forward = camera.centre - camera.eye
    forward /= np.linalg.norm(forward)
    right_v = np.cross(forward, camera.up)
    right_v /= np.linalg.norm(right_v)
    up_v = np.cross(right_v, forward)
    focal = (h / 2) / np.tan(np.deg2rad(camera.fov_deg / 2))
    d = xyz - camera.eye
    depth = d @ forward
    with np.errstate(divide="ignore", invalid="ignore"):
        u = w / 2 + focal * (d @ right_v) / depth
        v = h / 2 - focal * (d @ up_v) / depth
    uv = np.column_stack([u, v]) - 0.5
    uv[depth <= 0] = np.nan
    return uv


def nice_step(span: float, max_intervals: int = 8) -> float:
    """The smallest 1-2-5 × 10^k step (m) that cuts `span` into at most `max_intervals`."""
    span = max(float(span), 1e-6)
    k = np.floor(np.log10(span / max_intervals))
    for m in (1.0, 2.0, 5.0, 10.0):
        step = m * 10.0**k
        if span / step <= max_intervals:
            return float(step)
    return float(10.0 ** (k + 1))
