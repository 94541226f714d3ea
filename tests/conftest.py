"""Shared fixtures: the paper's robot, small synthetic blocks, the optional real-data folder."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

from workbench.geometry import Mount
from workbench.scan import ScanBlock

REPO = Path(__file__).resolve().parent.parent
#: public real recordings beside the project (not in a user's clone): tests using them skip
SHARED_DATA = Path(os.environ.get("WORKBENCH_SHARED_DATA") or REPO.parent / "shared" / "data")


@pytest.fixture
def mount() -> Mount:
    return Mount(d0=0.80, d1=0.025, d2=0.075)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20050622)


def make_block(
    n_scans: int = 5, n_beams: int = 361, *, seed: int = 0, full: bool = False
) -> ScanBlock:
    """A synthetic block of 0.5° scans at 37.5 Hz; `full` adds every optional field."""
    gen = np.random.default_rng(seed)
    angles = np.deg2rad(np.linspace(-90.0, 90.0, n_beams))
    ranges = gen.uniform(0.5, 20.0, (n_scans, n_beams))
    ranges[gen.random((n_scans, n_beams)) < 0.05] = np.nan
    kwargs = {}
    if full:
        kwargs = {
            "beam_time": np.linspace(0.0, 0.02, n_beams),
            "pose": gen.normal(0.0, 0.1, (n_scans, 6)),
            "codes": gen.integers(0, 8192, (n_scans, n_beams)).astype(np.uint16),
            "labels": gen.integers(0, 5, (n_scans, n_beams)).astype(np.uint8),
            "keep": gen.random((n_scans, n_beams)) < 0.9,
        }
    return ScanBlock(
        t=np.arange(n_scans) / 37.5,
        ranges=ranges,
        angles=angles,
        pan=np.deg2rad(np.linspace(-10, 10, n_scans)),
        tilt=np.deg2rad(np.linspace(-45, -40, n_scans)),
        meta={"sensor": "synthetic", "seed": seed},
        **kwargs,
    )
