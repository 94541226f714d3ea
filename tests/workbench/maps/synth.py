"""A small analytic drive for the map tests: flat ground and boxes, ray-cast exactly.

Each beam's ray is taken from the geometry itself (the world points at range 0 and 1 of the
deskewed scan), so the synthetic ranges are consistent with eq. (1)–(6) and per-beam timing.
"""

from __future__ import annotations

import numpy as np

from drivers.lms2xx.timing import beam_layout
from workbench.geometry import Mount, scan_to_world
from workbench.maps.heightmap import HeightMap
from workbench.scan import ScanBlock


def ray_cast(origin, direction, boxes, *, max_range=30.0):
    """(…,) ranges along unit `direction` from `origin` to z = 0 or the first box; NaN beyond.

    boxes : list of (x0, y0, x1, y1, height) standing on the ground; a box is a callable
    returning such a tuple of the time if it moves (`times` then must be given per ray).
    """
    best = np.full(origin.shape[:-1], np.inf)
    dz = direction[..., 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        t_ground = np.where(dz < 0, -origin[..., 2] / dz, np.inf)
    best = np.minimum(best, t_ground)
    for x0, y0, x1, y1, h in boxes:
        lo = np.array([x0, y0, 0.0])
        hi = np.array([x1, y1, h])
        with np.errstate(divide="ignore", invalid="ignore"):
            ta = (lo - origin) / direction
            tb = (hi - origin) / direction
        tmin = np.nanmax(np.minimum(ta, tb), axis=-1)
        tmax = np.nanmin(np.maximum(ta, tb), axis=-1)
        hit = (tmax >= tmin) & (tmax > 0)
        best = np.where(hit, np.minimum(best, np.maximum(tmin, 0.0)), best)
    return np.where(best <= max_range, best, np.nan)


def drive_log(
    *,
    n_scans=200,
    speed=0.25,
    heading=0.0,
    start=(0.0, 0.0),
    tilt_deg=-45.0,
    boxes=(),
    walker=None,
    noise=0.0,
    seed=0,
    mount=None,
    t0=0.0,
):
    """A ScanBlock of a straight drive at `speed` m/s with 0.5° interlaced LMS291 scans.

    walker : optional (x0, y0, vx, vy, size, height) — a box moving at (vx, vy) m/s.
    """
    mount = mount or Mount()
    gen = np.random.default_rng(seed)
    layout = beam_layout(180.0, 0.5)
    period = layout.scan_period
    t = t0 + np.arange(n_scans) * period
    travel = speed * (t - t0)
    pose = np.zeros((n_scans, 6))
    pose[:, 0] = start[0] + travel * np.cos(heading)
    pose[:, 1] = start[1] + travel * np.sin(heading)
    pose[:, 3] = heading
    tilt = np.full(n_scans, np.deg2rad(tilt_deg))
    pan = np.zeros(n_scans)
    base = ScanBlock(
        t=t,
        ranges=np.zeros((n_scans, layout.n_beams)),
        angles=layout.angles,
        pan=pan,
        tilt=tilt,
        beam_time=layout.beam_time,
        pose=pose,
    )
    origin = scan_to_world(base, mount)
    direction = (
        scan_to_world(base.replace(ranges=np.ones((n_scans, layout.n_beams))), mount) - origin
    )
    ranges = ray_cast(origin, direction, list(boxes))
    if walker is not None:
        x0, y0, vx, vy, size, h = walker
        times = base.beam_times()
        cx, cy = x0 + vx * (times - t0), y0 + vy * (times - t0)
        # per-ray moving box: cast against it with its position at the beam's time
        walker_r = np.full(ranges.shape, np.nan)
        for i in range(n_scans):  # per scan (not per point): the box moves between scans
            xs, ys = cx[i].mean(), cy[i].mean()
            walker_r[i] = ray_cast(
                origin[i],
                direction[i],
                [(xs - size / 2, ys - size / 2, xs + size / 2, ys + size / 2, h)],
            )
        ranges = np.fmin(ranges, walker_r)
    if noise:
        ranges = ranges + gen.normal(0.0, noise, ranges.shape)
    return base.replace(ranges=ranges, meta={"sensor": "synthetic", "seed": seed})


def step_map(low: float, high: float, *, seed: int = 0, noise: float = 0.0) -> HeightMap:
    """A dense field of points: z = low for x < 0.45 m, z = high beyond, 1.2 × 0.9 m."""
    gen = np.random.default_rng(seed)
    x, y = np.meshgrid(np.arange(0.0, 1.2, 0.01) + 0.005, np.arange(0.0, 0.9, 0.01) + 0.005)
    x, y = x.ravel(), y.ravel()
    z = (
        np.where(x < 0.45, low, high) + gen.normal(0, noise, x.size)
        if noise
        else np.where(x < 0.45, low, high)
    )
    hm = HeightMap()
    hm.add_points(np.column_stack([x, y, z]), np.zeros(x.size))
    return hm
