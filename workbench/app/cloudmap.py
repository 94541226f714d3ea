"""A point cloud from anywhere → the survey form of the map (the root side of `workbench map
--input CLOUD`): height map (eq. 7), eq. (11) filling, eq. (12) terrain, obstacle memory (13)
and segmentation, through `workbench.maps.pipeline.map_from_cloud`.

Memory. A cloud is one survey: every hit cell is observed once (increment where g > threshold,
0 elsewhere, −1 unknown) and nothing is forgotten. When the points carry times (a `time`,
`timestamp`, `gps_time` … field), the data clock is theirs: each cell's observation is dated by
its last point (`last_hit`) and forgets −1 every `terrain.forget_period` seconds from then to the
cloud's last point (`workbench.maps.memory.forget`, in every region of a sparse map). A cloud has
no robot position, so the forgetting window is the whole map (not the 300 × 300 cells around a
robot), which the map's meta records.

Grid. The grid is anchored at the data (`grid_anchor`: the corner of the tile at the cloud's
centre when the cloud is beyond the grid's reach from (0, 0)), so UTM coordinates or a national
grid map at any cell; the origin stays float64 world metres in the map and every export. The
default cell of a cloud comes from its point spacing (`cloud_defaults`), and the memory the map
will take is estimated before the grid is allocated (`check_memory`).
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path
from typing import Any

import numpy as np

from workbench.errors import InputError
from workbench.maps.config import MapConfig
from workbench.maps.layers import MapLayers
from workbench.maps.memory import forget
from workbench.maps.pipeline import map_from_cloud
from workbench.maps.segmentation import segment_obstacles
from workbench.maps.tiles import TileGrid

__all__ = [
    "BYTES_PER_CELL",
    "THRESHOLD_SLOPE",
    "MapMemoryError",
    "check_memory",
    "cloud_defaults",
    "grid_anchor",
    "map_bytes",
    "map_config_with",
    "map_point_cloud",
    "point_spacing",
]

#: bytes per cell of a tile the map touches, at the peak of the analysis: the tile pools
#: (height, hits, last_hit, surface: 28) and the dense analysis of a region (~120)
BYTES_PER_CELL = 148
#: the default threshold of a coarse cell: the step of this slope (tan 26.6°) over one cell.
#: On the ISPRS samples at their default cells (2.5, 3, 3 m) it gives point F1 0.58 / 0.42 /
#: 0.64 against 0.55 / 0.39 / 0.64 for the paper's slope (4 cm over 3 cm: 1.33)
THRESHOLD_SLOPE = 0.5
#: cell sizes the defaults and the hints pick from (× 10^k metres)
_NICE = (1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0, 6.0, 8.0)
#: points whose nearest neighbour is measured for the spacing
SPACING_SAMPLE = 10_000
#: the tree of the spacing holds at most this many points (a random subset beyond)
SPACING_TREE = 2_000_000


class MapMemoryError(InputError):
    """The map of a cloud would not fit in memory at the asked cell; the message names the cell
    that fits."""


def map_config_with(
    config: MapConfig, *, cell: float | None = None, threshold: float | None = None
) -> MapConfig:
    """`config` with the grid cell (m) and/or the eq. (12) threshold (m) replaced."""
    if cell is not None:
        if not (cell > 0 and math.isfinite(cell)):
            msg = f"--cell must be a positive number of metres, got {cell!r}"
            raise InputError(msg)
        config = dataclasses.replace(config, grid=dataclasses.replace(config.grid, cell=cell))
    if threshold is not None:
        if not (threshold >= 0 and math.isfinite(threshold)):
            msg = f"--threshold must be >= 0 metres, got {threshold!r}"
            raise InputError(msg)
        config = dataclasses.replace(
            config, terrain=dataclasses.replace(config.terrain, threshold=threshold)
        )
    return config


def nice_cell(value: float, *, nearest: bool = False) -> float:
    """The smallest of 1, 1.5, 2, 2.5, 3, 4, 5, 6, 8 × 10^k metres that is ≥ `value` (> 0), or
    with `nearest` the one nearest to it (on a log scale).

    >>> nice_cell(0.021), nice_cell(1.7), nice_cell(0.03), nice_cell(3.1, nearest=True)
    (0.025, 2.0, 0.03, 3.0)
    """
    exp = math.floor(math.log10(value))
    steps = [float(f"{m}e{k}") for k in (exp - 1, exp, exp + 1) for m in _NICE]
    if nearest:
        return min(steps, key=lambda c: abs(math.log(c / value)))
    return next(c for c in steps if c >= value * (1 - 1e-9))


def point_spacing(
    xyz: np.ndarray, *, sample: int = SPACING_SAMPLE, seed: int = 0, k: int = 1
) -> float:
    """The median distance (m) from a point to its `k`-th nearest other point (scipy cKDTree);
    k = 1: the point spacing.

    xyz : (n, 3) float64 — metres, finite. `sample` points are queried against the whole cloud
    (or a random subset of `SPACING_TREE` points, the distance then scaled by the square root
    of the subset's fraction: a surface's spacing goes as 1/√density); coincident points are
    skipped. Returns NaN when there are not k + 1 distinct points."""
    from scipy.spatial import cKDTree

    n = xyz.shape[0]
    rng = np.random.default_rng(seed)
    tree_pts, scale = xyz, 1.0
    if n > SPACING_TREE:
        tree_pts = xyz[rng.choice(n, SPACING_TREE, replace=False)]
        scale = math.sqrt(SPACING_TREE / n)
    m = tree_pts.shape[0]
    if m < k + 1:
        return math.nan
    query = tree_pts[rng.choice(m, sample, replace=False)] if m > sample else tree_pts
    dist, _ = cKDTree(tree_pts).query(query, k=min(m, k + 8))
    dist = np.asarray(dist).reshape(query.shape[0], -1)
    dist = np.sort(np.where(dist > 0, dist, np.inf), axis=1)[:, k - 1]  # coincident skipped
    dist = dist[np.isfinite(dist)]
    return float(np.median(dist)) * scale if dist.size else math.nan


def cloud_defaults(
    xyz: np.ndarray,
    config: MapConfig,
    *,
    cell: float | None = None,
    threshold: float | None = None,
) -> tuple[MapConfig, dict[str, Any]]:
    """The config for a cloud: the cell `cell` or, if None, from the point spacing in x, y (the
    map's plane): the cell that holds 4 points on average, √(4/ρ) with the density ρ = 3.67 /
    (π r₄²) from the median distance r₄ to the 4th nearest neighbour (`point_spacing(k=4)`;
    3.67 makes it the median of a random cloud's), so eq. (12)'s `min_hits` are met; the
    `nice_cell` nearest to it, never below the config's cell (a turret cloud keeps its 3 cm,
    an airborne one gets metres). The threshold `threshold` or, if None, scaled with the cell:
    the step of a slope of `THRESHOLD_SLOPE` over one cell, never below the config's (4 cm up
    to 8 cm cells, 1.25 m at 2.5 m; at most 10 m). Returns the config and what was chosen (for
    the summary line)."""
    info: dict[str, Any] = {"cell_from": "--cell" if cell is not None else "config"}
    if cell is None:
        plane = np.column_stack([xyz[:, 0], xyz[:, 1], np.zeros(xyz.shape[0])])
        info["spacing"] = point_spacing(plane)
        fourth = point_spacing(plane, k=4)
        if math.isfinite(fourth):
            per_4_points = fourth * math.sqrt(4 * math.pi / 3.67)
            cell = max(config.grid.cell, nice_cell(per_4_points, nearest=True))
            info["cell_from"] = "spacing"
        else:
            cell = config.grid.cell
    info["threshold_from"] = "--threshold" if threshold is not None else "config"
    if threshold is None:
        threshold = config.terrain.threshold
        if THRESHOLD_SLOPE * cell > threshold:
            threshold = min(THRESHOLD_SLOPE * cell, 10.0)
            info["threshold_from"] = "scaled"
    out = map_config_with(config, cell=cell, threshold=threshold)
    info.update(cell=out.grid.cell, threshold=out.terrain.threshold)
    return out, info


def grid_anchor(xyz: np.ndarray, cell: float, tile: int = 64) -> tuple[float, float]:
    """The world x, y (m) of the grid's cell (0, 0) for a cloud: (0, 0) when every point is
    within half the grid's reach of it (every map near the origin, as before), else the corner
    of the tile at the centre of the cloud's box (a multiple of cell × tile, so the cells stay
    on the world multiples of the cell). Raises InputError when the cloud is wider than the
    grid reaches at this cell."""
    xy = xyz[:, :2]
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    reach = TileGrid({"hits": (np.int32, 0)}, tile=tile).reach  # cells each side
    if float(np.abs(np.concatenate([lo, hi])).max()) / cell < reach / 2:
        return (0.0, 0.0)
    span = cell * tile
    anchor = np.floor((lo + hi) / 2 / span) * span
    far = float(np.max(np.maximum(anchor - lo, hi - anchor))) / cell
    if far >= reach:
        wide = float(np.max(hi - lo))
        msg = (
            f"the cloud is {wide / 1000:.1f} km wide: at a cell of {cell:g} m the grid reaches "
            f"±{reach * cell / 1000:.1f} km; use --cell {nice_cell(2 * wide / reach):g} or more"
        )
        raise InputError(msg)
    return (float(anchor[0]), float(anchor[1]))


def map_bytes(
    xyz: np.ndarray, cell: float, tile: int = 64, anchor: tuple[float, float] = (0.0, 0.0)
) -> tuple[int, int]:
    """(bytes at the peak, tiles) of the map of `xyz` at `cell`: `BYTES_PER_CELL` per cell of
    every tile a point falls in."""
    m = np.floor((xyz[:, 0] - anchor[0]) / cell).astype(np.int64) >> (tile.bit_length() - 1)
    n = np.floor((xyz[:, 1] - anchor[1]) / cell).astype(np.int64) >> (tile.bit_length() - 1)
    tiles = int(np.unique((m - m.min()) * (int(n.max() - n.min()) + 1) + (n - n.min())).size)
    return tiles * tile * tile * BYTES_PER_CELL, tiles


def available_bytes() -> int | None:
    """MemAvailable of /proc/meminfo in bytes (None where there is none)."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except OSError:
        return None
    return None


def check_memory(
    xyz: np.ndarray, config: MapConfig, anchor: tuple[float, float], max_bytes: int | None
) -> dict[str, Any]:
    """The memory estimate of the map (`map_bytes`); raises MapMemoryError naming the smallest
    nice cell that fits when it exceeds `max_bytes` (None: 80 % of the memory available now)."""
    cell, tile = config.grid.cell, config.grid.tile
    need, tiles = map_bytes(xyz, cell, tile, anchor)
    limit = max_bytes
    if limit is None:
        avail = available_bytes()
        limit = None if avail is None else int(0.8 * avail)
    info = {"bytes": need, "tiles": tiles, "limit_bytes": limit}
    if limit is None or need <= limit:
        return info
    fit = nice_cell(cell * math.sqrt(need / limit) * 1.0001)
    while True:
        fit_anchor = grid_anchor(xyz, fit, tile)
        if map_bytes(xyz, fit, tile, fit_anchor)[0] <= limit:
            break
        fit = nice_cell(fit * 1.01)
    gib = 1 << 30
    msg = (
        f"the map at a cell of {cell:g} m needs about {need / gib:.2f} GiB ({tiles} tiles of "
        f"{tile}² cells), more than the {limit / gib:.2f} GiB allowed; --cell {fit:g} fits "
        "(or --max-memory GIB)"
    )
    raise MapMemoryError(msg)


def map_point_cloud(
    fields: dict[str, np.ndarray],
    config: MapConfig | None = None,
    *,
    source: str | Path = "cloud",
    use_times: bool = True,
    max_bytes: int | None = None,
) -> MapLayers:
    """The survey map of a cloud {x, y, z, …} (world frame, metres); see the module text.

    max_bytes : the memory the map may take (`check_memory`; None: 80 % of what is available).
    """
    from workbench.io.cloud_readers import check_points, point_times

    cfg = config or MapConfig()
    xyz = check_points(fields, source)
    finite = np.isfinite(xyz).all(axis=1)
    timed = point_times(fields) if use_times else None
    t: np.ndarray | float = 0.0
    if timed is not None:
        t = np.where(np.isfinite(timed[1]), timed[1], np.nanmin(timed[1]))
        t = t[finite]
    points = xyz[finite]
    try:
        anchor = grid_anchor(points, cfg.grid.cell, cfg.grid.tile)
        estimate = check_memory(points, cfg, anchor, max_bytes)
    except InputError as err:
        msg = f"{source}: {err}"
        raise type(err)(msg) from err
    layers = map_from_cloud(points, t, cfg, anchor=anchor)
    layers.meta.update({"grid_anchor": list(anchor), "memory_estimate_bytes": estimate["bytes"]})
    layers.meta.update(
        {
            "input": str(source),
            "survey": True,
            "points_in": int(xyz.shape[0]),
            "points_not_finite": int((~finite).sum()),
        }
    )
    if timed is None:
        layers.meta["memory"] = "one observation per cell, no forgetting (the points have no times)"
        return layers
    return _forget(layers, np.asarray(t), cfg, timed[0])


def _forget(layers: MapLayers, t: np.ndarray, cfg: MapConfig, field: str) -> MapLayers:
    """Eq. (13)'s forgetting on the data clock of the points, in every region of the map; the
    obstacles segmented again (ids running on across the regions, as `analyse` numbers them)."""
    period = cfg.terrain.forget_period
    t0, t1 = float(t.min()), float(t.max())
    info: dict[str, Any] = {"time_field": field, "t0": t0, "t1": t1, "forget_period": period}
    if not math.isfinite(period) or period <= 0:
        layers.meta["memory"] = {**info, "forgetting": "off"}
        return layers
    end_steps = math.floor((t1 - t0) / period)
    parts: list[MapLayers] = []
    before = after = first_id = 0
    for region in layers.all_regions():
        mem = region.layers["memory"]
        last = region.layers.get("last_hit")
        before += int((mem >= 1).sum())
        if last is not None:
            with np.errstate(invalid="ignore"):
                at = np.floor((np.where(np.isfinite(last), last, t1) - t0) / period)
            mem = forget(mem, np.clip(end_steps - at, 0, None).astype(np.int64))
        new_layers = {**region.layers, "memory": mem}
        after += int((mem >= cfg.obstacles.min_memory).sum())
        obstacles = segment_obstacles(
            new_layers["memory"],
            new_layers["height"],
            origin=region.origin,
            cell=region.cell,
            hits=new_layers.get("hits"),
            gradient=new_layers.get("gradient"),
            min_memory=cfg.obstacles.min_memory,
            min_cells=cfg.obstacles.min_cells,
            connectivity=cfg.obstacles.connectivity,
        )
        for ob in obstacles:
            ob["id"] += first_id
        first_id += len(obstacles)
        parts.append(
            MapLayers(
                origin=region.origin,
                cell=region.cell,
                quantum=region.quantum,
                layers=new_layers,
                obstacles=obstacles,
                meta=dict(region.meta),
            )
        )
    main = parts[0]
    main.regions = parts[1:]
    main.meta["memory"] = {
        **info,
        "forgetting": "each cell's observation dated by its last point; -1 per forget_period "
        "until the last point; window: the whole map (a cloud has no robot position)",
        "obstacle_cells_before": before,
        "obstacle_cells_after": after,
    }
    return main
