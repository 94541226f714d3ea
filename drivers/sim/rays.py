"""The LMS291's beams in the world: `beam_rays` places each beam (eq. 1–3 in the turret, then the
robot pose of eq. 5–6) at its own time: the scan centre, the unit direction and the two footprint
axes the beam model (`drivers.sim.beam`) spreads its sub-rays along.
"""

from __future__ import annotations

import numpy as np

from workbench.geometry import Mount, pose_matrix

__all__ = ["beam_rays"]


def beam_rays(
    angles: np.ndarray, pan: np.ndarray, tilt: np.ndarray, pose: np.ndarray, mount: Mount
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """World origin, direction and footprint axes of each beam (eq. 2–3 then 5–6).

    Parameters
    ----------
    angles, pan, tilt : (n,) float — radians (tilt < 0 looks down).
    pose : (n, 6) float — robot pose per beam.

    Returns
    -------
    origins, directions, across, normal : (n, 3) float64 — the scan centre O2, the unit beam
        direction, the unit in-plane perpendicular (direction of increasing λ) and the scan
        plane's normal, all in the world frame.
    """
    lam = np.asarray(angles, dtype=np.float64)
    gh = np.asarray(pan, dtype=np.float64)
    gp = -np.asarray(tilt, dtype=np.float64)
    cl, sl, cp, sp, ch, sh = (
        np.cos(lam),
        np.sin(lam),
        np.cos(gp),
        np.sin(gp),
        np.cos(gh),
        np.sin(gh),
    )
    d = np.stack([cl * cp * ch - sl * sh, cl * cp * sh + sl * ch, -cl * sp], axis=-1)
    e1 = np.stack([-sl * cp * ch - cl * sh, -sl * cp * sh + cl * ch, sl * sp], axis=-1)
    e2 = np.stack([sp * ch, sp * sh, cp], axis=-1)
    o = (
        mount.d2 * np.stack([cp * ch, cp * sh, -sp], axis=-1)
        + mount.d1 * e2
        + np.array([0.0, 0.0, mount.d0])
    )
    m = pose_matrix(np.asarray(pose, dtype=np.float64))
    world = np.matmul(m[:, :3, :3], np.stack([o, d, e1, e2], axis=2))  # (n, 3, 4)
    return world[:, :, 0] + m[:, :3, 3], world[:, :, 1], world[:, :, 2], world[:, :, 3]
