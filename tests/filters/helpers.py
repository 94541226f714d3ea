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
