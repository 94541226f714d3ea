"""What every benchmark module shares: `measure` (a median wall time) and `survey_block` (the
survey the filter and map rows run on). The harness (`experiments.bench`) imports the bench
modules; they import this, never the harness.
"""

from __future__ import annotations

import statistics
import time
from collections.abc import Callable
from typing import Any

import numpy as np

__all__ = ["QUICK_SCANS", "SURVEY_SCANS", "measure", "survey_block"]

#: a survey: pan over 300° at the turret's 16°/s cap = 18.75 s of scans at 37.5 Hz
SURVEY_SCANS = 704
QUICK_SCANS = 100


def measure(
    fn: Callable[[], Any], *, repeats: int = 5, warmup: int = 1
) -> tuple[float, list[float]]:
    """Median wall time of `fn()` in seconds over `repeats` runs after `warmup` untimed runs."""
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times), times


def survey_block(n_scans: int = SURVEY_SCANS, *, seed: int = 0):
    """The benchmarks' survey: `n_scans` scans of 361 beams (0.5°) over a 300° pan sweep.

    The turret pans from −150° to +150° at tilt −30° on the paper's mount (eq. 3) in a 10 m ×
    8 m walled yard (ray cast against the ground and four walls), 1 cm range noise, 1 %
    impulse readings and 0.5 % dropouts (NaN). Deterministic for a seed.

    Returns
    -------
    ScanBlock — ranges (n_scans, 361) m, labels 0 valid / 2 impulse / 3 dropout.
    """
    from workbench.geometry import Mount, scan_to_robot
    from workbench.scan import ScanBlock

    gen = np.random.default_rng(seed)
    mount = Mount()
    angles = np.deg2rad(np.linspace(-90.0, 90.0, 361))
    pan = np.deg2rad(np.linspace(-150.0, 150.0, n_scans))
    tilt = np.full(n_scans, np.deg2rad(-30.0))
    # ray cast eq. (3): origin O2 and unit beam directions, against the ground z = 0 and the
    # yard's walls x = -4, 6 and y = -4, 4 (robot at the origin)
    origin = scan_to_robot(np.zeros((n_scans, 361)), angles, pan, tilt, mount)
    direction = scan_to_robot(np.ones((n_scans, 361)), angles, pan, tilt, mount) - origin
    hits = []
    with np.errstate(divide="ignore", invalid="ignore"):
        for axis, planes in ((2, (0.0,)), (0, (-4.0, 6.0)), (1, (-4.0, 4.0))):
            for plane in planes:
                rho = (plane - origin[..., axis]) / direction[..., axis]
                hits.append(np.where(rho > 0, rho, np.inf))
    ranges = np.min(hits, axis=0)
    ranges = np.clip(ranges, 0.3, 80.0) + gen.normal(0.0, 0.01, ranges.shape)
    labels = np.zeros(ranges.shape, np.uint8)
    impulse = gen.random(ranges.shape) < 0.01
    ranges[impulse] = gen.uniform(0.3, 20.0, int(impulse.sum()))
    labels[impulse] = 2
    dropout = gen.random(ranges.shape) < 0.005
    ranges[dropout] = np.nan
    labels[dropout] = 3
    return ScanBlock(
        t=np.arange(n_scans) / 37.5,
        ranges=ranges,
        angles=angles,
        pan=pan,
        tilt=tilt,
        labels=labels,
        meta={"sensor": "bench survey", "seed": seed},
    )
