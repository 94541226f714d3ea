"""Acceptance: issue 22's targets on the seeded random layouts (`experiments.paper_layouts`), the
fast subset — layouts 0 and 1 of `clutter` and `swell`, 4.5 m drives at 0.20 and 0.35 m/s and the
quick turret survey, the default settings. A target that holds is asserted; one that does not is
an xfail carrying the figure measured when it was written (strict: a fix makes it fail loudly,
and the entry goes)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from experiments import paper_layouts as pl

SEEDS = (0, 1)

#: (scene, run, target) → the figure measured on this subset (commit of this file); the full
#: 10 seeds: `python -m experiments.paper_layouts` and `make paper` (layouts.md)
MISSES = {
    ("clutter", "drive-0.35", "passable"): "bumps passable 2/4 (the 3.5 cm box 0/2)",
    ("clutter", "survey", "safe"): "planner-safe 0/2 runs (the ditch reachable in both)",
    ("clutter", "survey", "passable"): "bumps passable 0/1 (the 3.5 cm box)",
    ("clutter", "survey", "strict"): "strict 13/14 (a ditch)",
    ("swell", "survey", "safe"): "planner-safe 1/2 runs (a ditch and the kerb down reachable)",
    ("swell", "survey", "passable"): "bumps passable 1/2 (the 3.5 cm box)",
    ("swell", "survey", "strict"): "strict 12/15 (ditches, the kerb down)",
}


@pytest.fixture(scope="module")
def summaries() -> dict[tuple[str, str], dict]:
    _, out = pl.run_all(SEEDS, quick=True)
    return out


def _holds(s: dict, target: str) -> bool:
    t = pl.TARGETS[target]
    if target == "p99":
        return s["p99_max"] <= t
    if target == "false":
        return s["false"] <= t
    value = s[target]
    return math.isnan(value) or value >= t  # no bump seen: nothing to pass over


CASES = [
    pytest.param(
        scene,
        mode,
        target,
        marks=(
            [pytest.mark.xfail(strict=True, reason=f"measured: {MISSES[(scene, mode, target)]}")]
            if (scene, mode, target) in MISSES
            else []
        ),
        id=f"{scene}-{mode}-{target}",
    )
    for scene in pl.SCENES
    for mode in pl.MODES
    for target in pl.TARGETS
]


@pytest.mark.parametrize(("scene", "mode", "target"), CASES)
def test_issue22_target(summaries, scene: str, mode: str, target: str) -> None:
    s = summaries[(scene, mode)]
    assert s["runs"] == len(SEEDS)
    assert s["seen"] > 0 and s["p99_max"] > 0  # every run mapped objects and free ground
    assert _holds(s, target), (
        f"{scene} {mode}: {target} = {s[target if target != 'p99' else 'p99_max']!r}"
    )


def test_the_yard_drives_ramp_is_blocked() -> None:
    """The demo's yard drive (its path at 0.30 m/s, seed 0) through the demo's chain: the ramp's
    side falls 5–9 cm into its own shadow; before the local drops of the avoidance layer the
    planner reached it in every run."""
    from drivers.acquire import Acquisition
    from workbench.filters.chainfiles import load_chain
    from workbench.io.nav2 import exported_occupancy
    from workbench.maps import MapConfig, build_map
    from workbench.metrics import map_truth, planner_metrics
    from workbench.resources import CONFIG_DIR

    acq = Acquisition.drive(CONFIG_DIR / "scenes" / "yard.toml", seed=0)
    block = acq.run("inprocess")
    layers = build_map(
        block, mount=acq.mount, filters=load_chain(pl.DRIVE_CHAIN), config=MapConfig()
    )
    truth = map_truth(acq.scene, layers, times=block.t)
    occupancy, doc = exported_occupancy(layers)
    got = planner_metrics(
        occupancy,
        truth,
        origin=doc["origin"][:2],
        resolution=doc["resolution"],
        start=block.pose[:, :2],
    )
    verdicts = {o["name"]: o["verdict"] for o in got["objects"]}
    assert verdicts["ramp"] == "blocked"
    assert verdicts["box-3cm"] == "passable"
    assert got["planner_safe"], got["planner_reachable"]


def test_free_ground_scores_known_answers() -> None:
    """`free_ground` on a hand-made map: the margin, the marked cells and the p99 counted."""
    from workbench.maps.layers import MapLayers
    from workbench.metrics import MapTruth

    n = 40
    heights = np.zeros((n, n))
    ids = np.zeros((n, n), np.int32)
    ids[18:22, 18:22] = 1
    heights[ids == 1] = 0.2
    truth = MapTruth(heights, (ids > 0).astype(np.int8), ids, ())
    height = np.zeros((n, n))
    height[0, :10] = 0.05  # ten cells 5 cm off, far from the box
    avoidance = np.zeros((n, n), np.int8)
    avoidance[0, 0] = 1  # one false cell on free ground
    avoidance[16, 16] = 1  # one 2 cells (10 cm) from the box: inside the margin
    layers = MapLayers(
        origin=np.zeros(2),
        cell=0.05,
        quantum=0.02,
        layers={"height": height, "hits": np.ones((n, n), np.int32), "avoidance": avoidance},
    )
    out = pl.free_ground(layers, truth, margin=0.2)
    yy, xx = np.mgrid[:n, :n]
    far = np.ones((n, n), bool)
    steps = np.zeros((n, n), bool)
    steps[17:23, 17:23] = True  # the box and the ring of ground cells where eq. (12) fires
    for m, k in zip(*np.nonzero(steps), strict=True):
        far &= np.hypot(yy - m, xx - k) * 0.05 >= 0.2
    assert out["free_cells_0.2m"] == int(far.sum())
    assert out["false_cells_0.2m"] == 1
    err = np.abs(height[far])
    assert out["height_p99_m"] == pytest.approx(np.percentile(err, 99))
