"""The map pipeline: source → filter chain → geometry (per-beam deskew, eq. 1–6) → height map
(eq. 7) → terrain (eq. 12) → obstacle memory (eq. 13), live or offline, with one result.

The wiring of the maps: scans in, layers out; the maths lives in the other modules of
`workbench.maps` (one per equation). It opens no sources and reads no robot files: the composition
root `workbench.app.root` adds those (`build_map("npz://…")`, a `RobotConfig` as the mount).

Update rule. Scans are grouped into *ticks* of `terrain.update_period` seconds of data time
(0.04 s: the paper's 40 ms cycle; 0 = every scan), counted from the first scan. A tick is mapped
once all of its scans have left the filter chain and the next scan's pose is known (for the
deskew of its last beams): its points enter the height map, the data clock advances (forgetting
every 10 s around the robot), and every cell the tick touched is *observed* once — g of eq. (12)
at that cell on the current map, +increment or 0 by eq. (13). Because this depends only on the
scan times and never on how the scans were chunked into blocks, a live run (one scan per push)
and an offline run (the whole log at once) build identical maps.
"""

from __future__ import annotations

import itertools
import logging
import math
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from workbench.errors import InputError
from workbench.geometry import Mount
from workbench.maps.analysis import analyse
from workbench.maps.config import MapConfig
from workbench.maps.deskew import deskewed_points
from workbench.maps.gradient import gradient_at, is_obstacle
from workbench.maps.heightmap import HeightMap
from workbench.maps.layers import MapLayers
from workbench.maps.memory import ObstacleMemory
from workbench.maps.smoothing import patch_size
from workbench.scan import ScanBlock

if TYPE_CHECKING:
    from typing import Protocol

    class _HasMount(Protocol):
        """A robot description whose `mount.to_mount()` gives the Mount (`RobotConfig`)."""

        @property
        def mount(self) -> Any: ...


__all__ = ["DROP_COUNTS", "MapPipeline", "UpdateInfo", "as_mount", "build_map", "map_from_cloud"]

log = logging.getLogger(__name__)

#: scans per geometry batch (bounds the (n, beams, 4, 4) pose matrices)
_GEOMETRY_CHUNK = 256


def as_mount(mount: Mount | _HasMount | None) -> Mount:
    """A Mount from a Mount, a robot description (``mount.to_mount()``) or None (MORCS-1)."""
    if mount is None:
        return Mount()
    if isinstance(mount, Mount):
        return mount
    to_mount = getattr(getattr(mount, "mount", None), "to_mount", None)
    if not callable(to_mount):
        raise TypeError(f"mount must be a Mount, a RobotConfig or None, not {type(mount).__name__}")
    return to_mount()


def _height_map(
    cfg: MapConfig, *, store_surface: bool = True, anchor: tuple[float, float] = (0.0, 0.0)
) -> HeightMap:
    g = cfg.grid
    return HeightMap(
        anchor=anchor,
        cell=g.cell,
        quantum=g.quantum,
        aggregate=g.aggregate,
        revisit_gap=g.revisit_gap if g.revisit_gap > 0 else math.inf,
        tile=g.tile,
        min_hits=cfg.terrain.min_hits,
        store_surface=store_surface,
    )


def _kernels_enabled() -> bool:
    from workbench.maps._switch import kernels_enabled

    return kernels_enabled()


def _analyse(
    hm: HeightMap, cfg: MapConfig, memory: ObstacleMemory | None, bounds=None
) -> MapLayers:
    return analyse(
        hm,
        bounds,
        mode=cfg.mode,
        threshold=cfg.terrain.threshold,
        radius=cfg.smoothing.radius,
        k=cfg.smoothing.k,
        min_weight=cfg.smoothing.min_weight,
        memory=memory,
        increment=cfg.terrain.increment,
        cap=cfg.terrain.cap,
        min_memory=cfg.obstacles.min_memory,
        min_cells=cfg.obstacles.min_cells,
        connectivity=cfg.obstacles.connectivity,
    )


# -- the pipeline ------------------------------------------------------------------------------


@dataclass
class UpdateInfo:
    """What one `MapPipeline.push` did.

    scans_in : scans received; scans_mapped : scans that entered the map (the filter chain and
    the deskew may hold the newest ones back); ticks : map updates run; points : points added;
    cells_observed : cell observations (eq. 13); obstacle_cells : of those, obstacles;
    t_data : data time of the newest mapped scan (s; NaN if none yet); held : scans waiting.
    dropped_range : readings the filters kept but beyond `grid.range_max` (the sensor's range);
    dropped_window : points farther than `grid.window` from the robot; dropped_reach : points
    beyond the grid's reach (±2²⁰ tiles, ±2,000 km at 3 cm: a broken pose). Dropped readings
    are counted, never mapped, and never stop the map.
    """

    scans_in: int = 0
    scans_mapped: int = 0
    ticks: int = 0
    points: int = 0
    cells_observed: int = 0
    obstacle_cells: int = 0
    t_data: float = math.nan
    held: int = 0
    dropped_range: int = 0
    dropped_window: int = 0
    dropped_reach: int = 0


#: the UpdateInfo counters of dropped readings
DROP_COUNTS = ("dropped_range", "dropped_window", "dropped_reach")


class _PassThrough:
    """The `none` chain without the filter package: keep = finite range (AND the block's keep)."""

    def push(self, block: ScanBlock) -> ScanBlock | None:
        keep = np.isfinite(block.ranges)
        if block.keep is not None:
            keep &= block.keep
        return block.replace(keep=keep)

    def flush(self) -> ScanBlock | None:
        return None

    def describe(self) -> list[dict[str, Any]]:
        return [{"method": "none"}]


def _chain(filters: Any, mount: Mount):
    """A filter chain from a name, a list of {"method": ..., params} tables, or a chain object;
    None is the default chain of `workbench map` (`workbench.filters.chainfiles.default_motion_chain`)."""
    if filters is None:
        from workbench.filters.chainfiles import default_motion_chain

        filters = default_motion_chain()
    if hasattr(filters, "push") and hasattr(filters, "flush"):
        return filters
    if isinstance(filters, str):
        filters = [{"method": filters}]
    elif isinstance(filters, Mapping):
        filters = [filters]
    filters = [dict(f) for f in filters]
    try:
        from workbench.filters import build_chain
    except ImportError:  # the filter package is optional for the pass-through
        if all(f.get("method") == "none" and len(f) == 1 for f in filters):
            return _PassThrough()
        raise
    return build_chain(filters, mount=mount)


class MapPipeline:
    """A live map: push ScanBlocks as they arrive, read the map at any time, finish at the end.

    Parameters
    ----------
    mount : Mount, a robot description whose ``mount.to_mount()`` gives one (a
        `drivers.robot_config.RobotConfig`), or None (the paper's MORCS-1 defaults).
    config : MapConfig (default: the defaults of `configs/maps/default.toml`).
    filters : a filter name (``"daf"``), a chain ``[{"method": "daf", ...}, ...]`` as for
        `workbench.filters.build_chain`, a chain object with push/flush, or None: the default
        chain of `workbench map` and `drive` (`workbench.filters.chainfiles.default_motion_chain`, the DAF
        in motion); ``"none"`` maps every reading.
    kernels : None (default) or True: the compiled path (`workbench.maps.compiled` on
        `maps._kernels`), the map engine, unless ``WORKBENCH_MAPS_KERNELS=0``; False: the numpy
        oracle the kernels are tested against (slower; the same obstacle cells and memory,
        heights within 1e-12 m). Both apply every option (`grid.window`, `grid.range_max` …).

    The pipeline honours the chain's delay (the DAF holds one scan) and adds none of its own
    when the chain already holds a scan; with ``none`` it holds one scan to deskew the newest
    scan's last beams against the next pose. `finish()` flushes everything.
    """

    def __init__(
        self,
        mount: Mount | _HasMount | None = None,
        config: MapConfig | None = None,
        filters: Any = None,
        *,
        kernels: bool | None = None,
    ) -> None:
        self.mount = as_mount(mount)
        self.config = config or MapConfig()
        self.chain = _chain(filters, self.mount)
        if kernels is None:
            kernels = _kernels_enabled()
        self.kernels = bool(kernels)
        self.height_map = _height_map(self.config, store_surface=not self.kernels)
        t = self.config.terrain
        self.memory = ObstacleMemory(
            increment=t.increment,
            cap=t.cap,
            forget_period=t.forget_period,
            forget_window=t.forget_window,
            tile=self.config.grid.tile,
        )
        # raw kinematics (t, pan, tilt, pose, tick) of scans [self._k0, self._n_in)
        self._k0 = 0
        self._n_in = 0
        self._kt = np.empty(0)
        self._kpan = np.empty(0)
        self._ktilt = np.empty(0)
        self._kpose = np.empty((0, 6))
        self._ktick = np.empty(0, np.int64)
        self._t_first: float | None = None
        # filtered scans [self._f0, self._f0 + len) waiting for the map
        self._f0 = 0
        self._filtered: list[ScanBlock] = []
        self._angles: np.ndarray | None = None
        self._beam_time: np.ndarray | None = None
        self.finished = False
        self.stats = UpdateInfo()
        self._range_max = self.config.grid.range_max or math.inf
        self._window = self.config.grid.window or math.inf
        p = patch_size(self.config.smoothing.radius)
        off = np.arange(p) - p // 2
        self._dm = np.repeat(off, p)
        self._dn = np.tile(off, p)
        self._patch = p
        self._t_last = -math.inf
        self._mapper = None
        if self.kernels:
            from workbench.maps.compiled import TickMapper

            self._mapper = TickMapper(self.height_map, self.memory, self.config, self.mount)

    # -- input -------------------------------------------------------------------------------
    def push(self, block: ScanBlock) -> UpdateInfo:
        """Feed one block (any number of scans) and map every tick that is now complete."""
        if self.finished:
            msg = "MapPipeline.push: the pipeline is finished"
            raise RuntimeError(msg)
        if not isinstance(block, ScanBlock):
            msg = f"MapPipeline.push: expected a ScanBlock, got {type(block).__name__}"
            raise TypeError(msg)
        info = UpdateInfo(scans_in=block.n_scans)
        if block.n_scans == 0:
            return info
        self._check(block)
        mapper = self._mapper
        if mapper is not None:
            mapper.record(block)
            # the `none` chain only masks what the ring buffer masks anyway (NaN, keep)
            out = block if type(self.chain) is _PassThrough else self.chain.push(block)
            if out is not None and out.n_scans:
                mapper.store(out)
            self._map_compiled(info, final=False)
            return info
        self._record(block)
        out = self.chain.push(block)
        if out is not None and out.n_scans:
            self._filtered.append(out)
        self._map(info, final=False)
        return info

    def finish(self) -> MapLayers:
        """Flush the chain, map what is left and return every layer with the obstacle list."""
        if not self.finished:
            out = self.chain.flush()
            if self._mapper is not None:
                if out is not None and out.n_scans:
                    self._mapper.store(out)
                self._map_compiled(UpdateInfo(), final=True)
            else:
                if out is not None and out.n_scans:
                    self._filtered.append(out)
                self._map(UpdateInfo(), final=True)
            self.finished = True
        return self.layers()

    def layers(self, bounds: tuple[int, int, int, int] | None = None) -> MapLayers:
        """The map as it stands (all hit cells, or the cells `bounds` = (m0, m1, n0, n1))."""
        layers = _analyse(self.height_map, self.config, self.memory, bounds)
        layers.meta.update(
            {
                "mode": self.config.mode,
                "config": self.config.to_dict(),
                "filters": self._describe_chain(),
                "scans": self.stats.scans_mapped,
                "points": self.stats.points,
                "ticks": self.stats.ticks,
                "dropped": {name: getattr(self.stats, name) for name in DROP_COUNTS},
            }
        )
        return layers

    def window(self, x: float, y: float, half_cells: int = 150) -> MapLayers:
        """The robot-centred view: (2·half_cells)² cells around world (x, y) (default 300²)."""
        m, n = self.height_map.cell_of(x, y)
        h = int(half_cells)
        return self.layers((int(m) - h, int(m) + h, int(n) - h, int(n) + h))

    def _describe_chain(self) -> list[dict[str, Any]]:
        describe = getattr(self.chain, "describe", None)
        if describe is None:
            return [{"method": type(self.chain).__name__}]
        try:
            return describe()
        except Exception:  # a foreign chain's metadata must not break the map
            return [{"method": type(self.chain).__name__}]

    # -- bookkeeping ---------------------------------------------------------------------------
    def _check(self, block: ScanBlock) -> None:
        """The stream's first beam layout and time order (one check per push)."""
        if self._angles is None:
            self._angles = block.angles
            self._beam_time = block.beam_time
            self._t_first = float(block.t[0])
        elif block.angles is not self._angles and (
            block.n_beams != self._angles.size or not np.array_equal(block.angles, self._angles)
        ):
            msg = (
                f"MapPipeline.push: block with {block.n_beams} beams and a different beam layout "
                f"than the stream's first ({self._angles.size} beams)"
            )
            raise InputError(msg)
        t0 = float(block.t[0])
        if t0 <= self._t_last:
            msg = (
                f"MapPipeline.push: scan time {t0!r} s is not after the previous "
                f"scan's {self._t_last!r} s"
            )
            raise InputError(msg)
        self._t_last = float(block.t[-1])

    def _map_compiled(self, info: UpdateInfo, *, final: bool) -> None:
        mapper = self._mapper
        far = mapper.dropped_range
        if far:
            mapper.dropped_range = 0
            info.dropped_range += far
            self.stats.dropped_range += far
        # beyond, outside: points beyond the grid's reach and outside the window, dropped by
        # the kernel
        scans, (points, ticks, observed, obstacles, beyond, outside) = mapper.map(final=final)
        if scans:
            self.height_map.n_points += points
            for target in (info, self.stats):
                target.dropped_reach += beyond
                target.dropped_window += outside
                target.scans_mapped += scans
                target.ticks += ticks
                target.points += points
                target.cells_observed += observed
                target.obstacle_cells += obstacles
                if ticks:
                    target.t_data = float(mapper.clock[2])
        info.held = mapper.held

    # -- the numpy oracle (kernels=False): the definition the compiled path is held to --------
    def _record(self, block: ScanBlock) -> None:
        period = self.config.terrain.update_period
        if period > 0:
            ticks = np.floor((block.t - self._t_first) / period).astype(np.int64)
        else:
            ticks = np.arange(self._n_in, self._n_in + block.n_scans, dtype=np.int64)
        self._kt = np.concatenate([self._kt, block.t])
        self._kpan = np.concatenate([self._kpan, block.pan])
        self._ktilt = np.concatenate([self._ktilt, block.tilt])
        self._kpose = np.concatenate([self._kpose, block.poses()])
        self._ktick = np.concatenate([self._ktick, ticks])
        self._n_in += block.n_scans

    def _trim(self) -> None:
        keep_from = max(self._f0 - 1, self._k0)  # the previous scan, for end extrapolation
        cut = keep_from - self._k0
        if cut > 64:
            self._kt, self._kpan, self._ktilt = self._kt[cut:], self._kpan[cut:], self._ktilt[cut:]
            self._kpose, self._ktick = self._kpose[cut:], self._ktick[cut:]
            self._k0 = keep_from

    def _map(self, info: UpdateInfo, *, final: bool) -> None:
        n_filtered = sum(b.n_scans for b in self._filtered)
        if n_filtered == 0:
            info.held = self._n_in - self._f0
            return
        f0, f1 = self._f0, self._f0 + n_filtered
        ticks = self._ktick[f0 - self._k0 : f1 - self._k0]
        if final:
            stop = f1
        else:
            last_tick = self._ktick[self._n_in - 1 - self._k0]
            # scans whose tick is over (a later scan exists) and fully filtered
            stop = f0 + int(np.searchsorted(ticks, last_tick, side="left"))
            if stop == f1 and f1 < self._n_in and self._ktick[f1 - self._k0] == ticks[-1]:
                stop = f0 + int(np.searchsorted(ticks, ticks[-1], side="left"))
        if stop > f0:
            blocks = self._filtered
            joined = blocks[0] if len(blocks) == 1 else ScanBlock.concat(blocks)
            head_n = stop - f0
            self._map_scans(joined, head_n, info, final=final and stop == f1)
            self._filtered = [joined.scans(slice(head_n, None))] if head_n < joined.n_scans else []
            self._f0 = stop
        info.held = self._n_in - self._f0
        self._trim()

    def _map_scans(self, block: ScanBlock, count: int, info: UpdateInfo, *, final: bool) -> None:
        """Map the first `count` scans of `block` (absolute indices from self._f0): whole ticks,
        about _GEOMETRY_CHUNK scans at a time."""
        k = self._f0 - self._k0
        ticks = self._ktick[k : k + count]
        dropped = [getattr(self.stats, name) for name in DROP_COUNTS]
        cuts = np.flatnonzero(np.diff(ticks)) + 1
        tick_starts = np.concatenate(([0], cuts))
        tick_ends = np.concatenate((cuts, [count]))
        first = 0
        while first < len(tick_starts):
            last = first + 1
            while (
                last < len(tick_starts) and tick_ends[last] - tick_starts[first] <= _GEOMETRY_CHUNK
            ):
                last += 1
            a, b = int(tick_starts[first]), int(tick_ends[last - 1])
            pts, times, rows = self._geometry(block, a, b, final=final and b == count)
            self._update(pts, times, rows, a, tick_ends[first:last], info)
            first = last
        for name, before in zip(DROP_COUNTS, dropped, strict=True):
            setattr(info, name, getattr(info, name) + getattr(self.stats, name) - before)
        info.scans_mapped += count
        self.stats.scans_mapped += count

    def _geometry(
        self, block: ScanBlock, a: int, b: int, *, final: bool
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The mapped readings of scans [a, b) of `block`: world points (k, 3), beam times (k,)
        and scan rows (k,) counted from a, in scan order; in pieces of _GEOMETRY_CHUNK scans
        (a long tick must not build huge per-beam pose matrices)."""
        parts = []
        for s in range(a, b, _GEOMETRY_CHUNK):
            e = min(s + _GEOMETRY_CHUNK, b)
            parts.append(self._geometry_piece(block, s, e, final=final and e == b, base=a))
        if len(parts) == 1:
            return parts[0]
        return tuple(np.concatenate(arrays) for arrays in zip(*parts, strict=True))  # type: ignore[return-value]

    def _geometry_piece(
        self, block: ScanBlock, a: int, b: int, *, final: bool, base: int
    ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        ka = self._f0 + a - self._k0  # index of scan a in the kinematics buffer
        kb = self._f0 + b - self._k0
        nxt = kb if kb < self._kt.size and not final else None
        prv = ka - 1 if ka >= 1 else None
        ranges = block.ranges[a:b]
        valid = np.isfinite(ranges)
        if block.keep is not None:
            valid &= block.keep[a:b]
        if self._range_max < math.inf:
            with np.errstate(invalid="ignore"):
                far = valid & ~(ranges <= self._range_max)
            self.stats.dropped_range += int(far.sum())
            valid &= ~far
        rows, beams = np.nonzero(valid)
        xyz = deskewed_points(
            ranges,
            block.angles,
            self._beam_time,
            self._kt[ka:kb],
            self._kpan[ka:kb],
            self._ktilt[ka:kb],
            self._kpose[ka:kb],
            t_next=None if nxt is None else float(self._kt[nxt]),
            pan_next=None if nxt is None else float(self._kpan[nxt]),
            tilt_next=None if nxt is None else float(self._ktilt[nxt]),
            pose_next=None if nxt is None else self._kpose[nxt],
            t_prev=None if prv is None else float(self._kt[prv]),
            pan_prev=None if prv is None else float(self._kpan[prv]),
            tilt_prev=None if prv is None else float(self._ktilt[prv]),
            pose_prev=None if prv is None else self._kpose[prv],
            mount=self.mount,
            select=(rows, beams),
        )
        offset = self._beam_time if self._beam_time is not None else np.zeros(block.n_beams)
        times = self._kt[ka + rows] + offset[beams]
        if self._window < math.inf:
            robot = self._kpose[ka + rows, :2]
            out = np.hypot(xyz[:, 0] - robot[:, 0], xyz[:, 1] - robot[:, 1]) > self._window
            self.stats.dropped_window += int(out.sum())
            xyz, times, rows = xyz[~out], times[~out], rows[~out]
        beyond = ~self.height_map.in_reach(xyz[:, 0], xyz[:, 1])
        if beyond.any():
            self.stats.dropped_reach += int(beyond.sum())
            xyz, times, rows = xyz[~beyond], times[~beyond], rows[~beyond]
        return xyz, times, rows + (a - base)

    def _update(
        self,
        pts: np.ndarray,
        times: np.ndarray,
        rows: np.ndarray,
        a: int,
        tick_ends: np.ndarray,
        info: UpdateInfo,
    ) -> None:
        """Map updates for the ticks of scans a … ending at `tick_ends` (`rows` counted from a).

        Equal to running the ticks one by one: the height map returns each touched cell's
        height after every tick, g is taken on those, and the memory is updated in closed form;
        the batch is split where the data clock makes the memory forget."""
        mem = self.memory
        last_scan = self._f0 + np.asarray(tick_ends) - 1 - self._k0  # kinematics index per tick
        t_tick = self._kt[last_scan]
        cells_m, cells_n = self.height_map.cell_of(
            self._kpose[last_scan, 0], self._kpose[last_scan, 1]
        )
        if mem.t0 is None:
            mem.advance(float(t_tick[0]), (int(cells_m[0]), int(cells_n[0])))
        if math.isfinite(mem.forget_period):
            due = np.floor((t_tick - mem.t0) / mem.forget_period).astype(np.int64)
            events = np.flatnonzero(due > np.concatenate(([mem.forgettings], due[:-1])))
        else:
            events = np.empty(0, np.int64)
        bounds = [0, *events.tolist(), len(tick_ends)]
        row_end = np.asarray(tick_ends) - a
        row_start = np.concatenate(([0], row_end[:-1]))
        # the points of each tick: rows are in scan order
        tick_of_point = np.searchsorted(row_end, rows, side="right")
        point_bounds = np.searchsorted(rows, [*row_start[bounds[:-1]].tolist(), row_end[-1]])
        for (lo, hi), p0, p1 in zip(
            itertools.pairwise(bounds), point_bounds[:-1], point_bounds[1:], strict=True
        ):
            if lo in events:
                mem.advance(float(t_tick[lo]), (int(cells_m[lo]), int(cells_n[lo])))
            if hi > lo:
                self._update_ticks(
                    pts[p0:p1], times[p0:p1], tick_of_point[p0:p1], hi - lo, t_tick[hi - 1], info
                )

    def _update_ticks(
        self,
        pts: np.ndarray,
        times: np.ndarray,
        ticks: np.ndarray,
        n_ticks: int,
        t_last: float,
        info: UpdateInfo,
    ) -> None:
        cfg = self.config
        hm = self.height_map
        hist = hm.add_points_ticked(pts, times, ticks)
        # a (cell, tick) is an observation once the cell holds min_hits points
        observed = np.isfinite(hist.group_height)
        n_obs = int(observed.sum())
        n_obst = 0
        if n_obs:
            # neighbours once per touched cell; heights only for the observed (cell, tick)s
            nb = hm.grid.neighbour_index(hist.cells, self._dm, self._dn)
            patches = hist.replay(
                hm.grid.data[hm.surface_field], nb, per_cell=True, select=observed
            )
            keys = hist.cells[hist.group_cell[observed]]
            g = gradient_at(
                patches.reshape(n_obs, self._patch, self._patch),
                mode=cfg.mode,
                quantum=hm.quantum,
                radius=cfg.smoothing.radius,
                k=cfg.smoothing.k,
                min_weight=cfg.smoothing.min_weight,
            )
            obst = is_obstacle(g, cfg.terrain.threshold, mode=cfg.mode, quantum=hm.quantum)
            self.memory.observe_keys(keys, obst)  # sorted by cell, then tick: in order
            n_obst = int(obst.sum())
        for target in (info, self.stats):
            target.ticks += n_ticks
            target.points += int(pts.shape[0])
            target.cells_observed += n_obs
            target.obstacle_cells += n_obst
            target.t_data = float(t_last)


# -- one-call forms -----------------------------------------------------------------------------


def build_map(
    source: ScanBlock | Iterable[ScanBlock],
    *,
    mount: Mount | _HasMount | None = None,
    filters: Any = None,
    config: MapConfig | None = None,
    progress: Callable[[ScanBlock, UpdateInfo], None] | None = None,
) -> MapLayers:
    """The map of a ScanBlock or an iterable of ScanBlocks: the same result as pushing the scans
    one by one. A URL (``npz://``, ``sim://``, ``replay://``, ``lms://`` …) is opened by the
    composition root's `workbench.app.root.build_map`, which then calls this.

    `filters` defaults to the chain `workbench map` uses (see `MapPipeline`), so the same log
    gives the same map here and on the command line. `progress(block, info)` is called after
    every pushed block.
    """
    if isinstance(source, str | Path):
        raise TypeError(
            f"workbench.maps.build_map maps ScanBlocks, not the URL {str(source)!r}: "
            "use workbench.app.root.build_map, which opens sources"
        )
    pipe = MapPipeline(mount, config, filters)
    blocks = [source] if isinstance(source, ScanBlock) else source
    for block in blocks:
        info = pipe.push(block)
        if progress is not None:
            progress(block, info)
    return pipe.finish()


def map_from_cloud(
    xyz: np.ndarray,
    t: np.ndarray | float = 0.0,
    config: MapConfig | None = None,
    *,
    bounds: tuple[int, int, int, int] | None = None,
    anchor: tuple[float, float] = (0.0, 0.0),
) -> MapLayers:
    """The survey path: one map from a full world cloud.

    Every hit cell is observed once (memory = increment where g > threshold, 0 elsewhere,
    −1 unknown); heights aggregate as configured.

    Parameters
    ----------
    xyz : (n, 3) float64 — metres, world frame; NaN rows skipped.
    t : (n,) float64 or scalar — seconds (for last_hit and 'last').
    anchor : (2,) float — world x, y (m) of the corner of cell (0, 0): put it near the data
        (the grid reaches ±2²⁰ tiles around it; UTM coordinates are beyond that from (0, 0)).
    """
    cfg = config or MapConfig()
    hm = _height_map(cfg, anchor=anchor)
    hm.add_points(xyz, t)
    layers = _analyse(hm, cfg, None, bounds)
    layers.meta.update({"mode": cfg.mode, "config": cfg.to_dict(), "points": hm.n_points})
    return layers
