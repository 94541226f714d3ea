"""CAS-style certainty-assisted spatial filter, after Ye & Borenstein (2004) — re-derived.

The original paper's text is not available to us (reference/filters.md §1): this is its
published principle made concrete, not a re-implementation. PAPER §4 calls CAS an offline
filter of the height map; here it runs on a window of scans (or the whole log) and maps its
cell decisions back to readings, so it also runs on a stream, with the window's latency.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from workbench.errors import InputError
from workbench.filters._cloud import scatter_keep, world_points
from workbench.filters._registry import FilterSpec
from workbench.filters._stream import ChunkedFilter, chunked_batch
from workbench.filters.exact import METRES
from workbench.filters.median import _window_median
from workbench.geometry import Mount
from workbench.scan import ScanBlock
from workbench.schema import ConfigValueError, spec

__all__ = [
    "CasGrid",
    "CasParams",
    "CasStyleFilter",
    "cas_fill",
    "cas_filter",
    "cas_grid",
    "cas_points",
]

# the 8 neighbours of a cell, (dx, dy) (the missing-data fill's ring)
_OFFSETS = np.array([(dx, dy) for dx in (-1, 0, 1) for dy in (-1, 0, 1) if dx or dy])


def _ring(radius: int) -> np.ndarray:
    """(k, 2) int — the (dx, dy) offsets of the (2·radius + 1)² window but its centre."""
    steps = range(-radius, radius + 1)
    return np.array([(dx, dy) for dx in steps for dy in steps if dx or dy])


@dataclass(frozen=True)
class CasParams:
    """Parameters of the CAS-style filter (reference/filters.md §1.3).

    cell : m — world grid cell (≈ 1–2 beam footprints at the working range).
    c_min : the certainty threshold — distinct scans that must hit a cell (motion continuity).
    min_neighbours : certain cells needed in the neighbourhood (spatial support).
    neighbourhood : cells either side of a cell that count as its neighbours: 1 = the 8 cells
        of the 3×3 window (default), 2 = the 24 of the 5×5 window, …
    statistic : {'max', 'mean'} — the cell height tested: ``max`` (default) is what the height
        map keeps (DESIGN §5's default aggregate), so a spurious return high in a well-hit cell
        is judged as the map would show it; ``mean`` lets the cell's other hits average it away.
    delta_h : m — the height tolerance Δh of the continuity test; unset (default): Δh =
        max(3·sigma_z, cell·tan(slope_max_deg)) (3 cm with the defaults).
    sigma_z : m — height noise; slope_max_deg : steepest terrain slope accepted between
        neighbouring cells (both only for the default Δh).
    window : scans per grid (0 = the whole log or stream); margin : context scans either side.
    """

    cell: float = field(default=0.05, metadata=spec(lo=0.0, hi=10.0, lo_open=True))
    c_min: int = field(default=2, metadata=spec(lo=1, hi=1000))
    min_neighbours: int = field(default=2, metadata=spec(lo=0, hi=120))
    sigma_z: float = field(default=0.01, metadata=spec(lo=0.0, hi=10.0))
    slope_max_deg: float = field(default=30.0, metadata=spec(lo=0.0, hi=89.9))
    window: int = field(default=0, metadata=spec(lo=0))
    margin: int = field(default=0, metadata=spec(lo=0))
    neighbourhood: int = field(default=1, metadata=spec(lo=1, hi=5))
    statistic: Literal["max", "mean"] = "max"
    delta_h: float | None = field(default=None, metadata=spec(lo=0.0, hi=10.0))

    def __post_init__(self) -> None:
        ring = (2 * self.neighbourhood + 1) ** 2 - 1
        if self.min_neighbours > ring:
            raise ConfigValueError(
                "min_neighbours",
                f"min_neighbours must be <= {ring} (the cells of a neighbourhood of "
                f"{self.neighbourhood}), got {self.min_neighbours!r}",
            )
        if self.statistic not in ("max", "mean"):
            raise ConfigValueError(
                "statistic", f"statistic must be 'max' or 'mean', got {self.statistic!r}"
            )

    @property
    def height_tolerance(self) -> float:
        """Δh in metres."""
        if self.delta_h is not None:
            return float(self.delta_h)
        return max(3.0 * self.sigma_z, self.cell * np.tan(np.deg2rad(self.slope_max_deg)))


@dataclass(frozen=True)
class CasGrid:
    """The sparse elevation and certainty maps of a set of points.

    keys : (n_cells,) int64 — sorted cell keys; cell_of : (m,) int64 — each point's cell index;
    certainty : (n_cells,) int64 — distinct scans that hit the cell; height : (n_cells,) float64
    — mean elevation (m); height_max : (n_cells,) float64; hits : (n_cells,) int64 — points;
    ix, iy : (n_cells,) int64 — world cell indices (floor(x / cell), floor(y / cell)).
    """

    keys: np.ndarray
    cell_of: np.ndarray
    certainty: np.ndarray
    height: np.ndarray
    height_max: np.ndarray
    hits: np.ndarray
    ix: np.ndarray
    iy: np.ndarray
    stride: int


#: spare cells around the occupied ones in a grid's keys: the largest `neighbourhood`
_SPARE = 5


def cas_grid(points: np.ndarray, scan_index: np.ndarray, *, cell: float) -> CasGrid:
    """Bin world points into the cells of a `cell`-metre grid: elevation (mean, max) and
    certainty (hits from distinct scans) per occupied cell."""
    points = np.asarray(points, dtype=np.float64)
    scan_index = np.asarray(scan_index, dtype=np.int64)
    ix = np.floor(points[:, 0] / cell).astype(np.int64)
    iy = np.floor(points[:, 1] / cell).astype(np.int64)
    if len(points) == 0:
        empty = np.zeros(0, np.int64)
        return CasGrid(empty, empty, empty, np.zeros(0), np.zeros(0), empty, empty, empty, 1)
    # spare cells on each side for the neighbours (up to the largest neighbourhood, 5)
    x0, y0 = ix.min() - _SPARE, iy.min() - _SPARE
    stride = int(iy.max() - y0 + 1 + _SPARE)
    keys, cell_of = np.unique((ix - x0) * stride + (iy - y0), return_inverse=True)
    n_cells = len(keys)
    n_scan = int(scan_index.max()) + 1
    pairs = np.unique(cell_of * n_scan + scan_index)
    certainty = np.bincount(pairs // n_scan, minlength=n_cells)
    hits = np.bincount(cell_of, minlength=n_cells)
    height = np.bincount(cell_of, weights=points[:, 2], minlength=n_cells) / hits
    height_max = np.full(n_cells, -np.inf)
    np.maximum.at(height_max, cell_of, points[:, 2])
    return CasGrid(
        keys=keys,
        cell_of=cell_of,
        certainty=certainty,
        height=height,
        height_max=height_max,
        hits=hits,
        ix=keys // stride + x0,
        iy=keys % stride + y0,
        stride=stride,
    )


def _cell_decision(grid: CasGrid, params: CasParams) -> np.ndarray:
    """(n_cells,) bool — the cells whose readings are kept."""
    certain = grid.certainty >= params.c_min
    n_cells = len(grid.keys)
    if n_cells == 0:
        return certain
    height = grid.height_max if params.statistic == "max" else grid.height
    ring = _ring(params.neighbourhood)
    neighbour_keys = grid.keys[:, None] + (ring[:, 0] * grid.stride + ring[:, 1])[None, :]
    pos = np.clip(np.searchsorted(grid.keys, neighbour_keys), 0, n_cells - 1)
    found = (grid.keys[pos] == neighbour_keys) & certain[pos]
    neighbour_height = np.where(found, height[pos], np.nan)
    support = found.sum(axis=1)
    med = _window_median(neighbour_height)
    with np.errstate(invalid="ignore"):
        # a tie (|H − median| = Δh) is consistent: workbench.filters.exact
        consistent = METRES.le(np.abs(height - med), params.height_tolerance)
    if params.min_neighbours == 0:
        consistent |= support == 0  # nothing to compare with and nothing required
    return certain & (support >= params.min_neighbours) & consistent


def cas_points(points: np.ndarray, scan_index: np.ndarray, params: CasParams) -> np.ndarray:
    """(m,) bool — the CAS-style decision (rules in `cas_filter`) for world points (m, 3) in
    metres, each tagged with the scan (m,) int that produced it."""
    grid = cas_grid(points, scan_index, cell=params.cell)
    return _cell_decision(grid, params)[grid.cell_of]


def _decide(block: ScanBlock, params: CasParams, mount: Mount) -> np.ndarray:
    points, flat = world_points(block, mount)
    kept = cas_points(points, flat // block.n_beams, params)
    return scatter_keep(block.ranges.shape, flat, kept)


def cas_filter(
    block: ScanBlock,
    *,
    mount: Mount,
    cell: float = 0.05,
    c_min: int = 2,
    min_neighbours: int = 2,
    sigma_z: float = 0.01,
    slope_max_deg: float = 30.0,
    window: int = 0,
    margin: int = 0,
    neighbourhood: int = 1,
    statistic: str = "max",
    delta_h: float | None = None,
) -> np.ndarray:
    """keep : (n_scans, n_beams) bool — the CAS-style decision for every reading.

    The rules (a reading's world point falls in cell c of a `cell`-metre grid built from the
    block, or from each window of scans with its margins; the neighbours of c are the cells of
    its (2·neighbourhood + 1)² window):

    1. **Motion continuity** — c was hit in at least `c_min` distinct scans (certainty map).
    2. **Spatial support** — at least `min_neighbours` of c's neighbours are certain
       (themselves hit in ≥ `c_min` scans).
    3. **Spatial continuity** — |H(c) − median of H over the certain neighbours| ≤ Δh (a tie
       passes), with H the cell's `statistic` of its elevations — the maximum by default, as
       the height map keeps it — and Δh = `delta_h`, or max(3·sigma_z, cell·tan(slope_max_deg)).

    A reading is kept when its cell passes all three; NaN readings are never kept. Cells are
    judged, not single readings: with the maximum a spurious return high in a well-hit cell
    takes the cell's readings with it (as it would raise the map's cell); with the mean it
    survives, averaged away — the weakness with mixed pixels that PAPER §4 reports. The
    missing-data fill of CAS is `cas_fill` (for maps; it does not change `keep`).
    """
    params = CasParams(
        cell=cell,
        c_min=c_min,
        min_neighbours=min_neighbours,
        sigma_z=sigma_z,
        slope_max_deg=slope_max_deg,
        window=window,
        margin=margin,
        neighbourhood=neighbourhood,
        statistic=statistic,  # type: ignore[arg-type]
        delta_h=delta_h,
    )
    return chunked_batch(
        block, lambda b: _decide(b, params, mount), window=params.window, margin=params.margin
    )


def cas_fill(height: np.ndarray, *, min_neighbours: int = 5) -> np.ndarray:
    """CAS's missing-data fill on a dense elevation grid: an unknown (NaN) cell with at least
    `min_neighbours` known cells among its 8 neighbours takes their median.

    Parameters
    ----------
    height : (n_x, n_y) float — metres; NaN = unknown.

    Returns
    -------
    (n_x, n_y) float64 — a filled copy (one pass; known cells unchanged).
    """
    h = np.asarray(height, dtype=np.float64)
    if h.ndim != 2:
        msg = f"height must be a 2-D grid, got shape {h.shape}"
        raise InputError(msg)
    nx, ny = h.shape
    padded = np.full((nx + 2, ny + 2), np.nan)
    padded[1:-1, 1:-1] = h
    stack = np.stack(
        [padded[1 + dx : 1 + dx + nx, 1 + dy : 1 + dy + ny] for dx, dy in _OFFSETS], -1
    )
    known = np.isfinite(stack).sum(axis=-1)
    out = h.copy()
    fill = np.isnan(h) & (known >= min_neighbours)
    if fill.any():
        out[fill] = _window_median(stack[fill])
    return out


class CasStyleFilter(ChunkedFilter):
    """Streaming CAS-style filter: each window of scans is decided once `margin` later scans
    have arrived (latency window + margin − 1 scans); window 0 decides the whole stream at
    `flush()` — the offline filter of PAPER §4 run on a stream."""

    name = "cas"
    params_type = CasParams

    def decide(self, block: ScanBlock) -> np.ndarray:
        return _decide(block, self.params, self.mount)


SPEC = FilterSpec(
    name="cas",
    params=CasParams,
    summary="CAS-style certainty-assisted spatial filter (after Ye & Borenstein 2004, re-derived)",
    latency="window + margin − 1 scans; window 0: the whole stream (decided at flush)",
    run_batch=lambda block, p, mount: cas_filter(block, mount=mount, **dataclasses.asdict(p)),
    run_stream=lambda p, mount: CasStyleFilter(p, mount=mount),
    uses_mount=True,
)
