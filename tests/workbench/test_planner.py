"""The planner check (workbench.metrics.planner_metrics) on maps read back from the Nav2 export: a box whose
outline is closed is blocked, a gap wider than the robot lets the planner in, a narrower one
does not; a map built through the real pipeline blocks every box of at least 5 cm."""

from __future__ import annotations

import numpy as np
import pytest
from scipy import ndimage

from tests.workbench.maps.synth import drive_log
from workbench.errors import InputError
from workbench.io.nav2 import exported_occupancy
from workbench.maps.layers import MapLayers
from workbench.maps.pipeline import MapPipeline
from workbench.metrics import MapTruth, passable_cells, planner_metrics

CELL = 0.03


def _truth(shape, origin, boxes) -> MapTruth:
    """Flat ground at 0 with `boxes` (x0, y0, x1, y1, height) as objects 1 … k."""
    xs = origin[0] + (np.arange(shape[0]) + 0.5) * CELL
    ys = origin[1] + (np.arange(shape[1]) + 0.5) * CELL
    heights = np.zeros(shape)
    ids = np.zeros(shape, np.int32)
    objects = []
    for k, (x0, y0, x1, y1, h) in enumerate(boxes, start=1):
        inside = ((xs >= x0) & (xs < x1))[:, None] & ((ys >= y0) & (ys < y1))[None, :]
        heights[inside] = h
        ids[inside] = k
        objects.append({"id": k, "name": f"box-{k}", "kind": "box", "height": h, "obstacle": True})
    return MapTruth(heights, (ids > 0).astype(np.int8), ids, tuple(objects))


def _layers(obstacle: np.ndarray, *, layer: str = "memory") -> MapLayers:
    values = np.where(obstacle, 2, 0).astype(np.int8)
    shape = obstacle.shape
    return MapLayers(
        origin=np.zeros(2),
        cell=CELL,
        quantum=0.02,
        layers={"height": np.zeros(shape), "hits": np.ones(shape, np.int32), layer: values},
    )


def _check(layers: MapLayers, truth: MapTruth, start=(0.3, 0.3), layer=None, **kw):
    occ, doc = exported_occupancy(layers, layer=layer)
    return planner_metrics(
        occ, truth, origin=doc["origin"][:2], resolution=doc["resolution"], start=start, **kw
    )


BOX = (1.2, 1.2, 1.8, 1.8, 0.1)  # a 60 cm box, 10 cm high, in a 3 x 3 m map


def _outline(shape=(100, 100)) -> np.ndarray:
    """The box's step ring as eq. (12) marks it: one cell either side of its edge."""
    lo, hi = round(BOX[0] / CELL), round(BOX[2] / CELL)
    ring = np.zeros(shape, bool)
    ring[lo - 1 : hi + 1, lo - 1 : hi + 1] = True
    ring[lo + 1 : hi - 1, lo + 1 : hi - 1] = False
    return ring


def test_closed_outline_blocks_and_a_gap_wider_than_the_robot_lets_it_in():
    ring = _outline()
    truth = _truth(ring.shape, (0.0, 0.0), [BOX])
    closed = _check(_layers(ring), truth)
    assert closed["planner_safe"] and closed["objects"][0]["verdict"] == "blocked"
    assert closed["start_cell"] == [10, 10] and closed["start_offset_m"] == pytest.approx(
        np.hypot(0.015, 0.015)
    )
    lo = round(BOX[0] / CELL)
    for gap_m, verdict in ((0.24, "blocked"), (0.36, "reachable")):
        # the side facing the start opened over gap_m: the robot's 0.30 m fits through 0.36 m
        n = round(gap_m / CELL)
        open_ring = ring.copy()
        open_ring[lo - 1 : lo + 1, lo + 3 : lo + 3 + n] = False
        got = _check(_layers(open_ring), truth)
        assert got["objects"][0]["verdict"] == verdict, gap_m
        assert got["planner_reachable"] == ([] if verdict == "blocked" else ["box-1"])
    # a smaller robot fits through the 24 cm gap
    n = round(0.24 / CELL)
    open_ring = ring.copy()
    open_ring[lo - 1 : lo + 1, lo + 3 : lo + 3 + n] = False
    small = _check(_layers(open_ring), truth, robot_radius=0.09)
    assert small["planner_reachable"] == ["box-1"]


def test_unknown_is_not_passable_and_a_low_bump_is_passable():
    shape = (100, 100)
    bump = (1.2, 1.2, 1.8, 1.8, 0.03)
    truth = _truth(shape, (0.0, 0.0), [bump])
    free = _check(_layers(np.zeros(shape, bool)), truth)
    assert free["objects"][0]["verdict"] == "passable" and free["planner_passable"] == 1
    # the map writes unknown around the bump: the robot cannot drive onto it
    layers = _layers(np.zeros(shape, bool))
    layers.layers["memory"][30:70, 30:70] = -1
    walled = _check(layers, truth)
    assert walled["objects"][0]["verdict"] == "not passable"
    assert walled["objects"][0]["reachable_fraction"] == 0.0
    # every cell unknown: nothing reachable, no start
    layers.layers["memory"][:] = -1
    none = _check(layers, truth)
    assert none["start_cell"] is None and none["reachable_cells"] == 0
    assert not none["planner_safe"]


def test_inflation_is_the_robot_radius_centre_to_centre():
    occ = np.zeros((21, 21), np.int8)
    occ[10, 10] = 100
    occ[0, :] = -1
    ok = passable_cells(occ, resolution=0.03, robot_radius=0.15)
    dist = np.hypot(*np.meshgrid(np.arange(21) - 10, np.arange(21) - 10, indexing="ij")) * 0.03
    assert np.array_equal(ok[1:], (dist > 0.15 + 1e-9)[1:])
    assert not ok[0].any()  # unknown


def test_planner_refuses_a_truth_on_another_grid():
    truth = _truth((10, 10), (0.0, 0.0), [])
    with pytest.raises(InputError, match="same 2-D grid"):
        planner_metrics(
            np.zeros((9, 10), np.int8), truth, origin=(0, 0), resolution=CELL, start=(0, 0)
        )


#: two boxes of 5 and 20 cm beside a straight drive along y = 0, seen by the scan line at -45°
DRIVE_BOXES = [(1.6, 0.3, 2.0, 0.7, 0.05), (2.4, -0.7, 2.8, -0.3, 0.2)]


@pytest.fixture(scope="module")
def drive_map():
    block = drive_log(n_scans=500, boxes=DRIVE_BOXES, noise=0.003, seed=7)
    pipe = MapPipeline(None, None, "none")
    pipe.push(block)
    layers = pipe.finish()
    truth = _truth(layers.shape, layers.origin, DRIVE_BOXES)
    return layers, truth, block.pose[:, :2]


def test_the_pipelines_map_blocks_every_box_and_an_outline_gap_opens_it(drive_map):
    """Fails when the default map (the avoidance layer the Nav2 export writes) leaves a way onto
    a box: an outline gap wider than the robot."""
    layers, truth, route = drive_map
    got = _check(layers, truth, start=route)
    assert [o["verdict"] for o in got["objects"]] == ["blocked", "blocked"]
    assert got["planner_safe"] and got["start_offset_m"] < 1.0
    # the scorer sees a gap: cut a 0.4 m wide lane through the avoidance cells of the 5 cm box
    cut = MapLayers(
        origin=layers.origin, cell=layers.cell, quantum=layers.quantum, layers=dict(layers.layers)
    )
    avoid = layers.layers["avoidance"].copy()
    xs = layers.origin[0] + (np.arange(layers.shape[0]) + 0.5) * layers.cell
    ys = layers.origin[1] + (np.arange(layers.shape[1]) + 0.5) * layers.cell
    lane = ((xs > 1.6) & (xs < 2.0))[:, None] & ((ys > 0.0) & (ys < 0.55))[None, :]
    avoid[lane & (avoid >= 1)] = 0
    cut.layers["avoidance"] = avoid
    opened = _check(cut, truth, start=route)
    assert opened["planner_reachable"] == ["box-1"]


def test_a_ramp_side_is_an_obstacle_from_min_height_on():
    # a 6 m ramp rising to 15 cm, 0.6 m wide: its side steps are 4–5 cm over 0.4 m
    shape = (260, 60)
    heights = np.zeros(shape)
    ids = np.zeros(shape, np.int32)
    x = (np.arange(200) + 0.5) * CELL
    heights[30:230, 20:40] = (0.15 * x / 6.0)[:, None]
    ids[30:230, 20:40] = 1
    ramp = {"id": 1, "name": "ramp", "kind": "ramp", "height": 0.15, "obstacle": False}
    truth = MapTruth(heights, np.zeros(shape, np.int8), ids, (ramp,))
    occ = np.zeros(shape, np.int8)
    high = np.zeros(shape, bool)
    high[30:230, 20:40] = heights[30:230, 20:40] >= 0.05
    occ[ndimage.binary_dilation(high, np.ones((3, 3), bool))] = 100  # marked from 5 cm on
    kw = {"origin": (0, 0), "resolution": CELL, "start": (0.3, 0.3)}
    assert planner_metrics(occ, truth, **kw)["objects"][0]["verdict"] == "blocked"
    low = planner_metrics(occ, truth, min_height=0.04, **kw)["objects"][0]
    assert low["verdict"] == "reachable" and low["reachable_steps"] > 0
    occ[:] = 0  # nothing marked: the robot drives into its 15 cm far face
    assert planner_metrics(occ, truth, **kw)["objects"][0]["verdict"] == "reachable"
