"""Cameras: fixed presets framed on the data's robust bounds, so the same input gives the same
picture byte for byte, and a few far impulse-noise points do not shrink the scene to a dot."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = ["DEFAULT_SIZE", "VIEWS", "Camera", "bounds", "camera_for", "cell_pixels"]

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
        raise ValueError(msg)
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
    dist = radius / np.sin(np.deg2rad(fov / 2)) * 0.92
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
