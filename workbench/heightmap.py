"""The height map of eq. (7), grown in tiles, and its Gaussian smoothing of eq. (11).

Cells are world-anchored and floor-indexed (m = ⌊(x − x_anchor)/cell⌋, never C truncation), kept
in square tiles created on first use, so the map grows in every direction without clipping and
its memory is bounded by the area seen, not by the duration. Unknown cells are NaN, not 0.
Pure numpy/scipy.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from typing import Any, Literal

import numpy as np
from scipy import ndimage

from workbench.maplayers import MapLayers

__all__ = [
    "Aggregate",
    "HeightMap",
    "SmoothMode",
    "TickHistory",
    "TileGrid",
    "cell_index",
    "fill_gaps",
    "gaussian_kernel",
    "quantise",
    "smooth",
]

Aggregate = Literal["max", "mean", "last"]
SmoothMode = Literal["normalised", "paper"]

#: tile indices are offset by this to pack them into a non-negative int64 key
_TILE_OFFSET = 1 << 20
_TILE_BITS_AXIS = 21


def cell_index(
    x: np.ndarray | float,
    y: np.ndarray | float,
    cell: float,
    origin: tuple[float, float] = (0.0, 0.0),
) -> tuple[np.ndarray, np.ndarray]:
    """Eq. (7) with floor: the cell (m, n) holding world point (x, y).

    m = ⌊(x − origin_x)/cell⌋, n = ⌊(y − origin_y)/cell⌋. The paper's `(int)(x/3)` truncates toward
    zero, which makes the cells on either side of 0 one cell twice as wide; floor keeps every cell
    `cell` wide, on both sides of the origin.

    Parameters
    ----------
    x, y : (n,) float — metres (world frame); must be finite.
    cell : float — cell size in metres (paper: 0.03).
    origin : (2,) float — world corner of cell (0, 0).

    Returns
    -------
    m, n : (n,) int64 — cell indices along world x and world y.

    Examples
    --------
    >>> m, n = cell_index([0.01, -0.01, 0.07], [0.0, -0.04, 0.03], 0.03)
    >>> m.tolist(), n.tolist()
    ([0, -1, 2], [0, -2, 1])
    """
    if not cell > 0:
        msg = f"cell_index: cell must be > 0 m, got {cell!r}"
        raise ValueError(msg)
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        msg = "cell_index: x and y must be finite (drop NaN points first)"
        raise ValueError(msg)
    m = np.floor((x - origin[0]) / cell).astype(np.int64)
    n = np.floor((y - origin[1]) / cell).astype(np.int64)
    return m, n


def quantise(z: np.ndarray | float, quantum: float) -> np.ndarray:
    """Eq. (7)'s height quantisation with floor: A = ⌊z/quantum⌋ (in quanta, as float64).

    NaN (unknown) stays NaN. Floor, not truncation: −1 cm is quantum −1 at 2 cm, not 0.

    Examples
    --------
    >>> quantise([0.05, -0.01, 0.0399, np.nan], 0.02).tolist()
    [2.0, -1.0, 1.0, nan]
    """
    if not quantum > 0:
        msg = f"quantise: quantum must be > 0 m, got {quantum!r}"
        raise ValueError(msg)
    return np.floor(np.asarray(z, dtype=np.float64) / quantum)


def gaussian_kernel(radius: int = 1, k: float = 1.0) -> np.ndarray:
    """Eq. (11)'s weights w[i, j] = e^{−k(i² + j²)}, i, j ∈ −R … R (not normalised).

    Returns
    -------
    (2R+1, 2R+1) float64, centre weight 1.
    """
    if isinstance(radius, bool) or not isinstance(radius, int | np.integer) or radius < 1:
        msg = f"gaussian_kernel: radius must be an integer >= 1, got {radius!r}"
        raise ValueError(msg)
    if not k > 0:
        msg = f"gaussian_kernel: k must be > 0 (smaller k = stronger smoothing), got {k!r}"
        raise ValueError(msg)
    i = np.arange(-radius, radius + 1, dtype=np.float64)
    return np.exp(-k * (i[:, None] ** 2 + i[None, :] ** 2))


def smooth(
    height: np.ndarray,
    *,
    radius: int = 1,
    k: float = 1.0,
    mode: SmoothMode = "normalised",
    min_weight: float = 0.4,
) -> np.ndarray:
    """Eq. (11): Gaussian-weighted smoothing of a height map.

    ``mode="normalised"`` (default): a normalised convolution over the *known* cells,
    A'[m, n] = Σ w·A·K / Σ w·K with K = 1 where A is known. A known cell always gets a value; an
    unknown cell gets one (a filled scan gap) when the known weight in its window is at least
    `min_weight` of the whole kernel's weight, otherwise it stays NaN. With R = 1, k = 1 the
    kernel weighs 1, e^−1 (4×) and e^−2 (4×), Σ = 3.01: a gap cell between two known rows has
    0.42 of the weight and is filled at the default 0.4; a cell just outside a straight edge of the
    known area has 0.21 and stays unknown; so does everything farther out.

    ``mode="paper"``: eq. (11) literally, unknown cells (and cells beyond the array) counted as
    height 0 and the full kernel weight in the denominator. Every cell gets a value.

    Parameters
    ----------
    height : (n_x, n_y) float64 — metres (or quanta); NaN where unknown.
    radius : int — R (paper: 1). k : float — smoothing factor (paper: 1; smaller is stronger).
    mode : {'normalised', 'paper'}
    min_weight : float — fraction of the kernel weight that must be known to fill a gap.

    Returns
    -------
    (n_x, n_y) float64 — smoothed heights, same units; NaN where still unknown (normalised mode).
    """
    height = np.asarray(height, dtype=np.float64)
    if height.ndim != 2:
        msg = f"smooth: height must be a 2-D (n_x, n_y) array, got shape {height.shape}"
        raise ValueError(msg)
    if not 0.0 <= min_weight <= 1.0:
        msg = f"smooth: min_weight must be in [0, 1], got {min_weight!r}"
        raise ValueError(msg)
    w = gaussian_kernel(radius, k)
    known = np.isfinite(height)
    values = np.where(known, height, 0.0)
    num = ndimage.correlate(values, w, mode="constant", cval=0.0)
    if mode == "paper":
        return num / w.sum()
    if mode != "normalised":
        msg = f"smooth: mode must be 'normalised' or 'paper', got {mode!r}"
        raise ValueError(msg)
    den = ndimage.correlate(known.astype(np.float64), w, mode="constant", cval=0.0)
    ok = known | (den >= min_weight * w.sum())
    out = np.full(height.shape, np.nan)
    np.divide(num, den, out=out, where=ok & (den > 0))
    return out


def fill_gaps(height: np.ndarray, smoothed: np.ndarray) -> np.ndarray:
    """Known cells keep their own height; unknown cells take the smoothed one (if any).

    This is the surface terrain analysis looks at by default: gaps are filled, edges are not
    blurred (a 5 cm step smoothed by eq. 11 shows only a 2.9 cm 3×3 step).
    """
    return np.where(np.isfinite(height), height, smoothed)


class TileGrid:
    """Named per-cell arrays stored in square tiles, created on first write.

    Cells are addressed by an int64 key that packs (tile_x, tile_y, local_x, local_y), so sorting
    keys groups cells by tile. Tiles cover ±2²⁰ tiles around the anchor on each axis (±2,000 km
    at 64 cells of 3 cm). The tiles live in one pool per field (`data[name]`, flat, tile slot ×
    T² + local index) that doubles when full, so a batch of cells is read and written with one
    fancy-indexing operation whatever the number of tiles it touches; `slots` maps a tile key to
    its slot.

    Parameters
    ----------
    fields : {name: (dtype, fill value)} — the arrays every tile holds.
    tile : int — cells per tile side, a power of two from 4 to 1024.
    """

    def __init__(self, fields: dict[str, tuple[Any, Any]], tile: int = 64) -> None:
        if (
            isinstance(tile, bool)
            or not isinstance(tile, int)
            or tile < 4
            or tile > 1024
            or tile & (tile - 1)
        ):
            msg = f"TileGrid: tile must be a power of two in 4 … 1024, got {tile!r}"
            raise ValueError(msg)
        self.tile = tile
        self.bits = tile.bit_length() - 1
        self.size = tile * tile
        self.fields = {name: (np.dtype(dt), fill) for name, (dt, fill) in fields.items()}
        self.slots: dict[int, int] = {}
        self._capacity = 0
        self.data: dict[str, np.ndarray] = {
            name: np.empty(0, dt) for name, (dt, _) in self.fields.items()
        }
        self._sorted_keys = np.empty(0, np.int64)  # tile keys, ascending, and their slots
        self._sorted_slots = np.empty(0, np.int64)
        self._limit = _TILE_OFFSET * tile

    # -- keys --------------------------------------------------------------------------------
    def keys(self, m: np.ndarray, n: np.ndarray, *, check: bool = True) -> np.ndarray:
        """(k,) int64 keys of cells (m, n); raises for cells beyond the grid's reach (unless
        `check` is False, for neighbours of cells already known to be valid)."""
        m = np.asarray(m, dtype=np.int64)
        n = np.asarray(n, dtype=np.int64)
        if (
            check
            and m.size
            and (
                m.min() < -self._limit
                or m.max() >= self._limit
                or n.min() < -self._limit
                or n.max() >= self._limit
            )
        ):
            bad = int(np.flatnonzero((np.abs(m) >= self._limit) | (np.abs(n) >= self._limit))[0])
            msg = (
                f"TileGrid: cell ({int(m.ravel()[bad])}, {int(n.ravel()[bad])}) is beyond "
                f"±{self._limit} cells of the anchor"
            )
            raise ValueError(msg)
        b = self.bits
        tm = (m >> b) + _TILE_OFFSET
        tn = (n >> b) + _TILE_OFFSET
        tile_key = (tm << _TILE_BITS_AXIS) | tn
        return (tile_key << (2 * b)) | ((m & (self.tile - 1)) << b) | (n & (self.tile - 1))

    def cells(self, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Inverse of `keys`: (m, n) int64 cell indices."""
        keys = np.asarray(keys, dtype=np.int64)
        b = self.bits
        tile_key = keys >> (2 * b)
        tm = (tile_key >> _TILE_BITS_AXIS) - _TILE_OFFSET
        tn = (tile_key & ((1 << _TILE_BITS_AXIS) - 1)) - _TILE_OFFSET
        lm = (keys >> b) & (self.tile - 1)
        ln = keys & (self.tile - 1)
        return tm * self.tile + lm, tn * self.tile + ln

    def tile_index(self, tile_key: int) -> tuple[int, int]:
        """(tile_x, tile_y) of a packed tile key: the tile covers cells tile·T … tile·T + T − 1."""
        return (
            (tile_key >> _TILE_BITS_AXIS) - _TILE_OFFSET,
            (tile_key & ((1 << _TILE_BITS_AXIS) - 1)) - _TILE_OFFSET,
        )

    def _tile_key(self, tm: int, tn: int) -> int:
        return ((tm + _TILE_OFFSET) << _TILE_BITS_AXIS) | (tn + _TILE_OFFSET)

    # -- storage -----------------------------------------------------------------------------
    def _create(self, tile_keys: np.ndarray) -> None:
        new = [int(k) for k in np.unique(tile_keys) if int(k) not in self.slots]
        if not new:
            return
        need = len(self.slots) + len(new)
        if need > self._capacity:
            cap = max(need, 2 * self._capacity, 4)
            for name, (dt, fill) in self.fields.items():
                grown = np.full(cap * self.size, fill, dt)
                grown[: self._capacity * self.size] = self.data[name]
                self.data[name] = grown
            self._capacity = cap
        for k in new:
            self.slots[k] = len(self.slots)
        keys = np.fromiter(self.slots.keys(), np.int64, len(self.slots))
        order = np.argsort(keys)
        self._sorted_keys = keys[order]
        self._sorted_slots = np.fromiter(self.slots.values(), np.int64, len(self.slots))[order]

    def index(self, keys: np.ndarray, *, create: bool = False) -> np.ndarray:
        """Flat pool index of every cell key (same shape); −1 for absent tiles unless `create`."""
        keys = np.asarray(keys, dtype=np.int64)
        tk = keys >> (2 * self.bits)
        if create and keys.size:
            pos = np.searchsorted(self._sorted_keys, tk)
            pos = np.minimum(pos, max(self._sorted_keys.size - 1, 0))
            missing = (
                ~(self._sorted_keys[pos] == tk)
                if self._sorted_keys.size
                else np.ones(tk.shape, bool)
            )
            if missing.any():
                self._create(tk[missing])
        if self._sorted_keys.size == 0:
            return np.full(keys.shape, -1, np.int64)
        pos = np.minimum(np.searchsorted(self._sorted_keys, tk), self._sorted_keys.size - 1)
        found = self._sorted_keys[pos] == tk
        flat = self._sorted_slots[pos] * self.size + (keys & (self.size - 1))
        return np.where(found, flat, -1)

    def neighbour_index(self, keys: np.ndarray, dm: np.ndarray, dn: np.ndarray) -> np.ndarray:
        """Pool indices of the cells (m + dm, n + dn) around each cell key (which must exist).

        keys : (u,) int64; dm, dn : (p,) int offsets. Returns (u, p) int64, −1 where the
        neighbour's tile does not exist. Neighbours in the same tile are found by arithmetic,
        only the others by a tile lookup.
        """
        keys = np.asarray(keys, dtype=np.int64)
        dm = np.asarray(dm, dtype=np.int64)
        dn = np.asarray(dn, dtype=np.int64)
        centre = self.index(keys)
        t = self.tile
        lm = ((keys >> self.bits) & (t - 1))[:, None] + dm[None, :]
        ln = (keys & (t - 1))[:, None] + dn[None, :]
        out = centre[:, None] + (dm * t + dn)[None, :]
        outside = (lm < 0) | (lm >= t) | (ln < 0) | (ln >= t)
        if outside.any():
            m, n = self.cells(keys)
            rows, cols = np.nonzero(outside)
            far = self.keys(m[rows] + dm[cols], n[rows] + dn[cols], check=False)
            out[rows, cols] = self.index(far)
        return out

    def local(self, keys: np.ndarray) -> np.ndarray:
        """Flat index of each key inside its tile."""
        return keys & (self.size - 1)

    def gather(self, name: str, keys: np.ndarray) -> np.ndarray:
        """Field `name` at cells `keys` (any shape, any order); the fill value for absent tiles."""
        idx = self.index(keys)
        dt, fill = self.fields[name]
        if (idx >= 0).all():
            return self.data[name][idx]
        out = np.full(idx.shape, fill, dt)
        ok = idx >= 0
        out[ok] = self.data[name][idx[ok]]
        return out

    def tile_arrays(self, tile_key: int, *, create: bool = True) -> dict[str, np.ndarray] | None:
        """The tile's arrays as flat (T·T,) views (row-major local_x, local_y), or None.

        The views stay valid until the next tile is created (the pool may move)."""
        if tile_key not in self.slots:
            if not create:
                return None
            self._create(np.array([tile_key], np.int64))
        s = self.slots[tile_key] * self.size
        return {name: arr[s : s + self.size] for name, arr in self.data.items()}

    def groups(self, sorted_keys: np.ndarray) -> Iterator[tuple[int, slice]]:
        """(tile key, slice) for runs of one tile in `sorted_keys` (sorted ascending)."""
        if sorted_keys.size == 0:
            return
        tk = sorted_keys >> (2 * self.bits)
        cuts = np.flatnonzero(tk[1:] != tk[:-1]) + 1
        starts = np.concatenate(([0], cuts))
        ends = np.concatenate((cuts, [tk.size]))
        for s, e in zip(starts.tolist(), ends.tolist(), strict=True):
            yield int(tk[s]), slice(s, e)

    def dense(self, name: str, m0: int, m1: int, n0: int, n1: int) -> np.ndarray:
        """Field `name` over cells [m0, m1) × [n0, n1) as a (m1 − m0, n1 − n0) array."""
        dt, fill = self.fields[name]
        out = np.full((max(m1 - m0, 0), max(n1 - n0, 0)), fill, dt)
        t = self.tile
        pool = self.data[name]
        for slot, (tm, tn) in self._tiles_in(m0, m1, n0, n1):
            block = pool[slot * self.size : (slot + 1) * self.size].reshape(t, t)
            a0, a1 = max(m0, tm * t), min(m1, tm * t + t)
            b0, b1 = max(n0, tn * t), min(n1, tn * t + t)
            out[a0 - m0 : a1 - m0, b0 - n0 : b1 - n0] = block[
                a0 - tm * t : a1 - tm * t, b0 - tn * t : b1 - tn * t
            ]
        return out

    def view(self, name: str, slot: int) -> np.ndarray:
        """Field `name` of the tile in `slot` as a (T, T) view."""
        return self.data[name][slot * self.size : (slot + 1) * self.size].reshape(
            self.tile, self.tile
        )

    def _tiles_in(self, m0: int, m1: int, n0: int, n1: int) -> list[tuple[int, tuple[int, int]]]:
        """(slot, (tile_x, tile_y)) of the existing tiles that intersect [m0, m1) × [n0, n1)."""
        if m1 <= m0 or n1 <= n0:
            return []
        b = self.bits
        tm0, tm1, tn0, tn1 = m0 >> b, (m1 - 1) >> b, n0 >> b, (n1 - 1) >> b
        found = []
        if (tm1 - tm0 + 1) * (tn1 - tn0 + 1) <= len(self.slots):
            for tm in range(tm0, tm1 + 1):
                for tn in range(tn0, tn1 + 1):
                    slot = self.slots.get(self._tile_key(tm, tn))
                    if slot is not None:
                        found.append((slot, (tm, tn)))
            return found
        for key, slot in self.slots.items():
            tm, tn = self.tile_index(key)
            if tm0 <= tm <= tm1 and tn0 <= tn <= tn1:
                found.append((slot, (tm, tn)))
        return found

    def items(self) -> Iterator[tuple[tuple[int, int], int]]:
        """((tile_x, tile_y), slot) for every tile."""
        for key, slot in self.slots.items():
            yield self.tile_index(key), slot

    @property
    def n_tiles(self) -> int:
        return len(self.slots)

    @property
    def nbytes(self) -> int:
        """Bytes held by the pools (at most twice the tiles in use, while the pool grows)."""
        return sum(a.nbytes for a in self.data.values())


_MEAN_SCALE = 1e6  # the 'mean' aggregate sums heights in whole micrometres


def _mean(total: np.ndarray, count: np.ndarray) -> np.ndarray:
    return total / (count * _MEAN_SCALE)


def _stable_order(ticks: np.ndarray) -> np.ndarray:
    """`np.argsort(ticks, kind="stable")`; as 16-bit offsets when the ticks span fewer than
    32,768 (numpy sorts those by radix, in linear time: the same permutation)."""
    if ticks.size and int(ticks.max()) - int(ticks.min()) < (1 << 15):
        return np.argsort((ticks - ticks.min()).astype(np.int16), kind="stable")
    return np.argsort(ticks, kind="stable")


def _running_max(values: np.ndarray, run: np.ndarray) -> np.ndarray:
    """The running maximum of `values` within each run of equal `run` labels (runs contiguous):
    a doubling scan, x[i] = max(x[i], x[i − d]) for d = 1, 2, 4, … while i − d is in the same
    run — ⌈log2(longest run)⌉ vectorised steps, exact."""
    out = values.copy()
    step = 1
    while step < out.size:
        same = run[step:] == run[:-step]
        if not same.any():
            break
        np.copyto(out[step:], np.maximum(out[step:], out[:-step]), where=same)
        step *= 2
    return out


class TickHistory:
    """The cells one `HeightMap` update touched and their heights after each tick.

    cells : (c,) int64 — sorted keys of the touched cells.
    before : (c,) float64 — their heights before the update (m, NaN unknown), as terrain analysis
        sees them (NaN while a cell holds fewer than the map's `min_hits` points).
    index : (c,) int64 — their flat indices in the map's tile pool (valid until the next update).
    group_cell, group_tick, group_height : (g,) — for every (cell, tick) with points, sorted by
        cell then tick: the index into `cells`, the tick, the height after that tick (likewise).
    """

    def __init__(
        self,
        cells: np.ndarray,
        before: np.ndarray,
        group_cell: np.ndarray | None = None,
        group_tick: np.ndarray | None = None,
        group_height: np.ndarray | None = None,
        index: np.ndarray | None = None,
    ) -> None:
        self.cells = cells
        self.before = before
        self.index = index if index is not None else np.empty(0, np.int64)
        self.group_cell = group_cell if group_cell is not None else np.empty(0, np.int64)
        self.group_tick = group_tick if group_tick is not None else np.empty(0, np.int64)
        self.group_height = group_height if group_height is not None else np.empty(0)

    @classmethod
    def empty(cls) -> TickHistory:
        return cls(np.empty(0, np.int64), np.empty(0))

    def replay(
        self,
        heights: np.ndarray,
        neighbours: np.ndarray,
        *,
        per_cell: bool = False,
        select: np.ndarray | None = None,
    ) -> np.ndarray:
        """Heights at `neighbours` of every (cell, tick) group, as they were after its tick.

        Rewinds the touched cells of the pool array `heights` to `before`, then replays the
        groups tick by tick (one vectorised step per tick), gathering each group's neighbours
        right after its tick; `heights` ends in the final state again.

        heights : the map's flat height pool (written in place). neighbours : (g, p) int64 pool
        indices (−1: no tile, NaN), one row per group, or with `per_cell` (c, p), one row per
        touched cell (`cells`; a cell's groups share its neighbours). select : optional (g,)
        bool — gather only for these groups. Returns (g, p) float64, or (selected, p) in group
        order.
        """
        n_groups = self.group_cell.size
        rows = np.arange(n_groups) if select is None else np.flatnonzero(select)
        out = np.empty((rows.size, neighbours.shape[1]))
        if n_groups == 0:
            return out
        # the groups and the gathered rows, each sorted by tick (stable: cell order inside)
        order = _stable_order(self.group_tick)
        ticks = self.group_tick[order]
        cuts = np.flatnonzero(ticks[1:] != ticks[:-1]) + 1
        starts = np.concatenate(([0], cuts))
        set_ends = np.concatenate((cuts, [order.size])).tolist()
        target = self.index[self.group_cell[order]]
        value = self.group_height[order]
        row_tick = self.group_tick[rows]
        row_order = _stable_order(row_tick)
        nb = neighbours[self.group_cell[rows[row_order]] if per_cell else rows[row_order]]
        get_ends = np.searchsorted(row_tick[row_order], ticks[starts], side="right").tolist()
        gathered = np.empty(out.shape)
        heights[self.index] = self.before
        s = g0 = 0
        for e, g1 in zip(set_ends, get_ends, strict=True):
            heights[target[s:e]] = value[s:e]
            if g1 > g0:  # −1 (no tile) reads any cell: overwritten below
                np.take(heights, nb[g0:g1], out=gathered[g0:g1], mode="clip")
            s, g0 = e, g1
        gathered[nb < 0] = np.nan
        out[row_order] = gathered
        return out

    def at(self, keys: np.ndarray, ticks: np.ndarray, current: np.ndarray) -> np.ndarray:
        """Heights of cells `keys` as they were after tick `ticks` (same shapes).

        current : the map's heights at `keys` now (after the update), used for cells the update
            did not touch.
        """
        out = np.array(current, dtype=np.float64, copy=True)
        if self.cells.size == 0:
            return out
        flat_keys = keys.ravel()
        pos = np.minimum(np.searchsorted(self.cells, flat_keys), self.cells.size - 1)
        touched = self.cells[pos] == flat_keys
        if not touched.any():
            return out
        sel = np.flatnonzero(touched)
        cell = pos[sel]
        tick = np.broadcast_to(ticks, keys.shape).ravel()[sel]
        t0 = int(self.group_tick.min())
        span = int(self.group_tick.max()) - t0 + 2
        group_code = self.group_cell * span + (self.group_tick - t0)
        query = cell * span + np.clip(tick - t0, -1, span - 1)
        g = np.searchsorted(group_code, query, side="right") - 1
        hit = (g >= 0) & (self.group_cell[np.maximum(g, 0)] == cell)
        flat = out.reshape(-1)
        flat[sel] = np.where(hit, self.group_height[np.maximum(g, 0)], self.before[cell])
        return out


class HeightMap:
    """A growing, world-anchored height map (eq. 7) with per-cell hit count and last-hit time.

    Parameters
    ----------
    cell : float — cell size in metres (paper: 0.03).
    quantum : float — height quantum in metres (paper: 0.02); the stored heights are metric, the
        quantised map is `quantise(height, quantum)`.
    aggregate : {'max', 'mean', 'last'} — what a cell keeps when several points fall into it:
        the highest, the mean, or the latest by data time (ties: the later point in the input;
        the paper's code writes the last).
    revisit_gap : float — seconds. A point arriving more than this after the cell's previous hit
        starts a new *visit*: 'max' and 'mean' restart from it, so a pedestrian who has walked
        away leaves no ghost once the ground under him is seen again. `math.inf` keeps the
        all-time max/mean.
    tile : int — cells per tile side (power of two).
    anchor : (2,) float — world (x, y) of the corner of cell (0, 0); fixed for the map's life.
    min_hits : int — terrain analysis sees a cell once it holds this many points (`surface`):
        the aggregate of one or two noisy points is not yet a height to compare steps with.

    Points are assumed to arrive in time order across calls of `add_points`; inside one call any
    order is fine (they are sorted by cell and time).
    """

    def __init__(
        self,
        cell: float = 0.03,
        quantum: float = 0.02,
        aggregate: Aggregate = "max",
        *,
        revisit_gap: float = 1.0,
        tile: int = 64,
        anchor: tuple[float, float] = (0.0, 0.0),
        min_hits: int = 1,
    ) -> None:
        if not (isinstance(cell, int | float) and math.isfinite(cell) and cell > 0):
            msg = f"HeightMap: cell must be a finite number > 0 (metres), got {cell!r}"
            raise ValueError(msg)
        if not (isinstance(quantum, int | float) and math.isfinite(quantum) and quantum > 0):
            msg = f"HeightMap: quantum must be a finite number > 0 (metres), got {quantum!r}"
            raise ValueError(msg)
        if aggregate not in ("max", "mean", "last"):
            msg = f"HeightMap: aggregate must be 'max', 'mean' or 'last', got {aggregate!r}"
            raise ValueError(msg)
        if not revisit_gap > 0:
            msg = f"HeightMap: revisit_gap must be > 0 s (inf for never), got {revisit_gap!r}"
            raise ValueError(msg)
        if isinstance(min_hits, bool) or not isinstance(min_hits, int) or min_hits < 1:
            msg = f"HeightMap: min_hits must be an integer >= 1, got {min_hits!r}"
            raise ValueError(msg)
        self.min_hits = min_hits
        self.cell = float(cell)
        self.quantum = float(quantum)
        self.aggregate: Aggregate = aggregate
        self.revisit_gap = float(revisit_gap)
        self.anchor = (float(anchor[0]), float(anchor[1]))
        fields: dict[str, tuple[Any, Any]] = {
            "height": (np.float64, np.nan),
            "hits": (np.int32, 0),
            "last_hit": (np.float64, np.nan),
        }
        if min_hits > 1:
            fields["surface"] = (np.float64, np.nan)
        if aggregate == "mean":
            fields["zsum"] = (np.int64, 0)  # micrometres
            fields["vcount"] = (np.int32, 0)
        self.grid = TileGrid(fields, tile=tile)
        self.n_points = 0

    # -- indexing ----------------------------------------------------------------------------
    def cell_of(
        self, x: np.ndarray | float, y: np.ndarray | float
    ) -> tuple[np.ndarray, np.ndarray]:
        """(m, n) int64 cells of world points (eq. 7, floor)."""
        return cell_index(x, y, self.cell, self.anchor)

    def cell_corner(self, m: int, n: int) -> tuple[float, float]:
        """World (x, y) of the lower corner of cell (m, n)."""
        return (self.anchor[0] + m * self.cell, self.anchor[1] + n * self.cell)

    # -- updates -----------------------------------------------------------------------------
    def add_points(self, xyz: np.ndarray, t: np.ndarray | float) -> np.ndarray:
        """Put world points into the map (vectorised: sorting and reductions, no point loops).

        Parameters
        ----------
        xyz : (n, 3) float64 — metres, world frame; rows with a NaN are skipped.
        t : (n,) float64 or scalar — data time of each point in seconds.

        Returns
        -------
        (k,) int64 — sorted keys of the cells touched (`self.grid.cells(keys)` gives (m, n)).
        """
        return self._add(xyz, t, None).cells

    def add_points_ticked(
        self, xyz: np.ndarray, t: np.ndarray | float, ticks: np.ndarray
    ) -> TickHistory:
        """As `add_points` for points of several consecutive map updates (ticks) at once, and
        the height of every touched cell after each tick that touched it — what the map held
        after that tick, had the ticks been added one by one (the result is the same).

        ticks : (n,) int64 — the update each point belongs to, non-decreasing with time.
        """
        return self._add(xyz, t, np.asarray(ticks, dtype=np.int64))

    def _add(self, xyz: np.ndarray, t: np.ndarray | float, ticks: np.ndarray | None) -> TickHistory:
        xyz = np.asarray(xyz, dtype=np.float64)
        if xyz.ndim != 2 or xyz.shape[1] != 3:
            msg = f"HeightMap.add_points: xyz must be (n, 3), got shape {xyz.shape}"
            raise ValueError(msg)
        t = np.broadcast_to(np.asarray(t, dtype=np.float64), (xyz.shape[0],))
        if ticks is not None and ticks.shape != (xyz.shape[0],):
            msg = f"HeightMap.add_points_ticked: ticks must be ({xyz.shape[0]},), got {ticks.shape}"
            raise ValueError(msg)
        ok = np.isfinite(xyz).all(axis=1) & np.isfinite(t)
        if not ok.all():
            xyz, t = xyz[ok], t[ok]
            ticks = None if ticks is None else ticks[ok]
        if xyz.shape[0] == 0:
            return TickHistory.empty()
        m, n = self.cell_of(xyz[:, 0], xyz[:, 1])
        keys = self.grid.keys(m, n)
        # by cell, then tick, then time; stable, so ties keep the input order
        order = np.lexsort((t, keys) if ticks is None else (t, ticks, keys))
        ks, ts, zs = keys[order], t[order], xyz[order, 2]
        tk = None if ticks is None else ticks[order]
        n_pts = ks.size
        point = np.arange(n_pts)
        new_cell = np.empty(n_pts, bool)
        new_cell[0] = True
        np.not_equal(ks[1:], ks[:-1], out=new_cell[1:])
        starts = np.flatnonzero(new_cell)
        ends = np.append(starts[1:], n_pts)
        cell_of_point = np.cumsum(new_cell) - 1
        cells = ks[starts]
        grid = self.grid
        idx = grid.index(cells, create=True)
        data = grid.data
        before = data["height"][idx]
        old_hits = data["hits"][idx]
        old_last = data["last_hit"][idx]
        # the aggregate after each point, in order: `running`
        if self.aggregate == "last":
            running = zs
        else:
            # a visit starts at a cell's first point or after a gap longer than revisit_gap;
            # a cell's first visit here continues the stored one unless the gap says otherwise
            new_visit = new_cell.copy()
            new_visit[1:] |= np.diff(ts) > self.revisit_gap
            visit = np.cumsum(new_visit) - 1
            cont_cell = (old_hits > 0) & ~(ts[starts] - old_last > self.revisit_gap)
            cont = cont_cell[cell_of_point] & (visit == visit[starts][cell_of_point])
            owner = cell_of_point[cont]
            if self.aggregate == "max":
                # the running max is only read at the end of a (cell, tick, visit) segment:
                # each segment's max, then a running max over segments within a visit, exact
                # on ranks offset by visit
                seg_start = new_visit.copy()
                if tk is not None:
                    seg_start[1:] |= tk[1:] != tk[:-1]
                starts_s = np.flatnonzero(seg_start)
                ends_s = np.append(starts_s[1:], n_pts) - 1
                seg_max = np.maximum.reduceat(zs, starts_s)
                seg_visit = visit[starts_s]
                seg_running = _running_max(seg_max, seg_visit)
                seg_cont = cont[starts_s]
                seg_running[seg_cont] = np.fmax(
                    seg_running[seg_cont], before[cell_of_point[starts_s[seg_cont]]]
                )
                running = np.empty(n_pts)
                running[ends_s] = seg_running
            else:
                # running sums in whole micrometres: exact, so any chunking gives the same mean
                micro = np.rint(zs * _MEAN_SCALE).astype(np.int64)
                v_start = np.maximum.accumulate(np.where(new_visit, point, 0))
                csum = np.cumsum(micro)
                run_sum = csum - csum[v_start] + micro[v_start]
                run_count = point - v_start + 1
                run_sum[cont] += data["zsum"][idx][owner]
                run_count[cont] += data["vcount"][idx][owner]
                running = _mean(run_sum, run_count)
                data["zsum"][idx] = run_sum[ends - 1]
                data["vcount"][idx] = run_count[ends - 1]
        new_hits = old_hits + (ends - starts).astype(np.int32)
        data["height"][idx] = running[ends - 1]
        data["hits"][idx] = new_hits
        data["last_hit"][idx] = np.fmax(old_last, np.maximum.reduceat(ts, starts))
        if self.min_hits > 1:
            before = data["surface"][idx]
            data["surface"][idx] = np.where(new_hits >= self.min_hits, running[ends - 1], np.nan)
        self.n_points += n_pts
        if tk is None:
            return TickHistory(cells, before, index=idx)
        last_of_group = np.empty(n_pts, bool)
        last_of_group[-1] = True
        last_of_group[:-1] = new_cell[1:] | (tk[1:] != tk[:-1])
        g = np.flatnonzero(last_of_group)
        after = running[g]
        if self.min_hits > 1:
            owner_g = cell_of_point[g]
            hits_after = old_hits[owner_g] + (g - starts[owner_g] + 1)
            after = np.where(hits_after >= self.min_hits, after, np.nan)
        return TickHistory(cells, before, cell_of_point[g], tk[g], after, idx)

    # -- reading -----------------------------------------------------------------------------
    def bounds(self) -> tuple[int, int, int, int] | None:
        """(m0, m1, n0, n1): the tight cell range [m0, m1) × [n0, n1) of all hit cells."""
        lo_m = lo_n = None
        hi_m = hi_n = None
        t = self.grid.tile
        for (tm, tn), slot in self.grid.items():
            hit = self.grid.view("hits", slot) > 0
            rows = np.flatnonzero(hit.any(axis=1))
            if rows.size == 0:
                continue
            cols = np.flatnonzero(hit.any(axis=0))
            a0, a1 = tm * t + int(rows[0]), tm * t + int(rows[-1]) + 1
            b0, b1 = tn * t + int(cols[0]), tn * t + int(cols[-1]) + 1
            lo_m = a0 if lo_m is None else min(lo_m, a0)
            hi_m = a1 if hi_m is None else max(hi_m, a1)
            lo_n = b0 if lo_n is None else min(lo_n, b0)
            hi_n = b1 if hi_n is None else max(hi_n, b1)
        if lo_m is None:
            return None
        return (lo_m, hi_m, lo_n, hi_n)  # type: ignore[return-value]

    def heights_at(self, keys: np.ndarray) -> np.ndarray:
        """Heights (m; NaN unknown) at cell keys of any shape."""
        return self.grid.gather("height", keys)

    @property
    def surface_field(self) -> str:
        """The pool field terrain analysis reads: heights of cells with >= min_hits points."""
        return "surface" if self.min_hits > 1 else "height"

    @property
    def nbytes(self) -> int:
        """Bytes held by the map's tiles (bounded by the area seen)."""
        return self.grid.nbytes

    def to_layers(
        self,
        bounds: tuple[int, int, int, int] | None = None,
        *,
        radius: int = 1,
        k: float = 1.0,
        mode: SmoothMode = "normalised",
        min_weight: float = 0.4,
        max_cells: int = 100_000_000,
    ) -> MapLayers:
        """The map as `MapLayers`: height, height_smoothed, hits, last_hit, unknown.

        Parameters
        ----------
        bounds : (m0, m1, n0, n1) — cells [m0, m1) × [n0, n1); default the tight range of hit
            cells (nothing beyond it can be filled). Smoothing looks one radius beyond `bounds`, so
            a window has the same values as the whole map at the same cells.
        radius, k, mode, min_weight : eq. (11), see `smooth`. In ``mode="paper"`` the quantised
            heights (unknown = 0) are smoothed, as A[m][n] in the paper.
        max_cells : refuse (ValueError) to build a dense array larger than this.

        The gradient and obstacle-memory layers belong to `workbench.terrain`; the pipeline adds
        them.
        """
        if bounds is None:
            bounds = self.bounds() or (0, 0, 0, 0)
        m0, m1, n0, n1 = (int(v) for v in bounds)
        if m1 < m0 or n1 < n0:
            msg = f"HeightMap.to_layers: empty or inverted bounds {bounds!r}"
            raise ValueError(msg)
        if (m1 - m0) * (n1 - n0) > max_cells:
            msg = (
                f"HeightMap.to_layers: bounds {bounds!r} span {(m1 - m0) * (n1 - n0)} cells, "
                f"more than max_cells={max_cells}; ask for a window"
            )
            raise ValueError(msg)
        r = radius
        padded = self.grid.dense("height", m0 - r, m1 + r, n0 - r, n1 + r)
        height = padded[r : padded.shape[0] - r, r : padded.shape[1] - r]
        if mode == "paper":
            smoothed = smooth(
                np.nan_to_num(quantise(padded, self.quantum), nan=0.0) * self.quantum,
                radius=r,
                k=k,
                mode="paper",
            )
        else:
            smoothed = smooth(padded, radius=r, k=k, mode=mode, min_weight=min_weight)
        smoothed = smoothed[r : padded.shape[0] - r, r : padded.shape[1] - r]
        hits = self.grid.dense("hits", m0, m1, n0, n1)
        return MapLayers(
            origin=np.array(self.cell_corner(m0, n0)),
            cell=self.cell,
            quantum=self.quantum,
            layers={
                "height": height,
                "height_smoothed": smoothed,
                "hits": hits,
                "last_hit": self.grid.dense("last_hit", m0, m1, n0, n1),
                "unknown": hits == 0,
            },
            meta={
                "aggregate": self.aggregate,
                "revisit_gap": self.revisit_gap,
                "smoothing": {"radius": r, "k": k, "mode": mode, "min_weight": min_weight},
                "cell_bounds": [m0, m1, n0, n1],
                "anchor": list(self.anchor),
            },
        )

    def window(self, x: float, y: float, half_cells: int, **kwargs: Any) -> MapLayers:
        """The (2·half_cells)² cells centred on world (x, y): cells m − h … m + h − 1 (likewise n),
        with (m, n) the cell holding (x, y). `kwargs` as for `to_layers`."""
        m, n = self.cell_of(x, y)
        mi, ni, h = int(m), int(n), int(half_cells)
        return self.to_layers((mi - h, mi + h, ni - h, ni + h), **kwargs)
