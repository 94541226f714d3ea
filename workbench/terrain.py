"""Terrain analysis on the height map: the 3×3 step gradient of eq. (12), the obstacle memory of
eq. (13) with forgetting on the data clock, and the segmentation of obstacle cells into obstacles.

Two modes (DESIGN §5): ``metric`` (default) takes g on metric heights, gaps filled, against
0.04 m, so a 5 cm step is an obstacle and a 3 cm one is not; ``paper`` takes g on the quantised
heights (unknown = 0) against 2 quanta. Pure numpy/scipy.
"""

from __future__ import annotations

import functools
import math
from typing import Any, Literal

import numpy as np
from scipy import ndimage

from workbench.heightmap import (
    HeightMap,
    TileGrid,
    fill_gaps,
    gaussian_kernel,
    quantise,
    smooth,
)
from workbench.maplayers import MapLayers

__all__ = [
    "ObstacleMemory",
    "TerrainMode",
    "analyse",
    "gradient",
    "gradient_at",
    "is_obstacle",
    "segment_obstacles",
]

TerrainMode = Literal["metric", "paper"]


def _check_mode(mode: str) -> None:
    if mode not in ("metric", "paper"):
        msg = f"terrain: mode must be 'metric' or 'paper', got {mode!r}"
        raise ValueError(msg)


def gradient(
    height: np.ndarray, *, mode: TerrainMode = "metric", quantum: float = 0.02
) -> np.ndarray:
    """Eq. (12): g[m, n] = max |A[m, n] − A[m+i, n+j]|, i, j ∈ {−1, 0, 1}.

    Parameters
    ----------
    height : (n_x, n_y) float64 — metres; NaN where unknown.
    mode : {'metric', 'paper'}
        ``metric``: on the metric heights; unknown neighbours (and those beyond the array) are
        ignored. ``paper``: on the quantised heights A = ⌊z/quantum⌋ with unknown = 0, as the
        paper assumes for occlusions and scan gaps; the result is g in quanta × quantum.
    quantum : float — metres (paper: 0.02).

    Returns
    -------
    (n_x, n_y) float64 — the largest 3×3 step in metres; NaN where `height` is unknown.
    """
    _check_mode(mode)
    height = np.asarray(height, dtype=np.float64)
    if height.ndim != 2:
        msg = f"gradient: height must be a 2-D (n_x, n_y) array, got shape {height.shape}"
        raise ValueError(msg)
    unknown = np.isnan(height)
    if mode == "paper":
        a = np.nan_to_num(quantise(height, quantum), nan=0.0)
        hi = ndimage.maximum_filter(a, size=3, mode="constant", cval=0.0)
        lo = ndimage.minimum_filter(a, size=3, mode="constant", cval=0.0)
        g = np.maximum(hi - a, a - lo) * quantum
    else:
        hi = ndimage.maximum_filter(
            np.where(unknown, -np.inf, height), size=3, mode="constant", cval=-np.inf
        )
        lo = ndimage.minimum_filter(
            np.where(unknown, np.inf, height), size=3, mode="constant", cval=np.inf
        )
        with np.errstate(invalid="ignore"):
            g = np.maximum(hi - height, height - lo)
    g[unknown] = np.nan
    return g


def is_obstacle(
    g: np.ndarray, threshold: float = 0.04, *, mode: TerrainMode = "metric", quantum: float = 0.02
) -> np.ndarray:
    """g > threshold (eq. 13's test); in ``paper`` mode compared in whole quanta (g > 2).

    NaN (unknown) is never an obstacle.
    """
    _check_mode(mode)
    g = np.asarray(g, dtype=np.float64)
    with np.errstate(invalid="ignore"):
        if mode == "paper":
            return np.rint(g / quantum) > threshold / quantum + 1e-9
        return g > threshold


def gradient_at(
    patches: np.ndarray,
    *,
    mode: TerrainMode = "metric",
    quantum: float = 0.02,
    radius: int = 1,
    k: float = 1.0,
    min_weight: float = 0.4,
) -> np.ndarray:
    """Eq. (12) at single cells from their raw neighbourhoods (the streaming update).

    The same numbers as `gradient` on the gap-filled map (``metric``: `fill_gaps` of the
    normalised smoothing of eq. 11) or on the quantised map (``paper``), for the centre cells only.

    Parameters
    ----------
    patches : (u, P, P) float64 — raw heights (m, NaN unknown) around each cell, P = 2·radius + 3
        (the 3×3 of eq. 12 plus the smoothing radius), the cell in the middle.

    Returns
    -------
    (u,) float64 — g in metres; NaN where the centre cell is unknown.
    """
    _check_mode(mode)
    patches = np.asarray(patches, dtype=np.float64)
    r = radius
    size = 2 * r + 3
    if patches.ndim != 3 or patches.shape[1:] != (size, size):
        msg = (
            f"gradient_at: patches must be (u, {size}, {size}) for radius {r}, got {patches.shape}"
        )
        raise ValueError(msg)
    u = patches.shape[0]
    flat = patches.reshape(u, size * size)
    # the 3×3 of eq. (12) as flat positions in the patch, centre at index 4
    pos = ((np.arange(3)[:, None] + r) * size + np.arange(3)[None, :] + r).ravel()
    inner = flat[:, pos]
    centre = inner[:, 4:5]
    if mode == "paper":
        a = np.nan_to_num(quantise(inner, quantum), nan=0.0)
        g = np.abs(a - a[:, 4:5]).max(axis=1) * quantum
    else:
        holes = np.isnan(inner)
        if holes.any():
            # eq. (11) normalised over the known cells at the holes of the 3×3, in blocks of
            # patches (cache-sized): the weighted sum of the known heights around each of the 9
            # cells as one matrix product; the known weight tap by tap as first written, or
            # (R = 1) looked up from the known pattern (9 bits, an exact matrix product)
            ops = _fill_operators(r, float(k), size)
            least = min_weight * ops["total"]
            inner = inner.copy()
            for s in range(0, u, _FILL_BLOCK):
                part = flat[s : s + _FILL_BLOCK]
                known = ~np.isnan(part)
                num = _matmul_one_thread(np.where(known, part, 0.0), ops["weights"])
                if "bits" in ops:
                    pattern = _matmul_one_thread(known.astype(np.float64), ops["bits"])
                    den = ops["pattern_weight"][pattern.astype(np.intp)]
                else:
                    den = np.zeros(num.shape)
                    for cols, weight in zip(ops["columns"], ops["w"].tolist(), strict=True):
                        den += known[:, cols] * weight
                fill = np.full(num.shape, np.nan)
                np.divide(num, den, out=fill, where=(den >= least) & (den > 0))
                block = inner[s : s + _FILL_BLOCK]
                np.copyto(block, fill, where=holes[s : s + _FILL_BLOCK])
        with np.errstate(invalid="ignore"):
            g = np.fmax.reduce(np.abs(inner - centre), axis=1)
    g[np.isnan(centre[:, 0])] = np.nan
    return g


#: multiply-adds per matrix product below which OpenBLAS stays on one thread (its GEMM
#: threshold is 65,536 × 4): a second thread costs a scheduler wake-up per call on a busy machine,
#: far more than these skinny products take
_ONE_THREAD_MACS = 200_000


#: patches per block of `gradient_at`'s gap filling (its temporaries stay in cache)
_FILL_BLOCK = 4096


def _matmul_one_thread(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a @ b for a tall (n, k) `a` and a small (k, m) `b`, in row blocks small enough for BLAS
    to run each on the calling thread (the same numbers: every row is its own dot products)."""
    out = np.empty((a.shape[0], b.shape[1]))
    step = max(16, _ONE_THREAD_MACS // max(1, b.shape[0] * b.shape[1]))
    for s in range(0, a.shape[0], step):
        np.matmul(a[s : s + step], b, out=out[s : s + step])
    return out


#: known patterns up to this many taps get their weight from a table (R = 1: 9 taps, 512 rows)
_PATTERN_TAPS = 9


@functools.lru_cache(maxsize=16)
def _fill_operators(radius: int, k: float, size: int) -> dict[str, Any]:
    """For `gradient_at`'s gap filling on flat (size²) patches: `weights` (size², 9), eq. (11)'s
    weights around each cell of the central 3×3; `total`, the kernel's weight; `columns` (taps, 9),
    the flat patch position of every tap around each of the 9 cells, and `w` the tap weights; for
    small kernels `bits` (size², 9), tap bit 2^tap at each position, and `pattern_weight`, the
    weight of every known pattern summed tap by tap."""
    kernel = gaussian_kernel(radius, k)
    w = kernel.ravel()
    span = np.arange(2 * radius + 1) - radius
    taps = (span[:, None] * size + span[None, :]).ravel()
    pos = ((np.arange(3)[:, None] + radius) * size + np.arange(3)[None, :] + radius).ravel()
    weights = np.zeros((size * size, 9))
    for q, centre in enumerate(pos.tolist()):
        weights[centre + taps, q] = w
    out: dict[str, Any] = {
        "weights": weights,
        "total": w.sum(),
        "columns": pos[None, :] + taps[:, None],
        "w": w,
    }
    if taps.size <= _PATTERN_TAPS:
        bits = np.zeros((size * size, 9))
        for q, centre in enumerate(pos.tolist()):
            bits[centre + taps, q] = 2.0 ** np.arange(taps.size)
        patterns = np.arange(1 << taps.size)
        pattern_weight = np.zeros(patterns.size)
        for tap, weight in enumerate(w.tolist()):
            pattern_weight += ((patterns >> tap) & 1) * weight
        out["bits"], out["pattern_weight"] = bits, pattern_weight
    for array in out.values():
        if isinstance(array, np.ndarray):
            array.setflags(write=False)
    return out


class ObstacleMemory:
    """The accumulated obstacle map of eq. (13), world-anchored and tiled like the height map.

    Values: −1 unknown (never observed), 0 free, 1 … cap obstacle. An observation of a cell sets
    it to min(max(v, 0) + increment, cap) when its g exceeds the threshold and to 0 otherwise (the
    paper's equation adds 2, its text says 1: `increment` is configurable; starting from
    max(v, 0) makes the first obstacle observation worth `increment`, not increment − 1).

    Forgetting runs on the data clock: every `forget_period` seconds of data time after the first
    `advance`, every obstacle cell (v ≥ 1) among the `forget_window`² cells centred on the
    robot's cell (m − w//2 … m − w//2 + w − 1, likewise n) loses 1, down to 0; cells outside the
    window, free and unknown cells are untouched. Replays and simulations forget the same way.

    Parameters
    ----------
    increment : int — added per obstacle observation (eq. 13: 2).
    cap : int — the largest value (paper: 9).
    forget_period : float — seconds of data time between forgetting steps (paper: 10).
    forget_window : int — cells per side of the forgetting window (paper: 300).
    tile : int — tile size; use the height map's to pass its keys to `observe_keys`.
    """

    def __init__(
        self,
        *,
        increment: int = 2,
        cap: int = 9,
        forget_period: float = 10.0,
        forget_window: int = 300,
        tile: int = 64,
    ) -> None:
        if not (1 <= increment <= 127 and 1 <= cap <= 127):
            msg = (
                f"ObstacleMemory: increment and cap must be in 1 … 127, got {increment!r}, {cap!r}"
            )
            raise ValueError(msg)
        if not forget_period > 0:
            msg = f"ObstacleMemory: forget_period must be > 0 s (inf: never), got {forget_period!r}"
            raise ValueError(msg)
        if forget_window < 1:
            msg = f"ObstacleMemory: forget_window must be >= 1 cell, got {forget_window!r}"
            raise ValueError(msg)
        self.increment, self.cap = int(increment), int(cap)
        self.forget_period = float(forget_period)
        self.forget_window = int(forget_window)
        self.grid = TileGrid({"memory": (np.int8, -1)}, tile=tile)
        self.t0: float | None = None
        self.forgettings = 0

    def observe(self, m: np.ndarray, n: np.ndarray, obstacle: np.ndarray) -> None:
        """One observation of each cell (m, n): obstacle (g > threshold) or free."""
        self.observe_keys(self.grid.keys(m, n), obstacle)

    def observe_keys(self, keys: np.ndarray, obstacle: np.ndarray) -> None:
        """As `observe`, cells given by TileGrid keys (of a grid with the same tile).

        A key may repeat: its observations are applied in the order given (eq. 13 step by step;
        computed in closed form: after the last free observation only the obstacle
        observations count, each adding `increment`, capped)."""
        keys = np.asarray(keys, dtype=np.int64).ravel()
        obstacle = np.asarray(obstacle, dtype=bool).ravel()
        if keys.shape != obstacle.shape:
            msg = f"ObstacleMemory.observe: {keys.shape[0]} cells but {obstacle.shape} decisions"
            raise ValueError(msg)
        if keys.size == 0:
            return
        if keys.size > 1 and (keys[1:] < keys[:-1]).any():
            order = np.argsort(keys, kind="stable")
            ks, obst = keys[order], obstacle[order]
        else:  # already in cell order (the pipeline's observations are)
            ks, obst = keys, obstacle
        new = np.empty(ks.size, bool)
        new[0] = True
        np.not_equal(ks[1:], ks[:-1], out=new[1:])
        starts = np.flatnonzero(new)
        ends = np.append(starts[1:], ks.size)
        obs = np.arange(ks.size)
        last_free = np.maximum.accumulate(np.where(obst, -1, obs))[ends - 1]
        had_free = last_free >= starts
        after = np.where(had_free, ends - 1 - last_free, ends - starts).astype(np.int64)
        idx = self.grid.index(ks[starts], create=True)
        mem = self.grid.data["memory"]
        base = np.where(had_free, 0, np.maximum(mem[idx].astype(np.int64), 0))
        mem[idx] = np.where(
            (after == 0) & had_free, 0, np.minimum(base + self.increment * after, self.cap)
        )

    def advance(self, t: float, robot_cell: tuple[int, int]) -> int:
        """Move the data clock to `t` (s); forget around `robot_cell` for every period crossed.

        The first call starts the clock. Returns the number of forgetting steps applied.
        """
        if self.t0 is None:
            self.t0 = float(t)
            return 0
        due = (
            math.floor((t - self.t0) / self.forget_period)
            if math.isfinite(self.forget_period)
            else 0
        )
        steps = due - self.forgettings
        if steps > 0:
            self.forget(robot_cell, steps)
            self.forgettings = due
            return steps
        return 0

    def forget(self, robot_cell: tuple[int, int], steps: int = 1) -> None:
        """Decrease the obstacle cells of the window around `robot_cell` by `steps` (to ≥ 0)."""
        w = self.forget_window
        m0 = int(robot_cell[0]) - w // 2
        n0 = int(robot_cell[1]) - w // 2
        t = self.grid.tile
        for slot, (tm, tn) in self.grid._tiles_in(m0, m0 + w, n0, n0 + w):
            view = self.grid.view("memory", slot)
            a0, a1 = max(m0, tm * t) - tm * t, min(m0 + w, tm * t + t) - tm * t
            b0, b1 = max(n0, tn * t) - tn * t, min(n0 + w, tn * t + t) - tn * t
            part = view[a0:a1, b0:b1]
            obst = part >= 1
            part[obst] = np.maximum(part[obst].astype(np.int16) - steps, 0)

    def values(self, bounds: tuple[int, int, int, int]) -> np.ndarray:
        """(m1 − m0, n1 − n0) int8 memory over cells [m0, m1) × [n0, n1)."""
        m0, m1, n0, n1 = bounds
        return self.grid.dense("memory", m0, m1, n0, n1)

    @property
    def nbytes(self) -> int:
        return self.grid.nbytes


def segment_obstacles(
    memory: np.ndarray,
    heights: np.ndarray,
    *,
    origin: tuple[float, float] | np.ndarray = (0.0, 0.0),
    cell: float = 0.03,
    hits: np.ndarray | None = None,
    gradient: np.ndarray | None = None,
    min_memory: int = 1,
    min_cells: int = 1,
    connectivity: Literal[4, 8] = 8,
) -> list[dict[str, Any]]:
    """Connected obstacle cells (memory ≥ `min_memory`) as obstacles (scipy.ndimage.label).

    Parameters
    ----------
    memory : (n_x, n_y) int — eq. (13) values (−1 unknown, 0 free, ≥ 1 obstacle).
    heights : (n_x, n_y) float64 — metres, NaN unknown (for each obstacle's height).
    origin : world (x, y) of the corner of cell [0, 0]; cell : cell size in metres.
    hits, gradient : optional (n_x, n_y) layers summed / maximised per obstacle.
    min_memory : int — memory value that makes a cell an obstacle cell.
    min_cells : int — smaller components are dropped.
    connectivity : {4, 8} — which neighbours join cells into one obstacle.

    Returns
    -------
    list of JSON-serialisable dicts in raster order, ids 1 … k: ``id``, ``cells``, ``area_m2``,
    ``bbox`` (world ``[x_min, y_min, x_max, y_max]`` in metres), ``cell_bbox`` (array indices
    ``[m0, m1, n0, n1]``, half-open), ``centroid`` (world x, y), ``max_height`` and
    ``min_height`` (m, None if unknown), ``memory`` (the largest value), ``hits`` and
    ``max_step`` (m) when those layers are given.
    """
    memory = np.asarray(memory)
    heights = np.asarray(heights, dtype=np.float64)
    if memory.ndim != 2 or heights.shape != memory.shape:
        msg = f"segment_obstacles: memory {memory.shape} and heights {heights.shape} must be the same 2-D shape"
        raise ValueError(msg)
    if connectivity not in (4, 8):
        msg = f"segment_obstacles: connectivity must be 4 or 8, got {connectivity!r}"
        raise ValueError(msg)
    structure = ndimage.generate_binary_structure(2, 1 if connectivity == 4 else 2)
    labels, count = ndimage.label(memory >= min_memory, structure=structure)
    if count == 0:
        return []
    x0, y0 = float(origin[0]), float(origin[1])
    flat = labels.ravel()
    sel = flat > 0
    lab = flat[sel] - 1
    n_cells = np.bincount(lab, minlength=count)
    h = heights.ravel()[sel]
    finite = np.isfinite(h)
    h_max = np.full(count, -np.inf)
    h_min = np.full(count, np.inf)
    np.maximum.at(h_max, lab[finite], h[finite])
    np.minimum.at(h_min, lab[finite], h[finite])
    mem_max = np.full(count, -128, np.int64)
    np.maximum.at(mem_max, lab, memory.ravel()[sel].astype(np.int64))
    mm, nn = np.nonzero(labels)
    order_lab = labels[mm, nn] - 1
    cx = np.bincount(order_lab, weights=mm + 0.5, minlength=count) / n_cells
    cy = np.bincount(order_lab, weights=nn + 0.5, minlength=count) / n_cells
    hit_sum = None
    if hits is not None:
        hit_sum = np.bincount(lab, weights=np.asarray(hits).ravel()[sel], minlength=count)
    step_max = None
    if gradient is not None:
        g = np.asarray(gradient, dtype=np.float64).ravel()[sel]
        step_max = np.full(count, -np.inf)
        ok = np.isfinite(g)
        np.maximum.at(step_max, lab[ok], g[ok])
    out: list[dict[str, Any]] = []
    for i, slc in enumerate(ndimage.find_objects(labels)):
        if slc is None or n_cells[i] < min_cells:
            continue
        sm, sn = slc
        ob: dict[str, Any] = {
            "id": len(out) + 1,
            "cells": int(n_cells[i]),
            "area_m2": float(n_cells[i] * cell * cell),
            "bbox": [
                x0 + sm.start * cell,
                y0 + sn.start * cell,
                x0 + sm.stop * cell,
                y0 + sn.stop * cell,
            ],
            "cell_bbox": [int(sm.start), int(sm.stop), int(sn.start), int(sn.stop)],
            "centroid": [x0 + float(cx[i]) * cell, y0 + float(cy[i]) * cell],
            "max_height": float(h_max[i]) if np.isfinite(h_max[i]) else None,
            "min_height": float(h_min[i]) if np.isfinite(h_min[i]) else None,
            "memory": int(mem_max[i]),
        }
        if hit_sum is not None:
            ob["hits"] = int(hit_sum[i])
        if step_max is not None:
            ob["max_step"] = float(step_max[i]) if np.isfinite(step_max[i]) else None
        out.append(ob)
    return out


def analyse(
    height_map: HeightMap,
    bounds: tuple[int, int, int, int] | None = None,
    *,
    mode: TerrainMode = "metric",
    threshold: float = 0.04,
    radius: int = 1,
    k: float = 1.0,
    min_weight: float = 0.4,
    memory: ObstacleMemory | None = None,
    increment: int = 2,
    min_memory: int = 1,
    min_cells: int = 1,
    connectivity: Literal[4, 8] = 8,
    max_cells: int = 100_000_000,
    min_hits: int | None = None,
) -> MapLayers:
    """Every layer of the map over `bounds` (default: all hit cells), with the obstacle list.

    height, height_smoothed, hits, last_hit, unknown come from `height_map.to_layers` (eq. 7, 11);
    gradient is eq. (12) on the gap-filled map (``metric``) or the quantised one (``paper``),
    computed two cells beyond `bounds` so a window matches the whole map, on the cells with at
    least `min_hits` points (default the height map's); memory is the
    streaming `ObstacleMemory` when given, else a single observation of every cell with at least
    `min_hits` points (the survey path: `increment` where g > threshold, 0 elsewhere, −1 for
    the rest).
    """
    _check_mode(mode)
    if bounds is None:
        bounds = height_map.bounds() or (0, 0, 0, 0)
    m0, m1, n0, n1 = (int(v) for v in bounds)
    pad = 2
    big = height_map.to_layers(
        (m0 - pad, m1 + pad, n0 - pad, n1 + pad),
        radius=radius,
        k=k,
        mode="paper" if mode == "paper" else "normalised",
        min_weight=min_weight,
        max_cells=max_cells,
    )
    crop = np.s_[pad : big.shape[0] - pad, pad : big.shape[1] - pad]
    min_hits = height_map.min_hits if min_hits is None else int(min_hits)
    seen = big.layers["hits"] >= min_hits
    heights = np.where(seen, big.layers["height"], np.nan)
    if mode == "paper":
        g = gradient(heights, mode="paper", quantum=height_map.quantum)
    else:
        smoothed = big.layers["height_smoothed"]
        if min_hits > 1:
            smoothed = smooth(heights, radius=radius, k=k, min_weight=min_weight)
        g = gradient(fill_gaps(heights, smoothed), mode="metric", quantum=height_map.quantum)
    layers = {name: arr[crop] for name, arr in big.layers.items()}
    layers["gradient"] = g[crop]
    if memory is not None:
        layers["memory"] = memory.values((m0, m1, n0, n1))
    else:
        obst = is_obstacle(layers["gradient"], threshold, mode=mode, quantum=height_map.quantum)
        layers["memory"] = np.where(seen[crop], np.where(obst, increment, 0), -1).astype(np.int8)
    origin = np.array(height_map.cell_corner(m0, n0))
    obstacles = segment_obstacles(
        layers["memory"],
        layers["height"],
        origin=origin,
        cell=height_map.cell,
        hits=layers["hits"],
        gradient=layers["gradient"],
        min_memory=min_memory,
        min_cells=min_cells,
        connectivity=connectivity,
    )
    meta = dict(big.meta)
    meta["cell_bounds"] = [m0, m1, n0, n1]
    meta["terrain"] = {"mode": mode, "threshold": threshold}
    return MapLayers(
        origin=origin,
        cell=height_map.cell,
        quantum=height_map.quantum,
        layers=layers,
        obstacles=obstacles,
        meta=meta,
    )
