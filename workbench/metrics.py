"""The one reading scorer and the one map scorer: every figure of demo, report, compare, paper
and the experiments comes from here, so two of them can never disagree on the same run.

Readings (`score_readings`, `reading_metrics`): a filter's decision against ground-truth labels
(simulator or hand-labelled data), always over the readings that have a range. Per artifact class
(mixed pixel, impulse, dropout, garbled) the fraction removed; the fraction of valid readings
lost, split by readings on obstacles and on the ground (losing an obstacle's points is the costly
error); precision / recall / F1 of "reject".

Maps (`map_metrics`): a height map and obstacle memory (eq. 7, 12, 13) against the true height
field and objects: objects found (lenient: any marked cell on or next to the object; strict: a
fraction of its seen footprint cells marked), false obstacle cells on free ground, height RMSE on
known cells, step-cell recall and precision. Pure numpy and scipy.ndimage.

The planner check (`planner_metrics`): would a robot planning on the exported map drive into the
objects? The map is what Nav2 reads back from the exported ``.yaml``/``.pgm`` (map_server's
trinary rule: `workbench.io.nav2.read_nav2` / `exported_occupancy` give the occupancy grid, 100
occupied / 0 free / −1 unknown); the robot is a disc. As Nav2's costmap does, every occupied
cell is inflated by the robot radius (a cell whose centre lies within `robot_radius` of an
occupied cell's centre is in collision); only free cells outside the inflation are passable —
unknown cells are not (Nav2's ``allow_unknown: false``); the robot reaches every passable cell
8-connected to its start. Per static object of the truth: an obstacle (flagged ``obstacle``, or
with a true step such as a ramp's far face; at least `min_height` high or deep) is
``reachable`` when the robot's centre can reach one of its true step cells of at least
`min_height` (eq. 12 on the true heights, on or next to its footprint: where its body would hit
the box or drop into the ditch; for a box the step ring has to be crossed to reach its top; the
part of a ramp's side lower than `min_height` is in the 4–5 cm band where neither verdict is
asked, as for a 4.5 cm box), else ``blocked``; an object below `threshold` (a bump the robot drives over) is ``passable`` when
at least `passable_fraction` of its footprint cells are reachable, else ``not passable``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from workbench.errors import InputError
from workbench.scan import LABEL_NAMES, Label

__all__ = [
    "ARTIFACT_CLASSES",
    "ROBOT_RADIUS",
    "MapTruth",
    "format_comparison",
    "format_metrics",
    "map_metrics",
    "map_truth",
    "passable_cells",
    "planner_metrics",
    "reachable_cells",
    "reading_metrics",
    "score_readings",
]

#: label values of the artifacts a filter should remove
ARTIFACT_CLASSES = {
    "mixed": Label.MIXED,
    "impulse": Label.IMPULSE,
    "dropout": Label.DROPOUT,
    "garbled": Label.GARBLED,
}


def _fraction(num: int, den: int) -> float:
    return num / den if den else float("nan")


def _mask(name: str, value: Any, shape: tuple[int, ...]) -> np.ndarray:
    arr = np.asarray(value)
    if arr.shape != shape:
        msg = f"reading_metrics: {name} must have the labels' shape {shape}, got {arr.shape}"
        raise InputError(msg)
    if arr.dtype != bool:
        msg = f"reading_metrics: {name} must be bool, got dtype {arr.dtype}"
        raise InputError(msg)
    return arr


def reading_metrics(
    labels: np.ndarray,
    keep: np.ndarray,
    *,
    valid_mask: np.ndarray,
    obstacle_mask: np.ndarray | None = None,
) -> dict[str, float | int]:
    """Score `keep` against `labels` over the readings of `valid_mask` (see `score_readings`,
    which takes the mask from the block's ranges).

    Parameters
    ----------
    labels : (n_scans, n_beams) uint8 — 0 valid, 1 mixed, 2 impulse, 3 dropout, 4 garbled.
    keep : (n_scans, n_beams) bool — the filter's decision (True = kept).
    valid_mask : (n_scans, n_beams) bool — the readings to score: ``np.isfinite(ranges)``, so
        that readings with no range (which no filter can keep) do not count as correct
        rejections. Required: scoring every reading inflates precision and F1.
    obstacle_mask : (n_scans, n_beams) bool, optional — readings whose true hit is on an
        obstacle (the rest count as ground); adds the valid-loss split.

    Returns
    -------
    dict with ``n_scored``, ``kept``; per class c in mixed / impulse / dropout / garbled
    ``n_<c>`` and ``<c>_removed`` (fraction of them removed; dropouts are readings without a
    range, so they are counted over every reading, inside the mask or not, and a filter removes
    them all unless it invents a range); ``n_valid`` and ``valid_lost``
    (fraction of valid readings removed); with an obstacle mask ``n_valid_obstacle``,
    ``valid_lost_obstacle``, ``n_valid_ground``, ``valid_lost_ground``; and for "reject" (the
    positive class: any artifact) ``tp fp fn tn precision recall f1``. A fraction over no
    readings is NaN.
    """
    labels = np.asarray(labels)
    if labels.ndim != 2:
        msg = f"reading_metrics: labels must be (n_scans, n_beams), got shape {labels.shape}"
        raise InputError(msg)
    keep = _mask("keep", keep, labels.shape)
    scored = _mask("valid_mask", valid_mask, labels.shape)
    unknown = np.setdiff1d(np.unique(labels), list(LABEL_NAMES))
    if unknown.size:
        msg = (
            f"reading_metrics: unknown label value {int(unknown[0])} (known: {sorted(LABEL_NAMES)})"
        )
        raise InputError(msg)
    removed = scored & ~keep
    out: dict[str, float | int] = {
        "n_scored": int(scored.sum()),
        "kept": _fraction(int((scored & keep).sum()), int(scored.sum())),
    }
    for name, value in ARTIFACT_CLASSES.items():
        # a dropout has no range, so it is outside any valid mask: counted over every reading
        members = (labels == value) if value == Label.DROPOUT else scored & (labels == value)
        out[f"n_{name}"] = int(members.sum())
        out[f"{name}_removed"] = _fraction(int((members & ~keep).sum()), int(members.sum()))
    valid = scored & (labels == Label.VALID)
    out["n_valid"] = int(valid.sum())
    out["valid_lost"] = _fraction(int((valid & removed).sum()), int(valid.sum()))
    if obstacle_mask is not None:
        obstacle = _mask("obstacle_mask", obstacle_mask, labels.shape)
        for part, sel in (("obstacle", obstacle), ("ground", ~obstacle)):
            members = valid & sel
            out[f"n_valid_{part}"] = int(members.sum())
            out[f"valid_lost_{part}"] = _fraction(
                int((members & removed).sum()), int(members.sum())
            )
    artifact = scored & (labels != Label.VALID)
    tp = int((artifact & removed).sum())
    fp = int((valid & removed).sum())
    fn = int((artifact & ~removed).sum())
    tn = int((valid & ~removed).sum())
    precision = _fraction(tp, tp + fp)
    recall = _fraction(tp, tp + fn)
    f1 = (
        2 * precision * recall / (precision + recall)
        if np.isfinite(precision) and np.isfinite(recall) and precision + recall > 0
        else float("nan")
    )
    out.update(tp=tp, fp=fp, fn=fn, tn=tn, precision=precision, recall=recall, f1=f1)
    return out


def score_readings(
    block: Any, keep: np.ndarray | None = None, *, obstacle_mask: np.ndarray | None = None
) -> dict[str, float | int]:
    """`reading_metrics` of a labelled `ScanBlock`: its labels, `keep` (default the block's own
    decision) and the valid mask ``np.isfinite(block.ranges)`` — the one way every command and
    study scores readings.

    Examples
    --------
    >>> import numpy as np
    >>> from workbench.scan import ScanBlock
    >>> block = ScanBlock(
    ...     t=np.zeros(1), ranges=np.array([[1.0, np.nan, 5.0, 1.0]]), angles=np.zeros(4),
    ...     pan=np.zeros(1), tilt=np.zeros(1), labels=np.array([[0, 3, 2, 0]], np.uint8),
    ...     keep=np.array([[True, False, False, True]]))
    >>> m = score_readings(block)
    >>> m["n_scored"], m["impulse_removed"], m["dropout_removed"], m["f1"]
    (3, 1.0, 1.0, 1.0)
    """
    if block.labels is None:
        msg = "score_readings: the block has no labels (simulated or hand-labelled data needed)"
        raise InputError(msg)
    keep = block.keep if keep is None else keep
    if keep is None:
        msg = "score_readings: no decision to score: pass keep or a block with keep"
        raise InputError(msg)
    return reading_metrics(
        block.labels, keep, valid_mask=np.isfinite(block.ranges), obstacle_mask=obstacle_mask
    )


# -- maps -----------------------------------------------------------------------------------------
@dataclass(frozen=True)
class MapTruth:
    """The truth a map is scored against, on the map's own grid (axis 0 = world x, axis 1 = y).

    heights : (n_x, n_y) float64 — metres, the true top surface; NaN outside the scene.
    obstacle : (n_x, n_y) int8 — +1 positive obstacle, −1 negative, 0 free.
    object_ids : (n_x, n_y) int32 — 0 ground, k ≥ 1 the object of id k, −1 no surface.
    objects : records of the objects (``id name kind height obstacle moving``, as
        `Scene.objects_truth`); moving ones are not scored as objects.
    moving : (n_x, n_y) bool — cells a moving object crossed (and a margin): left out of the
        free ground, and an obstacle region there counts as right.
    """

    heights: np.ndarray
    obstacle: np.ndarray
    object_ids: np.ndarray
    objects: tuple[dict[str, Any], ...] = ()
    moving: np.ndarray | None = field(default=None)


def map_truth(scene: Any, layers: Any, *, times: np.ndarray | None = None) -> MapTruth:
    """The `MapTruth` of a simulated scene on `layers`' grid; with `times` (s) the cells its
    pedestrians covered then (their disc plus one cell, grown by one cell) are `moving`.

    `scene` is anything with the simulator's ``ground_truth(origin, cell, shape)``,
    ``objects_truth()`` and ``pedestrian_positions(times)`` (the core does not import it).
    """
    from scipy import ndimage

    gt = scene.ground_truth(layers.origin, layers.cell, layers.shape)
    objects = tuple(scene.objects_truth())
    moving = np.zeros(layers.shape, bool)
    if times is not None and len(times):
        xs, ys = layers.cell_centres()
        radius = {o["id"]: 0.5 * (o["bbox"][2] - o["bbox"][0]) for o in objects}
        for pid, positions in scene.pedestrian_positions(np.asarray(times, float)).items():
            r = radius[pid] + layers.cell
            for x, y in np.unique(np.round(positions, 2), axis=0):
                m0, m1 = np.searchsorted(xs, [x - r, x + r])
                n0, n1 = np.searchsorted(ys, [y - r, y + r])
                if m1 > m0 and n1 > n0:
                    disc = (xs[m0:m1, None] - x) ** 2 + (ys[None, n0:n1] - y) ** 2 <= r * r
                    moving[m0:m1, n0:n1] |= disc
        if moving.any():
            moving = ndimage.binary_dilation(moving, _RING)
    return MapTruth(gt.heights, gt.obstacle, gt.object_ids, objects, moving)


_RING = np.ones((3, 3), bool)  # 8-connected, as the segmentation and eq. (12)'s 3 x 3


def map_metrics(
    layers: Any,
    truth: MapTruth,
    *,
    threshold: float = 0.04,
    min_height: float = 0.05,
    strict_fraction: float = 0.5,
    marked: np.ndarray | None = None,
    layer: str | None = None,
) -> dict[str, Any]:
    """A height map and obstacle memory against the truth (eq. 7, 12, 13).

    Parameters
    ----------
    layers : `MapLayers` with ``hits`` (observed where > 0), ``memory`` (obstacle where ≥ 1)
        and ``height`` (metres, NaN unknown).
    truth : `MapTruth` on the same grid (`map_truth` builds it from a simulated scene).
    threshold : float — metres; eq. (12) on the true heights above it is a true step.
    min_height : float — metres; objects at least this high (or deep) and flagged ``obstacle``
        are the ones a map must find.
    strict_fraction : float — the strict criterion: the share of an object's true obstacle
        cells (its true step cells within one cell of its footprint: what a perfect map marks)
        seen by the scans that must be marked.
    marked : (n_x, n_y) bool, optional — the cells to score as obstacles instead of
        ``layer ≥ 1`` (e.g. every cell ever marked during a drive).
    layer : the obstacle layer scored: None = ``avoidance`` (what the Nav2 export writes and a
        planner reads) when the map has it, else ``memory`` (eq. 13).

    Returns
    -------
    dict — ``layer`` (the one scored), ``observed_cells``, ``obstacle_cells``;
    ``objects`` (one record per static object: name, kind, height, obstacle, ``counts`` (an
    obstacle ≥ `min_height`), ``seen`` (≥ 3 observed cells on or next to it), ``found`` (lenient:
    a marked cell on or next to it), ``footprint_fraction``, ``found_strict``);
    ``objects_seen``, ``objects_found``, ``objects_found_strict``, ``object_recall``,
    ``object_recall_strict`` over the counted objects seen;
    ``free_cells`` (observed ground at least two cells from any object, step or moving object),
    ``false_obstacles`` and ``false_obstacle_fraction`` (marked free cells);
    ``height_rmse_m`` / ``height_bias_m`` of the map height on the known cells (observed, a
    height in map and truth) off the true steps and moving objects;
    ``step_recall`` (observed true step cells with a marked cell within one cell),
    ``step_precision`` (marked cells within one cell of a true step or obstacle);
    ``obstacle_regions`` (8-connected marked regions) and ``object_precision`` (the share of
    them touching a true step, obstacle or moving object). A fraction over nothing is NaN.

    Examples
    --------
    >>> import numpy as np
    >>> from workbench.maps.layers import MapLayers
    >>> heights = np.zeros((9, 9)); heights[3:6, 3:6] = 0.2  # a 20 cm box
    >>> ids = np.zeros((9, 9), np.int32); ids[3:6, 3:6] = 1
    >>> box = {"id": 1, "name": "box", "kind": "box", "height": 0.2, "obstacle": True,
    ...        "moving": False}
    >>> truth = MapTruth(heights, (ids > 0).astype(np.int8), ids, (box,))
    >>> memory = np.zeros((9, 9), np.int8); memory[2, 2:7] = 2  # one side of its outline
    >>> layers = MapLayers(origin=np.zeros(2), cell=0.03, quantum=0.02, layers={
    ...     "height": heights.copy(), "hits": np.ones((9, 9), np.int32), "memory": memory})
    >>> m = map_metrics(layers, truth)
    >>> m["objects_found"], m["objects_found_strict"], round(m["objects"][0]["footprint_fraction"], 2)
    (1, 0, 0.21)
    >>> layers.layers["memory"][2:7, 2:7] = 2  # its whole outline (5 of 24 cells before)
    >>> map_metrics(layers, truth)["object_recall_strict"]
    1.0
    """
    from scipy import ndimage

    from workbench.maps.gradient import gradient

    if layer is None:
        layer = "avoidance" if "avoidance" in layers.layers else "memory"
    observed = np.asarray(layers.layers["hits"]) > 0
    memory_marked = np.asarray(layers.layers[layer]) >= 1
    marked = (memory_marked if marked is None else np.asarray(marked, bool)) & observed
    heights = np.asarray(truth.heights, np.float64)
    inside = np.isfinite(heights)
    moving = np.zeros(heights.shape, bool) if truth.moving is None else truth.moving
    true_step = inside & (gradient(np.where(inside, heights, np.nan)) > threshold)
    true_any = true_step | (truth.obstacle != 0)
    on_objects = truth.object_ids > 0
    free = observed & inside & (truth.object_ids == 0) & ~moving
    free &= ~ndimage.binary_dilation(true_step | on_objects, _RING, iterations=2)
    near_marked = ndimage.binary_dilation(marked, _RING)
    near_true = ndimage.binary_dilation(true_any, _RING)
    steps_seen = true_step & observed
    regions, n_regions = ndimage.label(marked, structure=_RING)
    right = np.unique(regions[(near_true | moving) & marked])
    out: dict[str, Any] = {
        "layer": layer,
        "observed_cells": int(observed.sum()),
        "obstacle_cells": int(marked.sum()),
        "step_recall": _frac(int((steps_seen & near_marked).sum()), int(steps_seen.sum())),
        "step_precision": _frac(int((marked & near_true).sum()), int(marked.sum())),
        "free_cells": int(free.sum()),
        "false_obstacles": int((marked & free).sum()),
        "false_obstacle_fraction": _frac(int((marked & free).sum()), int(free.sum())),
        "obstacle_regions": int(n_regions),
        "object_precision": _frac(int((right > 0).sum()), int(n_regions)),
    }
    height = np.asarray(layers.layers["height"], np.float64)
    known = observed & inside & np.isfinite(height) & ~moving
    known &= ~ndimage.binary_dilation(true_step, _RING)
    err = height[known] - heights[known]
    out["height_rmse_m"] = float(np.sqrt(np.mean(err**2))) if err.size else math.nan
    out["height_bias_m"] = float(np.mean(err)) if err.size else math.nan
    records = []
    for ob in truth.objects:
        if ob.get("moving"):
            continue
        region = ndimage.binary_dilation(truth.object_ids == ob["id"], _RING)
        outline = region & true_step & observed
        fraction = _frac(int((outline & marked).sum()), int(outline.sum()))
        records.append(
            {
                "name": ob["name"],
                "kind": ob.get("kind", ""),
                "height": float(ob["height"]),
                "obstacle": bool(ob.get("obstacle", True)),
                "counts": bool(ob.get("obstacle", True) and abs(ob["height"]) >= min_height),
                "seen": bool((region & observed).sum() >= 3),
                "found": bool((region & marked).any()),
                "footprint_fraction": fraction,
                "found_strict": bool(math.isfinite(fraction) and fraction >= strict_fraction),
            }
        )
    counted = [r for r in records if r["counts"] and r["seen"]]
    found = sum(r["found"] for r in counted)
    strict = sum(r["found_strict"] for r in counted)
    out.update(
        objects=records,
        objects_seen=len(counted),
        objects_found=found,
        objects_found_strict=strict,
        object_recall=_frac(found, len(counted)),
        object_recall_strict=_frac(strict, len(counted)),
    )
    return out


# -- the planner check (module docstring) -------------------------------------------------------
#: m — a small robot's radius (the issue's planner check)
ROBOT_RADIUS = 0.15
_EIGHT = np.ones((3, 3), bool)


def passable_cells(
    occupancy: np.ndarray, *, resolution: float, robot_radius: float = ROBOT_RADIUS
) -> np.ndarray:
    """Free cells (0 ≤ occupancy < 100) farther than `robot_radius` from every occupied cell
    (occupancy ≥ 100), cell centre to cell centre. (n_x, n_y) bool."""
    from scipy import ndimage

    occ = np.asarray(occupancy)
    occupied = occ >= 100
    free = (occ >= 0) & ~occupied
    if not occupied.any():
        return free
    distance = ndimage.distance_transform_edt(~occupied, sampling=float(resolution))
    return free & (distance > float(robot_radius) + 1e-9)


def _seed(passable: np.ndarray, start: np.ndarray, origin: np.ndarray, res: float):
    """The start cell: the first point of `start` (a point or a route) on a passable cell, else
    the passable cell nearest the first point. None when nothing is passable."""
    from scipy import ndimage

    if not passable.any():
        return None
    cells = np.floor((start - origin[None, :]) / res).astype(np.int64)
    shape = np.array(passable.shape)
    inside = np.all((cells >= 0) & (cells < shape[None, :]), axis=1)
    for m, n in cells[inside]:
        if passable[m, n]:
            return int(m), int(n)
    _, (im, in_) = ndimage.distance_transform_edt(~passable, return_indices=True)
    m, n = np.clip(cells[0], 0, shape - 1)
    return int(im[m, n]), int(in_[m, n])


def reachable_cells(
    occupancy: np.ndarray,
    *,
    origin: np.ndarray | tuple[float, float],
    resolution: float,
    start: np.ndarray | tuple[float, float],
    robot_radius: float = ROBOT_RADIUS,
) -> tuple[np.ndarray, tuple[int, int] | None]:
    """The cells the robot's centre reaches from `start` ((2,) world x, y or a (k, 2) route: the
    first route point on a passable cell, else the passable cell nearest the first point) and
    the start cell (None: nothing is passable). (n_x, n_y) bool."""
    from scipy import ndimage

    passable = passable_cells(occupancy, resolution=resolution, robot_radius=robot_radius)
    start_xy = np.asarray(start, np.float64).reshape(-1, 2)
    seed = _seed(passable, start_xy, np.asarray(origin, np.float64), float(resolution))
    if seed is None:
        return np.zeros(passable.shape, bool), None
    labels, _ = ndimage.label(passable, structure=_EIGHT)
    return labels == labels[seed], seed


def planner_metrics(
    occupancy: np.ndarray,
    truth: Any,
    *,
    origin: np.ndarray | tuple[float, float],
    resolution: float,
    start: np.ndarray | tuple[float, float],
    robot_radius: float = ROBOT_RADIUS,
    threshold: float = 0.04,
    min_height: float = 0.05,
    passable_fraction: float = 0.5,
) -> dict[str, Any]:
    """The planner check of the module docstring.

    Parameters
    ----------
    occupancy : (n_x, n_y) int — map_server's occupancy of the exported map (`read_nav2`).
    truth : `workbench.metrics.MapTruth` on the same grid (heights, object_ids, objects).
    origin, resolution : the map's lower-left corner (world x, y) and cell size (m).
    start : (2,) or (k, 2) world x, y — the robot's start or its route.
    robot_radius : m — the inflation radius (0.15 m default).
    threshold : m — true steps are eq. (12) on the true heights above it; objects lower than it
        are bumps that must stay passable.
    min_height : m — obstacles at least this high (or deep) must be blocked.

    Returns
    -------
    dict — ``robot_radius``, ``start_cell`` ([m, n] or None), ``start_offset_m`` (from the first
    start point to the start cell's centre), ``reachable_cells``; ``objects`` (per static
    object: name, kind, height, ``verdict`` — ``blocked`` / ``reachable`` for the obstacles,
    ``passable`` / ``not passable`` for the bumps, None between —, ``reachable_steps`` and
    ``reachable_fraction`` of its footprint); ``planner_counted``, ``planner_blocked``,
    ``planner_reachable`` (names), ``planner_low``, ``planner_passable``; ``planner_safe``
    (every counted obstacle blocked).

    Examples
    --------
    >>> import numpy as np
    >>> from workbench.metrics import MapTruth
    >>> heights = np.zeros((40, 40)); heights[15:25, 15:25] = 0.2   # a 30 cm box, 20 cm high
    >>> ids = np.zeros((40, 40), np.int32); ids[15:25, 15:25] = 1
    >>> box = {"id": 1, "name": "box", "kind": "box", "height": 0.2, "obstacle": True}
    >>> truth = MapTruth(heights, (ids > 0).astype(np.int8), ids, (box,))
    >>> occ = np.zeros((40, 40), np.int8); occ[14:26, 14:26] = 100   # its footprint, occupied
    >>> planner_metrics(occ, truth, origin=(0, 0), resolution=0.03, start=(0.1, 0.1))["planner_safe"]
    True
    >>> occ[20:25, 20:25] = 0; occ[14:20, 14:20] = 0   # an outline of two sides, the rest free
    >>> planner_metrics(occ, truth, origin=(0, 0), resolution=0.03, start=(0.1, 0.1))["planner_reachable"]
    ['box']
    """
    from scipy import ndimage

    from workbench.maps.gradient import gradient

    occupancy = np.asarray(occupancy)
    heights = np.asarray(truth.heights, np.float64)
    if occupancy.ndim != 2 or heights.shape != occupancy.shape:
        msg = (
            f"planner_metrics: occupancy {occupancy.shape} and the truth {heights.shape} must be "
            "the same 2-D grid"
        )
        raise InputError(msg)
    reach, seed = reachable_cells(
        occupancy, origin=origin, resolution=resolution, start=start, robot_radius=robot_radius
    )
    inside = np.isfinite(heights)
    g = gradient(np.where(inside, heights, np.nan))
    true_step = inside & (g > threshold)
    high_step = inside & (g >= min_height - 1e-6)  # (float32 truth on disk)
    first = np.asarray(start, np.float64).reshape(-1, 2)[0]
    offset = math.nan
    if seed is not None:
        centre = np.asarray(origin, np.float64) + (np.array(seed) + 0.5) * float(resolution)
        offset = float(np.hypot(*(centre - first)))
    records = []
    for ob in truth.objects:
        if ob.get("moving"):
            continue
        footprint = np.asarray(truth.object_ids) == ob["id"]
        if not footprint.any():
            continue
        height = float(ob["height"])
        near = ndimage.binary_dilation(footprint, _EIGHT)
        steps = near & true_step
        n_steps = int((near & high_step & reach).sum())
        fraction = float((footprint & reach).sum() / footprint.sum())
        verdict = None
        if (ob.get("obstacle", True) or steps.any()) and abs(height) >= min_height:
            verdict = "reachable" if n_steps else "blocked"
        elif abs(height) < threshold:
            verdict = "passable" if fraction >= passable_fraction else "not passable"
        records.append(
            {
                "name": ob["name"],
                "kind": ob.get("kind", ""),
                "height": height,
                "verdict": verdict,
                "reachable_steps": n_steps,
                "reachable_fraction": fraction,
            }
        )
    counted = [r for r in records if r["verdict"] in ("blocked", "reachable")]
    low = [r for r in records if r["verdict"] in ("passable", "not passable")]
    reachable = [r["name"] for r in counted if r["verdict"] == "reachable"]
    return {
        "robot_radius": float(robot_radius),
        "start_cell": None if seed is None else [int(seed[0]), int(seed[1])],
        "start_offset_m": offset,
        "reachable_cells": int(reach.sum()),
        "objects": records,
        "planner_counted": len(counted),
        "planner_blocked": len(counted) - len(reachable),
        "planner_reachable": reachable,
        "planner_low": len(low),
        "planner_passable": sum(r["verdict"] == "passable" for r in low),
        "planner_safe": bool(seed is not None and not reachable),
    }


def _frac(num: int, den: int) -> float:
    return num / den if den else math.nan


def _missing(value: float | None) -> bool:
    """No figure: NaN, or None (NaN as a manifest's strict JSON stores it)."""
    return value is None or not np.isfinite(value)


def _pct(value: float | None) -> str:
    return "—" if _missing(value) else f"{100 * value:.2f} %"


def _num(value: float | None) -> str:
    return "—" if _missing(value) else f"{value:.3f}"


def format_metrics(metrics: Mapping[str, Any]) -> str:
    """A plain-text table of `reading_metrics` output, for the CLI."""
    rows = [("readings", "count", "removed")]
    for name in ARTIFACT_CLASSES:
        rows.append((name, str(metrics[f"n_{name}"]), _pct(metrics[f"{name}_removed"])))
    rows.append(("valid", str(metrics["n_valid"]), _pct(metrics["valid_lost"])))
    if "n_valid_obstacle" in metrics:
        rows.append(
            (
                "  on obstacles",
                str(metrics["n_valid_obstacle"]),
                _pct(metrics["valid_lost_obstacle"]),
            )
        )
        rows.append(
            ("  on ground", str(metrics["n_valid_ground"]), _pct(metrics["valid_lost_ground"]))
        )
    widths = [max(len(r[k]) for r in rows) for k in range(3)]
    lines = [f"{r[0]:<{widths[0]}}  {r[1]:>{widths[1]}}  {r[2]:>{widths[2]}}" for r in rows]
    lines.insert(1, "-" * len(lines[0]))
    lines.append(
        f"reject: precision {_num(metrics['precision'])}  recall {_num(metrics['recall'])}  "
        f"F1 {_num(metrics['f1'])}  (tp {metrics['tp']}, fp {metrics['fp']}, fn {metrics['fn']})"
    )
    lines.append(f"scored {metrics['n_scored']} readings, kept {_pct(metrics['kept'])}")
    return "\n".join(lines)


def format_comparison(results: Mapping[str, Mapping[str, Any]]) -> str:
    """One row per filter (name -> `reading_metrics` dict): removed per class, valid lost, F1."""
    cols = ["mixed_removed", "impulse_removed", "valid_lost"]
    head = ["filter", "mixed removed", "impulse removed", "valid lost"]
    split = any("valid_lost_obstacle" in m for m in results.values())
    if split:
        cols += ["valid_lost_obstacle", "valid_lost_ground"]
        head += ["lost on obstacles", "lost on ground"]
    head += ["precision", "recall", "F1"]
    rows = [head]
    for name, m in results.items():
        row = [name] + [_pct(m.get(c, float("nan"))) for c in cols]
        row += [_num(m["precision"]), _num(m["recall"]), _num(m["f1"])]
        rows.append(row)
    widths = [max(len(r[k]) for r in rows) for k in range(len(head))]
    lines = [
        "  ".join(
            f"{v:<{w}}" if k == 0 else f"{v:>{w}}"
            for k, (v, w) in enumerate(zip(r, widths, strict=True))
        )
        for r in rows
    ]
    lines.insert(1, "-" * len(lines[0]))
    return "\n".join(lines)
