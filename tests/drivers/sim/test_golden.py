"""Golden readings: the same seeds give the same ranges, codes and labels, bit for bit.

The hashes were taken on main (85b98dc) before the simulator was split into
spec/formula/mesh/raycast/truth/beam; a refactor that changes any reading, label or ground-truth
height fails here. They hold for this environment's Open3D/Embree build (float32 ray casting):
a different build may move a reading across a centimetre boundary, and then the hashes are
re-taken on purpose, never to make a change pass.
"""

from __future__ import annotations

import hashlib

import numpy as np
import pytest

from drivers.acquire import Acquisition
from drivers.sim.scene import load_scene
from workbench.resources import CONFIG_DIR

SCENES = CONFIG_DIR / "scenes"


def _digest(*arrays: np.ndarray) -> str:
    h = hashlib.sha256()
    for a in arrays:
        a = np.asarray(a)
        if a.dtype.kind == "f":  # metres to whole micrometres, NaN as a sentinel
            a = np.where(np.isfinite(a), np.rint(a * 1e6), -1).astype(np.int64)
        h.update(str(a.shape).encode())
        h.update(np.ascontiguousarray(a).tobytes())
    return h.hexdigest()[:16]


def _drive_digest(scene: str, seed: int, seconds: float) -> str:
    acq = Acquisition.drive(
        SCENES / scene, seconds=seconds, seed=seed, truth_fields=("true_range", "object_id")
    )
    block = acq.run(via="inprocess")
    return _digest(
        block.ranges, block.codes, block.labels, acq.truth("true_range"), acq.truth("object_id")
    )


GOLDEN_DRIVES = {
    ("yard.toml", 3, 0.6): "bd1a59972b38212d",
    ("rough.toml", 5, 0.4): "53cd48a1a888175a",
    ("room.toml", 1, 0.4): "c904948552fe7118",
}

GOLDEN_TRUTH = {
    "yard.toml": (
        "17eefc5615caaff0 [(1, 'box', 0.03), (2, 'box', 0.05), (3, 'box', 0.1), (4, 'box', 0.2), (5, 'box', 0.4), (6, 'ramp', 0.15), (7, 'ditch', -0.3), (8, 'cylinder', 1.0), (9, 'wall', 1.0), (10, 'wall', 1.0), (11, 'wall', 1.2), (12, 'pedestrian', 1.75)]"
    ),
    "rough.toml": (
        "8bf12ac4c6c1e890 [(1, 'sphere', 0.14), (2, 'sphere', 0.25), (3, 'sphere', 0.3), (4, 'sphere', 0.11), (5, 'sphere', 0.35), (6, 'sphere', 0.22), (7, 'sphere', 0.24), (8, 'box', 0.08), (9, 'box', 0.15), (10, 'hole', -0.25)]"
    ),
    "room.toml": (
        "a59bf4b10ca3eca4 [(1, 'wall', 2.5), (2, 'wall', 2.5), (3, 'wall', 2.5), (4, 'wall', 2.5), (5, 'box', 0.75), (6, 'box', 1.8), (7, 'cylinder', 2.5), (8, 'box', 0.4), (9, 'step', 0.12)]"
    ),
}


@pytest.mark.parametrize(("scene", "seed", "seconds"), list(GOLDEN_DRIVES))
def test_drive_readings_are_the_golden_ones(scene: str, seed: int, seconds: float) -> None:
    assert _drive_digest(scene, seed, seconds) == GOLDEN_DRIVES[(scene, seed, seconds)]


@pytest.mark.parametrize("scene", list(GOLDEN_TRUTH))
def test_ground_truth_is_the_golden_one(scene: str) -> None:
    s = load_scene(SCENES / scene)
    x0, x1, y0, y1 = s.extent
    gt = s.ground_truth(
        (x0 - 0.5, y0 - 0.5), 0.1, (int((x1 - x0) / 0.1) + 10, int((y1 - y0) / 0.1) + 10), t=1.0
    )
    objects = [(o["id"], o["kind"], round(o["height"], 6)) for o in s.objects_truth(t=1.0)]
    digest = _digest(gt.heights, gt.obstacle, gt.object_ids)
    assert f"{digest} {objects}" == GOLDEN_TRUTH[scene]
