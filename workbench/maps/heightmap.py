"""The height map of eq. (7): m = ⌊x/cell⌋, n = ⌊y/cell⌋, ``A[m][n]`` = ⌊z/quantum⌋, grown in tiles.

Cells are world-anchored and floor-indexed (m = ⌊(x − x_anchor)/cell⌋, never C truncation), kept
in square tiles (`workbench.maps.tiles`) created on first use, so the map grows in every direction
without clipping and its memory is bounded by the area seen, not by the duration. Unknown cells
are NaN, not 0. `HeightMap.to_layers` adds the smoothing of eq. (11) (`workbench.maps.smoothing`).
Pure numpy/scipy.
"""

from __future__ import annotations

import math
from typing import Any, Literal

import numpy as np

from workbench.errors import InputError
from workbench.maps.history import TickHistory
from workbench.maps.layers import MapLayers
from workbench.maps.smoothing import SmoothMode, smooth
from workbench.maps.tiles import TileGrid, partition_tiles

__all__ = ["Aggregate", "HeightMap", "cell_index", "quantise"]

Aggregate = Literal["max", "mean", "last"]

#: `quantise` counts a height within this many quanta below a multiple of the quantum as that
#: multiple: far above the rounding of z/quantum (≈ 1e-16 · |z/quantum|), far below any
#: sensor's resolution (1e-9 quantum = 2e-11 m at 2 cm)
QUANTISE_EPS = 1e-9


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
        raise InputError(msg)
    x = np.asarray(x, dtype=np.float64)
    y = np.asarray(y, dtype=np.float64)
    if not (np.isfinite(x).all() and np.isfinite(y).all()):
        msg = "cell_index: x and y must be finite (drop NaN points first)"
        raise InputError(msg)
    m = np.floor((x - origin[0]) / cell).astype(np.int64)
    n = np.floor((y - origin[1]) / cell).astype(np.int64)
    return m, n


def quantise(z: np.ndarray | float, quantum: float) -> np.ndarray:
    """Eq. (7)'s height quantisation with floor: A = ⌊z/quantum⌋ (in quanta, as float64).

    NaN (unknown) stays NaN. Floor, not truncation: −1 cm is quantum −1 at 2 cm, not 0.

    Exact at multiples of the quantum: z/quantum is rounded in binary (−0.14/0.02 is
    −7.000000000000001, 0.06/0.02 is 2.9999999999999996), so the floor is taken of
    z/quantum + `QUANTISE_EPS` (1e-9 quantum): −0.14 m is −7 and 0.06 m is 3 quanta, as in whole
    centimetres. A height less than 1e-9 quantum below a multiple counts as that multiple.

    Examples
    --------
    >>> quantise([0.05, -0.01, 0.0399, np.nan], 0.02).tolist()
    [2.0, -1.0, 1.0, nan]
    >>> quantise([-0.14, 0.14, 0.06, -0.06], 0.02).tolist()
    [-7.0, 7.0, 3.0, -3.0]
    """
    if not quantum > 0:
        msg = f"quantise: quantum must be > 0 m, got {quantum!r}"
        raise InputError(msg)
    return np.floor(np.asarray(z, dtype=np.float64) / quantum + QUANTISE_EPS)


_MEAN_SCALE = 1e6  # the 'mean' aggregate sums heights in whole micrometres


def _mean(total: np.ndarray, count: np.ndarray) -> np.ndarray:
    return total / (count * _MEAN_SCALE)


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
    store_surface : bool — keep those heights as a field of their own (``surface``, read by the
        numpy path of the map pipeline); False saves its 8 bytes a cell where the reader derives
        them from ``height`` and ``hits`` (the compiled path, `workbench.maps._kernels`).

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
        store_surface: bool = True,
    ) -> None:
        if not (isinstance(cell, int | float) and math.isfinite(cell) and cell > 0):
            msg = f"HeightMap: cell must be a finite number > 0 (metres), got {cell!r}"
            raise InputError(msg)
        if not (isinstance(quantum, int | float) and math.isfinite(quantum) and quantum > 0):
            msg = f"HeightMap: quantum must be a finite number > 0 (metres), got {quantum!r}"
            raise InputError(msg)
        if aggregate not in ("max", "mean", "last"):
            msg = f"HeightMap: aggregate must be 'max', 'mean' or 'last', got {aggregate!r}"
            raise InputError(msg)
        if not revisit_gap > 0:
            msg = f"HeightMap: revisit_gap must be > 0 s (inf for never), got {revisit_gap!r}"
            raise InputError(msg)
        if isinstance(min_hits, bool) or not isinstance(min_hits, int) or min_hits < 1:
            msg = f"HeightMap: min_hits must be an integer >= 1, got {min_hits!r}"
            raise InputError(msg)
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
        if min_hits > 1 and store_surface:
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

    def in_reach(self, x: np.ndarray | float, y: np.ndarray | float) -> np.ndarray:
        """True where world (x, y) falls in a cell the map can hold (`TileGrid.reach`; ±2,000 km
        at 3 cm and 64-cell tiles); NaN counts as in reach (`add_points` skips it anyway)."""
        lim = self.grid.reach
        with np.errstate(invalid="ignore"):
            m = np.floor((np.asarray(x, dtype=np.float64) - self.anchor[0]) / self.cell)
            n = np.floor((np.asarray(y, dtype=np.float64) - self.anchor[1]) / self.cell)
            return ~((m < -lim) | (m >= lim) | (n < -lim) | (n >= lim))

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
            raise InputError(msg)
        t = np.broadcast_to(np.asarray(t, dtype=np.float64), (xyz.shape[0],))
        if ticks is not None and ticks.shape != (xyz.shape[0],):
            msg = f"HeightMap.add_points_ticked: ticks must be ({xyz.shape[0]},), got {ticks.shape}"
            raise InputError(msg)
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
        if "surface" in data:
            before = data["surface"][idx]
            data["surface"][idx] = np.where(new_hits >= self.min_hits, running[ends - 1], np.nan)
        elif self.min_hits > 1:  # the surface as terrain analysis sees it, derived
            before = np.where(old_hits >= self.min_hits, before, np.nan)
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
    def tile_extents(self) -> np.ndarray:
        """(k, 6) int64: for every tile holding a hit cell, its tile index (tm, tn) and the tight
        cell range [m0, m1) × [n0, n1) of its hit cells; rows in tile-creation order."""
        rows_out = []
        t = self.grid.tile
        for (tm, tn), slot in self.grid.items():
            hit = self.grid.view("hits", slot) > 0
            rows = np.flatnonzero(hit.any(axis=1))
            if rows.size == 0:
                continue
            cols = np.flatnonzero(hit.any(axis=0))
            a0, a1 = tm * t + int(rows[0]), tm * t + int(rows[-1]) + 1
            b0, b1 = tn * t + int(cols[0]), tn * t + int(cols[-1]) + 1
            rows_out.append((tm, tn, a0, a1, b0, b1))
        return np.array(rows_out, np.int64).reshape(-1, 6)

    def bounds(self) -> tuple[int, int, int, int] | None:
        """(m0, m1, n0, n1): the tight cell range [m0, m1) × [n0, n1) of all hit cells."""
        ext = self.tile_extents()
        if ext.shape[0] == 0:
            return None
        return (
            int(ext[:, 2].min()),
            int(ext[:, 3].max()),
            int(ext[:, 4].min()),
            int(ext[:, 5].max()),
        )

    def regions(
        self, *, extents: np.ndarray | None = None, **kwargs: Any
    ) -> list[tuple[int, int, int, int]]:
        """The hit cells as disjoint regions (m0, m1, n0, n1), each the tight cell range of its
        hit cells, whose boxes are mostly full (`workbench.maps.tiles.partition_tiles`,
        `kwargs` its limits): one region, `bounds()`, for any map that fits in one box; several
        for patches far apart or a long diagonal drive. Largest first (most hit tiles; ties in
        tile order). `extents`: `tile_extents()` when the caller has it (the compiled
        `_kernels.dense.tile_extents`)."""
        ext = self.tile_extents() if extents is None else extents
        if ext.shape[0] == 0:
            return []
        parts = partition_tiles(ext[:, 0], ext[:, 1], **kwargs)
        parts.sort(key=lambda i: -i.size)  # stable: ties keep the tile order
        return [
            (
                int(ext[i, 2].min()),
                int(ext[i, 3].max()),
                int(ext[i, 4].min()),
                int(ext[i, 5].max()),
            )
            for i in parts
        ]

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
            heights (unknown = 0) are smoothed, as ``A[m][n]`` in the paper.
        max_cells : refuse (ValueError) to build a dense array larger than this.

        The gradient and obstacle-memory layers are added by `workbench.maps.analysis.analyse`.
        Without `bounds`, a sparse map comes as its regions (`regions`; `MapLayers.regions`),
        never as one box over patches far apart.
        """
        kwargs = {"radius": radius, "k": k, "mode": mode, "min_weight": min_weight}
        if bounds is None:
            regions = self.regions() or [(0, 0, 0, 0)]
            main = self.to_layers(regions[0], max_cells=max_cells, **kwargs)
            main.regions = [self.to_layers(b, max_cells=max_cells, **kwargs) for b in regions[1:]]
            return main
        m0, m1, n0, n1 = (int(v) for v in bounds)
        if m1 < m0 or n1 < n0:
            msg = f"HeightMap.to_layers: empty or inverted bounds {bounds!r}"
            raise InputError(msg)
        if (m1 - m0) * (n1 - n0) > max_cells:
            msg = (
                f"HeightMap.to_layers: bounds {bounds!r} span {(m1 - m0) * (n1 - n0)} cells, "
                f"more than max_cells={max_cells}; ask for a window"
            )
            raise InputError(msg)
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
