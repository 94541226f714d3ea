"""Synthetic, seeded inputs for the output tests: a small non-square map and a labelled cloud."""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import make_block
from workbench.cloud import block_to_cloud
from workbench.geometry import Mount
from workbench.maps import MapLayers

N_X, N_Y = 40, 27  # non-square, so a transposed raster cannot pass
ORIGIN = (1.23, -0.57)
CELL = 0.03


def synthetic_map(seed: int = 7) -> MapLayers:
    """Ground tilted along x with small noise, a box, an L-shaped ring with a hole, a diagonal
    pair of cells, and an unknown corner."""
    gen = np.random.default_rng(seed)
    xc = ORIGIN[0] + (np.arange(N_X) + 0.5) * CELL
    yc = ORIGIN[1] + (np.arange(N_Y) + 0.5) * CELL
    height = 0.05 * (xc[:, None] - xc[0]) + 0.002 * gen.standard_normal((N_X, N_Y)) + 0 * yc[None]
    memory = np.zeros((N_X, N_Y), np.int8)
    height[4:9, 3:7] += 0.12  # box
    memory[4:9, 3:7] = 9
    ring = np.zeros((N_X, N_Y), bool)
    ring[20:27, 10:17] = True
    ring[22:25, 12:15] = False  # hole: free cells inside
    height[ring] += 0.08
    memory[ring] = 5
    memory[33, 20] = memory[34, 21] = 3  # touching at a corner only
    height[33, 20] += 0.06
    height[34, 21] += 0.06
    unknown = np.zeros((N_X, N_Y), bool)
    unknown[:6, 20:] = True
    unknown[15, 0] = True
    height[unknown] = np.nan
    memory[unknown] = -1
    smoothed = np.where(unknown, np.nan, height)
    hits = np.where(unknown, 0, gen.integers(1, 20, (N_X, N_Y))).astype(np.int32)
    return MapLayers(
        origin=np.array(ORIGIN),
        cell=CELL,
        quantum=0.02,
        layers={
            "height": height,
            "height_smoothed": smoothed,
            "memory": memory,
            "hits": hits,
            "unknown": unknown,
        },
        meta={"source": "synthetic", "seed": seed},
    )


@pytest.fixture
def layers() -> MapLayers:
    return synthetic_map()


@pytest.fixture
def cloud() -> dict[str, np.ndarray]:
    block = make_block(6, 61, seed=3, full=True)
    return block_to_cloud(block, Mount())


def scene_cloud(seed: int = 4, n_ground: int = 6000) -> dict[str, np.ndarray]:
    """A labelled survey-like cloud: ground, a box, mixed pixels trailing from the box's edges,
    impulse noise; `keep` removes most artifacts and a few valid points (like a real filter)."""
    gen = np.random.default_rng(seed)
    gx, gy = gen.uniform(0.5, 4.5, n_ground), gen.uniform(-2.0, 2.0, n_ground)
    gz = 0.02 * gen.standard_normal(n_ground) + 0.03 * gx
    inside = (np.abs(gx - 2.5) < 0.4) & (np.abs(gy - 0.3) < 0.3)
    gz[inside] = 0.45 + 0.003 * gen.standard_normal(inside.sum())
    n_mix, n_imp = 150, 60
    t = gen.uniform(0, 1, n_mix)  # between the box top edge and the ground behind it
    mx = 2.9 + 0.6 * t
    my = gen.uniform(0.0, 0.6, n_mix)
    mz = 0.45 * (1 - t)
    ix, iy = gen.uniform(0.5, 4.5, n_imp), gen.uniform(-2, 2, n_imp)
    iz = gen.uniform(0.1, 1.5, n_imp)
    x = np.concatenate([gx, mx, ix])
    y = np.concatenate([gy, my, iy])
    z = np.concatenate([gz, mz, iz])
    label = np.concatenate([np.zeros(n_ground), np.ones(n_mix), np.full(n_imp, 2)]).astype(np.uint8)
    keep = np.where(label == 0, gen.random(label.size) > 0.01, gen.random(label.size) > 0.9)
    n = x.size
    return {
        "x": x,
        "y": y,
        "z": z,
        "time": np.linspace(0, 10, n),
        "range": np.hypot(x, y).astype(np.float32),
        "scan": (np.arange(n) // 100).astype(np.int32),
        "beam": (np.arange(n) % 100).astype(np.int32),
        "label": label,
        "keep": keep.astype(np.uint8),
    }
