"""Segmentation for avoidance (workbench.maps.avoidance): a box top between the pieces of its
outline, a closed outline filled, a ditch's shadow, a ramp's side falling into its shadow, a bump
below the threshold, unknown kept; the
planner check passes on the avoidance layer where it fails on the raw eq. (13) memory."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.errors import InputError
from workbench.maps.avoidance import avoidance_layer
from workbench.metrics import MapTruth, planner_metrics

CELL = 0.03
N = 100


def _box(h: float, lo: int = 40, hi: int = 60):
    """Heights of a flat 3 x 3 m map with a box [lo, hi)² of height h; the step ring that eq.
    (12) marks; the truth."""
    heights = np.zeros((N, N))
    heights[lo:hi, lo:hi] = h
    ring = np.zeros((N, N), bool)
    ring[lo - 1 : hi + 1, lo - 1 : hi + 1] = True
    ring[lo + 1 : hi - 1, lo + 1 : hi - 1] = False
    ids = np.zeros((N, N), np.int32)
    ids[lo:hi, lo:hi] = 1
    ob = {"id": 1, "name": "box", "kind": "box", "height": h, "obstacle": True}
    return heights, ring, MapTruth(heights, (ids > 0).astype(np.int8), ids, (ob,))


def _planner(layer: np.ndarray, truth: MapTruth) -> str:
    occ = np.where(layer >= 1, 100, np.where(layer == 0, 0, -1)).astype(np.int8)
    got = planner_metrics(occ, truth, origin=(0, 0), resolution=CELL, start=(0.2, 0.2))
    return got["objects"][0]["verdict"]


def test_a_box_top_between_outline_pieces_is_obstacle_and_the_planner_is_kept_out():
    heights, ring, truth = _box(0.06)
    memory = np.where(ring, 2, 0).astype(np.int8)
    memory[58:62, 38:62] = 0  # one whole side unmarked: a 0.72 m gap
    memory[38:62, 58:62] = 0  # and the next one
    assert _planner(memory, truth) == "reachable"  # the raw memory lets the robot onto the box
    layer = avoidance_layer(memory, heights, cell=CELL)
    assert (layer[40:60, 40:60] >= 1).all()  # the whole top
    assert _planner(layer, truth) == "blocked"
    assert (layer[ring & (memory >= 1)] == 2).all()  # the memory's own values kept
    assert (layer[:35] == 0).all() and (layer[65:] == 0).all()  # the ground stays free


def test_a_closed_outline_is_filled_and_unobserved_cells_stay_unknown():
    # a 1.2 m box: wider than the ground window, so its top is "ground" to rule 1; its outline
    # has a 15 cm gap (narrower than the robot) and a patch of its top was never observed
    heights, ring, truth = _box(0.3, 30, 70)
    memory = np.where(ring, 2, 0).astype(np.int8)
    memory[29:31, 45:50] = 0
    memory[45:50, 45:50] = -1
    h = np.where(memory >= 0, heights, np.nan)
    layer = avoidance_layer(memory, h, cell=CELL)
    top = np.zeros((N, N), bool)
    top[31:69, 31:69] = True
    top[45:50, 45:50] = False
    assert (memory[top] == 0).all()
    assert (layer[top] >= 1).mean() > 0.95  # the enclosed top filled (but at the gap's mouth)
    assert (layer[45:50, 45:50] == -1).all()  # unobserved cells stay unknown
    assert _planner(layer, truth) == "blocked"
    only_height = avoidance_layer(memory, h, cell=CELL, rules=("height",))
    assert (only_height[top] >= 1).mean() < 0.05  # (rule 1 alone does not see it)
    big = np.zeros((N, N), np.int8)  # a walled yard: its inside is no hole to fill
    big[5, 5:95] = big[94, 5:95] = big[5:95, 5] = big[5:95, 94] = 3
    walled = avoidance_layer(big, np.zeros((N, N)), cell=CELL)
    assert (walled[10:90, 10:90] == 0).all()


def test_a_bump_below_the_threshold_stays_passable():
    heights, _, truth = _box(0.03)
    memory = np.zeros((N, N), np.int8)
    memory[39, 40:44] = 2  # four stray marks beside it (noise)
    layer = avoidance_layer(memory, heights, cell=CELL)
    assert (layer[40:60, 40:60] == 0).all()
    assert _planner(layer, truth) == "passable"


def _ditch():
    """A 60 cm wide ditch across x = [1.2, 1.8): its near half a shadow, its far wall seen low."""
    heights = np.zeros((N, N))
    heights[40:60, 20:80] = -0.3
    memory = np.zeros((N, N), np.int8)
    memory[40:56, 20:80] = -1  # the shadow behind the near edge (the laser looks along +x)
    memory[56:60, 20:80] = 2  # the far wall, where eq. (12) fires
    ids = np.zeros((N, N), np.int32)
    ids[40:60, 20:80] = 1
    ob = {"id": 1, "name": "ditch", "kind": "ditch", "height": -0.3, "obstacle": True}
    return heights, memory, MapTruth(heights, (ids > 0).astype(np.int8), ids, (ob,))


def test_a_shadow_only_a_drop_explains_is_an_obstacle_edge():
    heights, memory, truth = _ditch()
    assert _planner(memory, truth) == "reachable"  # the near edge: free up to the shadow
    h = np.where(memory >= 0, heights, np.nan)
    layer = avoidance_layer(memory, h, cell=CELL)
    assert (layer[39, 20:80] >= 1).all()  # the near edge
    assert (layer[40:56, 20:80] == -1).all()  # the shadow stays unknown
    assert _planner(layer, truth) == "blocked"
    # the same shadow behind a raised occluder is explained: no edge
    raised = heights.copy()
    raised[40:60, 20:80] = 0.0
    raised[36:40, 20:80] = 0.5
    occluded = memory.copy()
    occluded[56:60, 20:80] = 0
    occluded[35:41, 20:80] = 2
    got = avoidance_layer(occluded, np.where(occluded >= 0, raised, np.nan), cell=CELL)
    assert (got[56, 20:80] == 0).all()  # the far side of the shadow stays free


def _ramp_side(noise: float = 0.0, seed: int = 0):
    """A ramp along x rising 3 → 12 cm across rows 20–80, its top columns 30–65 (1.08 m: wider
    than rule 1's ground window); the laser at y < 30 sees the top but not the side face at
    column 65: a 6-cell shadow (columns 66–71) beyond it, then the ground. Its planner truth:
    the ramp, counted from the 5 cm side step."""
    gen = np.random.default_rng(seed)
    heights = np.zeros((N, N))
    rise = np.linspace(0.03, 0.12, 60)[:, None]
    heights[20:80, 30:66] = rise
    seen = np.ones((N, N), bool)
    seen[20:80, 66:72] = False
    memory = np.where(seen, 0, -1).astype(np.int8)
    memory[78:81, 30:66] = 2  # the far end's face, where eq. (12) fires
    memory[20:80, 29:31][heights[20:80, 30] > 0.04] = 2  # and the side facing the laser
    h = np.where(seen, heights + gen.normal(0.0, noise, (N, N)), np.nan)
    ids = np.zeros((N, N), np.int32)
    ids[20:80, 30:66] = 1
    ob = {"id": 1, "name": "ramp", "kind": "ramp", "height": 0.12, "obstacle": False}
    return memory, h, MapTruth(heights, np.zeros((N, N), np.int8), ids, (ob,))


def test_a_ramp_side_falling_into_its_shadow_is_an_obstacle_edge():
    memory, h, truth = _ramp_side(noise=0.005)
    assert _planner(memory, truth) == "reachable"  # its top runs free up to the side's shadow
    off = avoidance_layer(memory, h, cell=CELL, drop_reach=0.0)  # the local drops off
    assert _planner(off, truth) == "reachable"
    layer = avoidance_layer(memory, h, cell=CELL)
    added = (layer >= 1) & (off < 1)
    assert not added[:, :63].any() and not added[:, 66:].any()  # only the top's side edge
    side = layer[20:80, 65] >= 1  # the top's last column, beside the shadow
    assert side[(h[20:80, 65] >= 0.04 + 0.01)].all()  # where it stands 4 cm above the far ground
    assert not side[h[20:80, 65] < 0.025].any()  # clearly lower than the threshold: no drop
    assert (layer[20:80, 66:72] == -1).all()  # the shadow stays unknown
    assert _planner(layer, truth) == "blocked"


def test_local_drops_need_a_solid_shadow_and_a_run_of_tops():
    # the same heights with the shadow a sieve (every other cell seen): sparse sampling, no drop
    memory, h, _ = _ramp_side()
    sieve = memory.copy()
    sieve[20:80:2, 66:72] = 0
    sieve[21:80:2, 66:72] = -1
    hs = np.where(sieve >= 0, np.nan_to_num(h, nan=0.0), np.nan)
    layer = avoidance_layer(sieve, hs, cell=CELL)
    assert (layer == avoidance_layer(sieve, hs, cell=CELL, drop_reach=0.0)).all()
    # flat ground with a shadow and two isolated cells 5 cm high beside it: no run, no drop
    ground = np.zeros((N, N))
    seen = np.ones((N, N), bool)
    seen[40:60, 40:46] = False
    ground[45, 39] = ground[52, 39] = 0.05
    flat = np.where(seen, 0, -1).astype(np.int8)
    flat[10:13, 10:13] = 2  # (some obstacle elsewhere, so the rules run)
    got = avoidance_layer(flat, np.where(seen, ground, np.nan), cell=CELL)
    assert (got[30:70, 30:56] == np.where(seen, 0, -1)[30:70, 30:56]).all()
    ground[45:48, 39] = 0.05  # three in a run: a drop's top
    got = avoidance_layer(flat, np.where(seen, ground, np.nan), cell=CELL)
    assert (got[45:48, 39] >= 1).all() and (got[30:70, 30:56] >= 1).sum() == 3


def test_avoidance_refuses_mismatched_layers():
    with pytest.raises(InputError, match="same 2-D shape"):
        avoidance_layer(np.zeros((3, 3)), np.zeros((3, 4)), cell=CELL)
    with pytest.raises(InputError, match="positive"):
        avoidance_layer(np.zeros((3, 3)), np.zeros((3, 3)), cell=0.0)
