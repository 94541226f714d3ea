"""Segmentation for avoidance (the paper's Fig. 6c): the obstacle memory of eq. (13) turned into
the map a planner drives on. Pure numpy/scipy.

Eq. (13) marks a cell where eq. (12) fires, which on a flat-topped box is its outline only — and
only where the scans saw the step: the outline has gaps wider than a robot, and the box top
between them reads as free space. A ditch is worse: its near edge drops into a shadow the laser
never sees, so nothing fires there at all. `avoidance_layer` adds, to the memory's obstacle cells:

1. **raised and sunken regions**: observed cells at least `threshold` above the local ground
   (the grey opening of the heights over `ground_window` metres, which removes anything raised
   and narrower than the window and follows a slope) or below it (its grey closing after the
   opening: a box beside a shadow makes no valley) — joined to an obstacle cell of the memory
   (a box top between the pieces of its outline; isolated noise is left alone);
2. **closed regions**: the obstacle cells grown by a disc of `robot_radius` (outline pieces
   closer than the robot is wide are joined) and every hole they enclose up to `max_fill_area`
   m² filled, out to the outline and across its gaps (a box whose top rule 1 cannot tell from
   the ground: wider than the window, or its top unseen) when one obstacle encloses it; larger
   holes (a walled yard) and the space between several obstacles stay;
3. **negative obstacles**: a shadow — a connected unobserved region of at least `min_shadow_area`
   m² inside the observed area — whose observed border is nowhere `threshold` above the
   border's median (no raised occluder casts it) and whose far side is seen at least `threshold`
   below it (only a drop explains it) makes its border cells obstacle edges; so does any shadow
   touching a sunken region of rule 1 (the unseen part of a ditch whose bottom was seen); and,
   locally, an observed cell within two cells of a solid shadow (unobserved cells surviving a
   3 × 3 opening, at least `min_shadow_area` m², the unseen space around the map too) standing
   `threshold` above at least `drop_cells` such cells across the shadow within `drop_reach`
   metres is the top of a drop whose face the laser did not see (a ramp's or a kerb's side
   falling into its own shadow, a ditch's near edge whose shadow joins the unseen space);
   tops in runs of fewer than `drop_cells` cells are noise.

Only obstacle components of at least `min_cells` cells (the segmentation's ``min_cells``) seed
rules 1 and 2: a stray marked cell stays what it is and does not grow.

Unobserved cells stay unknown (−1) and cells below the threshold stay free: a bump lower than
`threshold` is passable. Added cells get the value `mark` (the memory's own values are kept).
"""

from __future__ import annotations

import numpy as np
from scipy import ndimage

from workbench.errors import InputError

__all__ = ["RULES", "avoidance_layer"]

#: the three rules of the module docstring, in order
RULES = ("height", "closed", "shadow")

_EIGHT = np.ones((3, 3), bool)


def _disc(radius_cells: float) -> np.ndarray:
    r = int(np.floor(radius_cells))
    yy, xx = np.mgrid[-r : r + 1, -r : r + 1]
    return xx * xx + yy * yy <= radius_cells * radius_cells + 1e-9


def _ground(height: np.ndarray, size: int, *, lower: bool) -> np.ndarray:
    """Grey opening (`lower`) or closing of `height` over size × size cells, both passes over the
    known cells only (an unobserved shadow is no surface to bridge); NaN where none."""
    known = np.isfinite(height)
    first, second = (
        (ndimage.minimum_filter, ndimage.maximum_filter)
        if lower
        else (ndimage.maximum_filter, ndimage.minimum_filter)
    )
    fill = np.inf if lower else -np.inf
    a = first(np.where(known, height, fill), size=size, mode="constant", cval=fill)
    b = second(np.where(known, a, -fill), size=size, mode="constant", cval=-fill)
    return np.where(np.isfinite(b), b, np.nan)


def _joined(region: np.ndarray, marked: np.ndarray) -> np.ndarray:
    """The 8-connected components of `region` that touch a `marked` cell."""
    labels, count = ndimage.label(region, structure=_EIGHT)
    if count == 0:
        return region
    touch = np.unique(labels[ndimage.binary_dilation(marked, _EIGHT) & region])
    return np.isin(labels, touch[touch > 0])


def avoidance_layer(
    memory: np.ndarray,
    height: np.ndarray,
    *,
    cell: float,
    threshold: float = 0.04,
    robot_radius: float = 0.15,
    ground_window: float = 0.9,
    max_fill_area: float = 1.0,
    min_shadow_area: float = 0.1,
    drop_reach: float = 0.3,
    drop_cells: int = 3,
    min_cells: int = 4,
    rules: tuple[str, ...] = RULES,
    observed: np.ndarray | None = None,
    mark: int = 1,
) -> np.ndarray:
    """The avoidance segmentation of the module docstring, (n_x, n_y) int8 like the memory.

    Parameters
    ----------
    memory : (n_x, n_y) int — eq. (13): −1 unknown, 0 free, ≥ 1 obstacle.
    height : (n_x, n_y) float — metres (the smoothed height where observed), NaN unknown.
    cell : m; threshold : m (eq. 12's step); robot_radius : m.
    ground_window : m — the local ground removes anything narrower (the largest object).
    max_fill_area : m² — larger enclosed holes are not filled.
    min_shadow_area : m² — smaller unobserved holes are sampling gaps, not shadows.
    drop_reach : m; drop_cells — rule 3's local drop: a border cell `threshold` above this many
        border cells of its shadow within this distance.
    observed : bool, optional — the observed cells (default memory ≥ 0).
    """
    memory = np.asarray(memory)
    height = np.asarray(height, np.float64)
    if memory.ndim != 2 or height.shape != memory.shape:
        msg = f"avoidance_layer: memory {memory.shape} and height {height.shape} must be the same 2-D shape"
        raise InputError(msg)
    if cell <= 0 or robot_radius < 0 or ground_window <= 0:
        msg = (
            f"avoidance_layer: cell {cell} and ground_window {ground_window} must be positive, "
            f"robot_radius {robot_radius} not negative"
        )
        raise InputError(msg)
    seen = (memory >= 0) if observed is None else np.asarray(observed, bool)
    out = np.asarray(memory, np.int8).copy()
    marked = _large(memory >= 1, min_cells)
    if not marked.any() or not seen.any():
        return out
    h = np.where(seen, height, np.nan)
    size = max(3, round(ground_window / cell) | 1)
    ground = _ground(h, size, lower=True)  # raised objects removed
    raised = seen & (h - ground >= threshold)
    sunken = seen & (_ground(ground, size, lower=False) - h >= threshold)  # then the ditches
    obstacle = marked.copy()
    if "height" in rules:
        obstacle |= _joined(raised | sunken | marked, marked)
    if "closed" in rules:
        _close(obstacle, robot_radius / cell, max_fill_area / (cell * cell))
    if "shadow" in rules:
        sunk = _joined(sunken | marked, marked) & sunken if "height" in rules else None
        _shadows(
            obstacle,
            seen,
            h,
            threshold,
            min_shadow_area / (cell * cell),
            sunk,
            reach_cells=drop_reach / cell,
            drop_cells=drop_cells,
        )
    new = obstacle & (memory < 1) & seen
    out[new] = mark
    return out


def _close(obstacle: np.ndarray, radius_cells: float, max_cells: float) -> None:
    """Rule 2 in place: the obstacle cells grown by a disc (gaps narrower than the robot shut),
    every hole of the grown mask of at most `max_cells` cells grown back by the disc (reaching
    the outline's inner edge and the gaps) and marked."""
    disc = _disc(radius_cells)
    pad = disc.shape[0]
    grown = ndimage.binary_dilation(np.pad(obstacle, pad), structure=disc)
    inner = ndimage.binary_fill_holes(grown) & ~grown
    holes, n_holes = ndimage.label(inner, structure=_EIGHT)
    if not n_holes:
        return
    small = np.bincount(holes.ravel(), minlength=n_holes + 1) <= max_cells
    small[0] = False
    # only a hole one obstacle encloses (a box's outline), not the space between several
    parts, _ = ndimage.label(np.pad(obstacle, pad), structure=_EIGHT)
    reach = _disc(radius_cells + 2)  # (the holes lie more than the radius from the obstacles)
    ring = ndimage.binary_dilation(inner, structure=reach) & (parts > 0)
    near = ndimage.grey_dilation(holes, footprint=reach)  # the hole each ring cell is next to
    pairs = np.unique(np.stack([near[ring], parts[ring]]), axis=1)
    owners = np.bincount(pairs[0][pairs[0] > 0], minlength=n_holes + 1)
    small &= owners == 1
    inside = ndimage.binary_dilation(small[holes], structure=disc)
    obstacle |= inside[pad:-pad, pad:-pad]


def _shadows(
    obstacle: np.ndarray,
    seen: np.ndarray,
    h: np.ndarray,
    threshold: float,
    min_cells: float,
    sunken: np.ndarray | None = None,
    *,
    reach_cells: float = 0.0,
    drop_cells: int = 3,
) -> None:
    """Rule 3 in place: the observed border of every shadow only a drop explains — one that
    touches a sunken region of rule 1 (the unseen part of a ditch whose bottom was seen), or
    one of at least `min_cells` whose border says so (`_drop`); then the local drops
    (`_local_drops`)."""
    shadows, n_shadows = ndimage.label(~seen, structure=_EIGHT)
    if not n_shadows:
        return
    outside = set(np.unique(shadows[_edge(seen.shape)]).tolist())
    size = np.bincount(shadows.ravel(), minlength=n_shadows + 1)
    for k, sl in enumerate(ndimage.find_objects(shadows), start=1):
        if sl is None or k in outside:
            continue
        grow = tuple(slice(max(s.start - 1, 0), s.stop + 1) for s in sl)
        hole = shadows[grow] == k
        border = ndimage.binary_dilation(hole, _EIGHT) & seen[grow]
        if sunken is not None and sunken[grow][border].any():
            obstacle[grow] |= border
            continue
        if size[k] < min_cells:
            continue
        ring = h[grow][border]
        ring = ring[np.isfinite(ring)]
        if ring.size and _drop(ring, threshold):
            obstacle[grow] |= border
    if reach_cells > 0:
        obstacle |= _local_drops(seen, h, threshold, min_cells, reach_cells, drop_cells)


def _local_drops(
    seen: np.ndarray,
    h: np.ndarray,
    threshold: float,
    min_cells: float,
    reach_cells: float,
    drop_cells: int,
) -> np.ndarray:
    """Rule 3's local drops. The solid shadows — the unobserved cells that survive a 3 × 3
    opening (not the sieve that sparse scans leave far away), in components of at least
    `min_cells`, the unseen space around the map too —; the observed cells within two cells of one
    (its edge); an edge cell standing `threshold` above at least `drop_cells` edge cells of the
    same shadow within `reach_cells` (cell centres) across it (the midpoint between them in
    the shadow) is the top of a drop whose face the laser did not see. Tops in runs of fewer
    than `drop_cells` cells are left out (noise)."""
    from scipy.spatial import cKDTree

    tops = np.zeros(seen.shape, bool)
    solid, n_solid = ndimage.label(ndimage.binary_opening(~seen, _EIGHT), structure=_EIGHT)
    if not n_solid:
        return tops
    size = np.bincount(solid.ravel(), minlength=n_solid + 1)
    for k, sl in enumerate(ndimage.find_objects(solid), start=1):
        if sl is None or size[k] < min_cells:
            continue
        grow = tuple(slice(max(s.start - 2, 0), s.stop + 2) for s in sl)
        hole = solid[grow] == k
        hg = h[grow]
        edge = ndimage.binary_dilation(hole, _EIGHT, iterations=2) & seen[grow] & np.isfinite(hg)
        ms, ns = np.nonzero(edge)
        if ms.size <= drop_cells:
            continue
        z = hg[ms, ns]
        # only a cell `threshold` above the `drop_cells`-th lowest can be a top
        low_z = np.partition(z, drop_cells - 1)[drop_cells - 1]
        candidates = np.nonzero(z >= low_z + threshold)[0]
        if not candidates.size:
            continue
        tree = cKDTree(np.column_stack([ms, ns]))
        points = np.column_stack([ms[candidates], ns[candidates]])
        found = tops[grow]
        for i, near in zip(candidates, tree.query_ball_point(points, reach_cells), strict=True):
            near = np.asarray(near)
            low = near[z[near] <= z[i] - threshold]
            if low.size < drop_cells:
                continue
            mid_m = (ms[i] + ms[low] + 1) // 2
            mid_n = (ns[i] + ns[low] + 1) // 2
            if np.count_nonzero(hole[mid_m, mid_n]) >= drop_cells:
                found[ms[i], ns[i]] = True
    return _large(tops, drop_cells)


def _large(mask: np.ndarray, min_cells: int) -> np.ndarray:
    """The 8-connected components of `mask` with at least `min_cells` cells."""
    labels, count = ndimage.label(mask, structure=_EIGHT)
    if count == 0:
        return mask
    keep = np.bincount(labels.ravel(), minlength=count + 1) >= min_cells
    keep[0] = False
    return keep[labels]


def _drop(ring: np.ndarray, threshold: float) -> bool:
    """A shadow's observed border that only a drop explains: nothing `threshold` above its
    median (no raised occluder), and a far side seen at least `threshold` below it."""
    median = float(np.median(ring))
    return bool(ring.max() - median < threshold and median - ring.min() >= threshold)


def _edge(shape: tuple[int, int]) -> np.ndarray:
    edge = np.zeros(shape, bool)
    edge[0, :] = edge[-1, :] = edge[:, 0] = edge[:, -1] = True
    return edge
