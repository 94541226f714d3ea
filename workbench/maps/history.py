"""What one batch of height-map updates did, tick by tick: the touched cells, their heights before
the batch and after every tick that touched them, and the replay that gathers each (cell, tick)'s
neighbourhood as it stood after its tick (the input of eq. 12 in the streaming update).

Written by `HeightMap.add_points_ticked`; read by the map pipeline. Pure numpy.
"""

from __future__ import annotations

import numpy as np

__all__ = ["TickHistory"]


def _stable_order(ticks: np.ndarray) -> np.ndarray:
    """`np.argsort(ticks, kind="stable")`; as 16-bit offsets when the ticks span fewer than
    32,768 (numpy sorts those by radix, in linear time: the same permutation)."""
    if ticks.size and int(ticks.max()) - int(ticks.min()) < (1 << 15):
        return np.argsort((ticks - ticks.min()).astype(np.int16), kind="stable")
    return np.argsort(ticks, kind="stable")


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
