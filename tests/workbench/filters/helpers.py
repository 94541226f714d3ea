"""Small synthetic range images shared by the filter tests."""

from __future__ import annotations

import numpy as np

from workbench.geometry import Mount, ground_ranges
from workbench.scan import ScanBlock


def ground_block(
    n_scans: int = 30,
    n_beams: int = 61,
    *,
    seed: int = 0,
    speed: float = 0.25,
    spikes: float = 0.03,
) -> ScanBlock:
    """The robot driving over flat ground at `speed` m/s, tilt −45°, 25 scans/s, 1° beams over
    ±30°; noise σ = 1 cm, a fraction `spikes` of impulse readings (labels 2), others valid."""
    gen = np.random.default_rng(seed)
    angles = np.deg2rad(np.linspace(-30.0, 30.0, n_beams))
    tilt = np.deg2rad(-45.0)
    base = ground_ranges(angles, tilt, Mount())
    ranges = base[None, :] + gen.normal(0.0, 0.01, (n_scans, n_beams))
    labels = np.zeros((n_scans, n_beams), np.uint8)
    hit = gen.random((n_scans, n_beams)) < spikes
    ranges[hit] = gen.uniform(0.3, 3.0, hit.sum())
    labels[hit] = 2
    t = np.arange(n_scans) * 0.04
    pose = np.zeros((n_scans, 6))
    pose[:, 0] = speed * t
    return ScanBlock(
        t=t,
        ranges=ranges,
        angles=angles,
        pan=np.zeros(n_scans),
        tilt=np.full(n_scans, tilt),
        beam_time=np.linspace(0.0, 0.01, n_beams),
        pose=pose,
        labels=labels,
    )


#: the σ(ρ) bands of `static_block`
STATIC_EDGES = (0.0, 4.0, 10.0, 40.0)
STATIC_SIGMA = (0.005, 0.01, 0.02)


def static_block(
    n_scans: int = 200, *, seed: int = 0, quantum: float = 0.0, sigma_scale: float = 1.0
) -> ScanBlock:
    """A static sensor (robot and turret still) seeing ranges 0.8–30 m over 361 beams, noise
    σ(ρ) = STATIC_SIGMA per STATIC_EDGES band (× sigma_scale), three beams on depth edges
    (mixed pixels, uniform between 1 and 8 m), 1 % impulses, 2 % dropouts, optional quantum."""
    gen = np.random.default_rng(seed)
    true = np.concatenate(
        [np.linspace(0.8, 3.5, 120), np.linspace(4.5, 9.5, 120), np.linspace(11.0, 30.0, 121)]
    )
    sigma = np.asarray(STATIC_SIGMA)[np.searchsorted(STATIC_EDGES[1:-1], true, side="right")]
    ranges = true + gen.normal(0.0, 1.0, (n_scans, true.size)) * sigma * sigma_scale
    labels = np.zeros(ranges.shape, np.uint8)
    for j in (60, 61, 200):
        ranges[:, j] = gen.uniform(1.0, 8.0, n_scans)
        labels[:, j] = 1
    impulse = gen.random(ranges.shape) < 0.01
    ranges[impulse] = gen.uniform(0.5, 40.0, impulse.sum())
    labels[impulse] = 2
    drop = gen.random(ranges.shape) < 0.02
    ranges[drop] = np.nan
    labels[drop] = 3
    if quantum:
        ranges = np.round(ranges / quantum) * quantum
    return ScanBlock(
        t=np.arange(n_scans) / 37.5,
        ranges=ranges,
        angles=np.deg2rad(np.linspace(-90.0, 90.0, true.size)),
        pan=np.zeros(n_scans),
        tilt=np.zeros(n_scans),
        labels=labels,
    )
