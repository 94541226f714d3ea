"""The compiled path of the map pipeline — *the* map engine behind `MapPipeline`: scans in,
map updates out, without per-push machinery.

`TickMapper` keeps the scans it has not mapped yet in preallocated ring buffers (kinematics
rows of `_kernels.deskew.KIN_FIELDS`, filtered ranges with NaN where a reading is not mapped),
takes one decision per push (which ticks are now complete) and maps them with one call of
`_kernels.deskew.deskew_points` and `_kernels.ticks.map_scans` per run of finished ticks (live:
one per tick). The update rule is `workbench.maps.pipeline`'s (ticks of data time, each mapped
once its scans are filtered and the next scan's pose is known), so the map does not depend on
how the stream was cut into blocks. The numpy oracle it is tested against is
`MapPipeline(kernels=False)`. Not a way in: build maps with `workbench.maps.MapPipeline`.
Pure numpy + numba.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from workbench.errors import InputError
from workbench.geometry import Mount, corrected_roll
from workbench.maps._kernels import deskew as _deskew
from workbench.maps._kernels import live as _live
from workbench.maps._kernels import ticks as _ticks
from workbench.maps.heightmap import HeightMap
from workbench.maps.memory import ObstacleMemory
from workbench.maps.smoothing import gaussian_kernel
from workbench.scan import ScanBlock

__all__ = ["TickMapper"]

#: pushes of up to this many scans take the live kernels (`_kernels.live`), larger ones numpy
LIVE_SCANS = 4

#: scans per kernel call when many ticks are ready at once: bounds the scratch buffers (fresh
#: pages cost more than the calls they save)
CHUNK_SCANS = 32


class TickMapper:
    """Ring buffers and the kernel calls behind `MapPipeline` (the compiled path).

    Parameters
    ----------
    height_map : HeightMap — built with ``store_surface=False`` (the kernel derives the surface).
    memory : ObstacleMemory — same tile size as the height map.
    config : MapConfig. mount : Mount.

    Scans are counted from the start of the stream: `n_in` recorded, `n_filtered` out of the
    filter chain, `n_mapped` in the map; buffer row i holds scan `k0 + i`.
    """

    def __init__(self, height_map: HeightMap, memory: ObstacleMemory, config: Any, mount: Mount):
        if memory.grid.tile != height_map.grid.tile:
            msg = "TickMapper: the memory's tile size must be the height map's"
            raise InputError(msg)
        self.height_map = height_map
        self.memory = memory
        self.config = config
        grid, terrain, smoothing = config.grid, config.terrain, config.smoothing
        self.period = float(terrain.update_period)
        weights = gaussian_kernel(smoothing.radius, smoothing.k)
        ax, ay = height_map.anchor
        self.params = _ticks.params_of(
            ax=ax, ay=ay, cell=height_map.cell, quantum=height_map.quantum,
            gap=height_map.revisit_gap, threshold=terrain.threshold,
            least=smoothing.min_weight * weights.ravel().sum(),
            forget_period=memory.forget_period, window=grid.window or math.inf,
            bits=height_map.grid.bits, aggregate=_ticks.AGGREGATES[height_map.aggregate],
            min_hits=height_map.min_hits, mode=1 if config.mode == "paper" else 0,
            increment=memory.increment, cap=memory.cap, radius=smoothing.radius,
            forget_window=memory.forget_window, weights=weights.ravel(),
        )  # fmt: skip
        self.deskew_params = _deskew.DeskewParams(
            False, float(mount.d0), float(mount.d1), float(mount.d2)
        )
        self.range_max = grid.range_max or math.inf
        self.dropped_range = 0  # readings with an echo beyond range_max (the chain kept them)
        # the stream: counts, beam layout, ring buffers
        self.k0 = self.n_in = self.n_filtered = self.n_mapped = 0
        self.t_first: float | None = None
        self.angles: np.ndarray | None = None
        self.kin = np.empty((0, len(_deskew.KIN_FIELDS)))
        self.ranges = np.empty((0, 0))
        self.clock = np.array([math.nan, 0.0, math.nan])
        # points, ticks, cells observed, obstacle observations, points beyond the grid's reach,
        # points outside the window (`_ticks.Scratch.counts`)
        self.counts = np.zeros(6, np.int64)
        self._missing = np.empty(64, np.int64)
        self._pts = np.empty((0, 4))
        self._touched = np.empty((0, 3), np.int64)
        self._row_ptr = np.empty(0, np.int64)
        self._mark = np.zeros(0, np.uint8)
        self._pools: tuple[Any, ...] | None = None  # `_records`
        self._work: Any = None
        # the compiled functions behind the two kernels for this mapper's argument types
        # (`_compiled_for`), bound at the first call
        self._deskew_fn: Any = None
        self._map_fn: Any = None

    # -- input ---------------------------------------------------------------------------------
    def start(self, block: ScanBlock) -> None:
        """Take the beam layout of the stream's first block."""
        self.angles = block.angles
        self.t_first = float(block.t[0])
        beams = block.n_beams
        self.cos_l = np.cos(block.angles)
        self.sin_l = np.sin(block.angles)
        bt = block.beam_time
        self.deskew = bt is not None and bool(np.any(bt))
        self.beam_time = np.zeros(beams) if bt is None else np.ascontiguousarray(bt, np.float64)
        self.order = np.argsort(self.beam_time, kind="stable").astype(np.int64)
        self.deskew_params = self.deskew_params._replace(deskew=self.deskew)
        self.kin = np.empty((_ROWS, len(_deskew.KIN_FIELDS)))
        self.ranges = np.empty((_ROWS, beams))

    def _room(self, n: int) -> None:
        """Make room for n more rows: drop rows no longer needed (all but the previous scan of
        the first unmapped one), then grow if that is not enough."""
        if self.n_in + n - self.k0 <= self.kin.shape[0]:
            return
        keep_from = max(self.n_mapped - 1, self.k0)
        cut = keep_from - self.k0
        live = self.n_in - keep_from
        if cut > 0:
            self.kin[:live] = self.kin[cut : cut + live]
            self.ranges[:live] = self.ranges[cut : cut + live]
            self.k0 = keep_from
        need = live + n
        if need > self.kin.shape[0]:
            cap = max(need, 2 * self.kin.shape[0])
            kin = np.empty((cap, self.kin.shape[1]))
            kin[:live] = self.kin[:live]
            ranges = np.empty((cap, self.ranges.shape[1]))
            ranges[:live] = self.ranges[:live]
            self.kin, self.ranges = kin, ranges

    def _shrink(self) -> None:
        """Give back the rows a large block needed once it is mapped."""
        keep_from = max(self.n_mapped - 1, self.k0)
        live = self.n_in - keep_from
        cap = max(_ROWS, 2 * live)
        cut = keep_from - self.k0
        self.kin = _grown(self.kin[cut : cut + live], cap)
        self.ranges = _grown(self.ranges[cut : cut + live], cap)
        self.k0 = keep_from
        if self._pts.shape[0] > CHUNK_SCANS * self.ranges.shape[1]:
            self._pts = np.empty((0, 4))
            self._touched = np.empty((0, 3), np.int64)
            self._work = None

    def record(self, block: ScanBlock) -> None:
        """The kinematics of the scans of `block` (checked by the caller: layout, time order)."""
        n = block.n_scans
        if self.angles is None:
            self.start(block)
        if self.n_in + n - self.k0 > self.kin.shape[0]:
            self._room(n)
        if n > LIVE_SCANS:
            self._record_reference(block)
            return
        pose = block.pose
        tilted = _live.record_scans(
            self.kin, self.n_in - self.k0, block.t, block.pan, block.tilt,
            _NO_POSE if pose is None else pose, self.t_first, self.period, self.n_in,
        )  # fmt: skip
        if tilted:  # eq. (6) refuses a non-physical inclinometer pair
            corrected_roll(pose[:, 4], pose[:, 5])
        self.n_in += n

    def _record_reference(self, block: ScanBlock) -> None:
        """`record` in numpy (the oracle `_kernels.live.record_scans` is held to)."""
        n = block.n_scans
        i = self.n_in - self.k0
        pose = block.pose
        rows = self.kin[i : i + n]
        rows[:, 0] = block.t
        rows[:, 1] = block.pan
        rows[:, 2] = block.tilt
        if pose is None:
            rows[:, 3:9] = 0.0
        else:
            rows[:, 3:9] = pose
            if pose[:, 4:].any():  # eq. (6) refuses a non-physical inclinometer pair
                corrected_roll(pose[:, 4], pose[:, 5])
        if self.period > 0:
            rows[:, 9] = np.floor((block.t - self.t_first) / self.period)
        else:
            rows[:, 9] = np.arange(self.n_in, self.n_in + n)
        self.n_in += n

    def store(self, out: ScanBlock) -> None:
        """Filtered scans (the chain's output, in stream order): the ranges to map, NaN where a
        reading is not mapped (no echo, dropped by the chain, beyond range_max)."""
        n = out.n_scans
        if n > LIVE_SCANS:
            self._store_reference(out)
            return
        keep = out.keep
        self.dropped_range += _live.store_scans(
            self.ranges, self.n_filtered - self.k0, out.ranges, _NO_KEEP if keep is None else keep,
            self.range_max,
        )  # fmt: skip
        self.n_filtered += n

    def _store_reference(self, out: ScanBlock) -> None:
        """`store` in numpy (the oracle `_kernels.live.store_scans` is held to)."""
        a = self.n_filtered - self.k0
        n = out.n_scans
        dst = self.ranges[a : a + n]
        ranges, keep = out.ranges, out.keep
        if self.range_max < math.inf:
            with np.errstate(invalid="ignore"):
                valid = ranges <= self.range_max
                far = ranges > self.range_max  # NaN (no echo) is neither
            if keep is not None:
                valid &= keep
                far &= keep
            self.dropped_range += int(np.count_nonzero(far))
            dst.fill(np.nan)
            np.copyto(dst, ranges, where=valid)
        elif keep is None:
            dst[:] = ranges  # NaN (no echo) stays NaN
        else:
            dst.fill(np.nan)
            np.copyto(dst, ranges, where=keep)
        self.n_filtered += n

    # -- mapping -------------------------------------------------------------------------------
    def ready(self, *, final: bool) -> int:
        """The scan up to which every tick is complete: filtered, a later scan recorded."""
        f0, f1 = self.n_mapped, self.n_filtered
        if final or f1 == f0:
            return f1
        kin, k0 = self.kin, self.k0
        limit = kin[(f1 if f1 < self.n_in else self.n_in - 1) - k0, 9]
        if kin[f1 - 1 - k0, 9] < limit:
            return f1
        if f1 - f0 <= 4:  # the live case: a scan or two
            stop = f0
            while stop < f1 and kin[stop - k0, 9] < limit:
                stop += 1
            return stop
        return f0 + int(np.searchsorted(kin[f0 - k0 : f1 - k0, 9], limit, side="left"))

    def map(self, *, final: bool) -> tuple[int, Sequence[int]]:
        """Map every complete tick; returns (scans mapped, what was added: points, ticks, cells
        observed, obstacle observations, points beyond the grid's reach, points outside the
        window — the deltas of `counts`)."""
        stop = self.ready(final=final)
        start = self.n_mapped
        if stop == start:
            return 0, _NOTHING
        counts = self.counts
        before = counts.tolist()
        a = start
        while a < stop:
            b = min(stop, a + CHUNK_SCANS)
            if b < stop:  # whole ticks: extend to the end of the tick
                tick = self.kin[b - 1 - self.k0, 9]
                while b < stop and self.kin[b - self.k0, 9] == tick:
                    b += 1
            n_rows = (stop if final else self.n_in) - self.k0
            self._call(a - self.k0, b - self.k0, n_rows)
            a = b
        self.n_mapped = stop
        needed = self.n_in - max(self.n_mapped - 1, self.k0)
        if self.kin.shape[0] > 4 * _ROWS and needed < self.kin.shape[0] // 8:
            self._shrink()
        return stop - start, [x - y for x, y in zip(counts.tolist(), before, strict=True)]

    def _scratch(self, rows: int) -> None:
        readings = rows * self.ranges.shape[1]
        if self._pts.shape[0] < readings:
            self._pts = np.empty((readings, 4))
            self._touched = np.empty((readings, 3), np.int64)
        if self._row_ptr.size < rows + 1:
            self._row_ptr = np.empty(rows + 1, np.int64)
        pool = self.height_map.grid.data["height"].size
        if self._mark.size * 8 < pool:
            self._mark = np.zeros((pool + 7) // 8, np.uint8)
        self._work = None

    def _records(self) -> tuple[Any, Any, Any]:
        """The kernels' records of the pools and the scratch, rebuilt only when a pool or a
        scratch array was replaced (new tiles replace a grid's directory, and its pools with it:
        `TileGrid._create`; `_scratch`, `_shrink` and a larger `missing` drop `_work`) — a push
        of one scan maps a tick or none, and building three records a tick was a tenth of it."""
        hm, mem = self.height_map, self.memory
        hm_dir, mem_dir = hm.grid.directory(), mem.grid.directory()
        pools = self._pools
        if pools is None or pools[0] is not hm_dir[0] or pools[1] is not mem_dir[0]:
            data = hm.grid.data
            mean = hm.aggregate == "mean"
            grid = _ticks.HeightPools(
                data["height"], data["hits"], data["last_hit"],
                data["zsum"] if mean else _NO_I64, data["vcount"] if mean else _NO_I32, *hm_dir,
            )  # fmt: skip
            memory = _ticks.MemoryPools(mem.grid.data["memory"], *mem_dir)
            pools = self._pools = (hm_dir[0], mem_dir[0], grid, memory)
        if self._work is None:
            self._work = _ticks.Scratch(
                self.clock, self._touched, self._mark, self._missing, self.counts
            )
        return pools[2], pools[3], self._work

    def _call(self, a: int, b: int, n_rows: int) -> None:
        hm, mem = self.height_map, self.memory
        while True:
            grid, memory, work = self._records()
            if (
                (b - a) * self.ranges.shape[1] > self._pts.shape[0]
                or self._row_ptr.size <= b - a
                or self._mark.size * 8 < grid.height.size  # tiles made elsewhere, too
            ):
                self._scratch(b - a)
                work = self._records()[2]
            deskew_args = (
                self.ranges, self.kin, a, b, n_rows, self.cos_l, self.sin_l, self.beam_time,
                self.order, self.deskew_params, self._pts, self._row_ptr,
            )  # fmt: skip
            k = (self._deskew_fn or _deskew.deskew_points)(*deskew_args)
            map_args = (
                self._pts, self._row_ptr, k, self.kin, a, b, grid, memory, self.params, work,
            )  # fmt: skip
            status = (self._map_fn or _ticks.map_scans)(*map_args)
            if self._map_fn is None:
                self._deskew_fn = _compiled_for(_deskew.deskew_points, deskew_args)
                self._map_fn = _compiled_for(_ticks.map_scans, map_args)
            if status == 0:
                break
            if status > 0:  # new ground: create the tiles, then map again
                cells = self._missing[:status] << (2 * hm.grid.bits)
                hm.grid.index(cells, create=True)
                mem.grid.index(cells, create=True)
            else:  # -2: a larger `missing`
                self._missing = np.empty(4 * self._missing.size, np.int64)
                self._work = None
        t0 = float(self.clock[0])
        if t0 == t0:  # started
            mem.t0 = t0
        mem.forgettings = int(self.clock[1])

    @property
    def held(self) -> int:
        """Scans recorded but not mapped yet."""
        return self.n_in - self.n_mapped

    @property
    def nbytes(self) -> int:
        """Bytes of the ring buffers and scratch arrays (the maps' own are theirs)."""
        return sum(
            a.nbytes
            for a in (
                self.kin, self.ranges, self._pts, self._touched, self._row_ptr, self._mark,
                self._missing,
            )
        )  # fmt: skip


def _compiled_for(kernel: Any, args: tuple) -> Any:
    """The machine code numba's dispatcher `kernel` runs for `args` (after a call with them):
    calling it directly skips the dispatcher's typing of every argument, ~8 µs of a call on the
    records (`HeightPools` …) against ~3 µs of the work of a tick — a live push maps a tick or
    none. Only for arguments whose types never change: `TickMapper` allocates every array it
    passes with its dtype and layout (the pools are `TileGrid`'s, one dtype per field; the
    records and parameters are built once), so each later call has the first call's types."""
    types = tuple(kernel.typeof_pyval(arg) for arg in args)
    compiled = kernel.overloads.get(types)  # (absent if numba converted an argument: dispatch)
    return kernel if compiled is None else compiled.entry_point


def _grown(rows: np.ndarray, capacity: int) -> np.ndarray:
    out = np.empty((capacity, *rows.shape[1:]), rows.dtype)
    out[: rows.shape[0]] = rows
    return out


#: rows of the ring buffers to start with (a live stream never needs more)
_ROWS = 64

_NO_I64 = np.zeros(0, np.int64)
_NOTHING = (0, 0, 0, 0, 0, 0)
_NO_POSE = np.zeros((0, 6))
_NO_KEEP = np.zeros((0, 0), np.bool_)
_NO_I32 = np.zeros(0, np.int32)
