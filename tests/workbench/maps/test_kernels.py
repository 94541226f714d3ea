"""Oracles for the compiled kernels (workbench/maps/_kernels/): each against the numpy oracle
it replaces, with the tolerance its docstring states and no decision changed."""

from __future__ import annotations

import hashlib
import itertools
import math
from pathlib import Path

import numpy as np
import pytest
from numba import njit

from experiments.bench_maps import drive_block
from tests.workbench.maps.synth import drive_log
from workbench.geometry import Mount
from workbench.maps import (
    DROP_COUNTS,
    GridConfig,
    MapConfig,
    MapPipeline,
    SmoothingConfig,
    TerrainConfig,
    build_map,
)
from workbench.maps import _kernels as kern
from workbench.maps._kernels import dense, deskew, ticks
from workbench.maps._switch import kernels_enabled
from workbench.maps.analysis import analyse
from workbench.maps.deskew import deskewed_points
from workbench.maps.heightmap import HeightMap
from workbench.maps.memory import ObstacleMemory
from workbench.scan import ScanBlock

BOXES = [(1.2, -0.4, 1.5, -0.1, 0.05), (1.8, 0.2, 2.1, 0.5, 0.2), (2.4, -0.3, 2.7, 0.0, 0.03)]
WALKER = (3.0, 1.0, 0.0, -0.8, 0.3, 1.2)

#: heights and gradients may differ in the last bits (trigonometry, the order of sums)
HEIGHT_TOL = 1e-12


@pytest.fixture(scope="module")
def log() -> ScanBlock:
    return drive_log(n_scans=180, boxes=BOXES, walker=WALKER, noise=0.003, seed=3)


def _moving(block: ScanBlock, seed: int = 0) -> ScanBlock:
    """The same ranges with a panning, nodding turret and a turning, rocking robot."""
    gen = np.random.default_rng(seed)
    n = block.n_scans
    pose = block.poses().copy()
    pose[:, 3] = np.angle(np.exp(1j * (3.0 + np.linspace(0, 0.9, n))))  # crosses ±π
    pose[:, 4] = gen.normal(0.0, 0.02, n)
    pose[:, 5] = gen.normal(0.0, 0.02, n)
    pan = np.linspace(-0.4, 0.4, n)
    pan[n // 3 : n // 2] = 0.1  # a stretch where the turret stands still
    tilt = block.tilt + 0.05 * np.sin(np.arange(n) / 7)
    return block.replace(pan=pan, tilt=tilt, pose=pose)


def _kernel_points(block: ScanBlock, mount: Mount, a: int, b: int, n_rows: int) -> np.ndarray:
    kin = np.zeros((block.n_scans, len(deskew.KIN_FIELDS)))
    kin[:, 0], kin[:, 1], kin[:, 2] = block.t, block.pan, block.tilt
    kin[:, 3:9] = block.poses()
    bt = block.beam_time if block.beam_time is not None else np.zeros(block.n_beams)
    order = np.argsort(bt, kind="stable")
    out = np.empty((block.n_scans * block.n_beams, 4))
    row_ptr = np.empty(block.n_scans + 1, np.int64)
    params = deskew.DeskewParams(bool(np.any(bt)), mount.d0, mount.d1, mount.d2)
    k = deskew.deskew_points(
        block.ranges, kin, a, b, n_rows, np.cos(block.angles), np.sin(block.angles), bt, order,
        params, out, row_ptr,
    )  # fmt: skip
    # back to (scan, beam) order for the comparison
    rows = np.repeat(np.arange(a, b), np.diff(row_ptr[: b - a + 1]))
    beams = np.concatenate(
        [order[np.isfinite(block.ranges[r, order])] for r in range(a, b)] or [np.empty(0, int)]
    )
    got = np.full((b - a, block.n_beams, 4), np.nan)
    got[rows - a, beams] = out[:k]
    return got


@pytest.mark.parametrize("moving", [False, True], ids=["fixed-turret", "moving"])
def test_deskew_kernel_equals_deskewed_points(log, moving):
    block = _moving(log) if moving else log
    mount = Mount()
    n = block.n_scans
    a, b = 40, 120
    want = deskewed_points(
        block.ranges[a:b], block.angles, block.beam_time, block.t[a:b], block.pan[a:b],
        block.tilt[a:b], block.poses()[a:b], t_next=block.t[b], pan_next=block.pan[b],
        tilt_next=block.tilt[b], pose_next=block.poses()[b], t_prev=block.t[a - 1],
        pan_prev=block.pan[a - 1], tilt_prev=block.tilt[a - 1], pose_prev=block.poses()[a - 1],
        mount=mount,
    )  # fmt: skip
    got = _kernel_points(block, mount, a, b, n)
    assert np.array_equal(np.isnan(got[..., 0]), np.isnan(want[..., 0]))
    assert np.allclose(got[..., :3], want, rtol=0, atol=HEIGHT_TOL, equal_nan=True)
    times = block.t[a:b, None] + block.beam_time[None, :]
    ok = np.isfinite(want[..., 0])
    assert np.array_equal(got[..., 3][ok], times[ok])
    # the end of the stream: the last scan extrapolates from the one before
    end = deskewed_points(
        block.ranges[b:], block.angles, block.beam_time, block.t[b:], block.pan[b:],
        block.tilt[b:], block.poses()[b:], t_next=None, pan_next=None, tilt_next=None,
        pose_next=None, t_prev=block.t[b - 1], pan_prev=block.pan[b - 1],
        tilt_prev=block.tilt[b - 1], pose_prev=block.poses()[b - 1], mount=mount,
    )  # fmt: skip
    assert np.allclose(_kernel_points(block, mount, b, n, n)[..., :3], end, atol=HEIGHT_TOL, equal_nan=True)  # fmt: skip
    # a lone scan is held at its own pose
    lone = block.scans(slice(0, 1))
    held = deskewed_points(
        lone.ranges, lone.angles, lone.beam_time, lone.t, lone.pan, lone.tilt, lone.poses(),
        t_next=None, pan_next=None, tilt_next=None, pose_next=None, mount=mount,
    )  # fmt: skip
    assert np.allclose(_kernel_points(lone, mount, 0, 1, 1)[..., :3], held, atol=HEIGHT_TOL, equal_nan=True)  # fmt: skip


def test_deskew_kernel_without_beam_times_is_the_scan_pose(log):
    block = _moving(log).replace(beam_time=None)
    mount = Mount()
    want = deskewed_points(
        block.ranges, block.angles, None, block.t, block.pan, block.tilt, block.poses(),
        t_next=None, pan_next=None, tilt_next=None, pose_next=None, mount=mount,
    )  # fmt: skip
    got = _kernel_points(block, mount, 0, block.n_scans, block.n_scans)
    assert np.allclose(got[..., :3], want, rtol=0, atol=HEIGHT_TOL, equal_nan=True)


def _assert_same_map(got, want) -> None:
    """Same cells, hits, times, memory and obstacles; heights and g within HEIGHT_TOL with the
    same obstacle decisions."""
    assert list(got.layers) == list(want.layers)
    np.testing.assert_array_equal(got.origin, want.origin)
    for name in ("hits", "last_hit", "unknown", "memory"):
        assert got.layers[name].dtype == want.layers[name].dtype, name
        assert np.array_equal(got.layers[name], want.layers[name], equal_nan=True), name
    for name in ("height", "height_smoothed", "gradient"):
        a, b = got.layers[name], want.layers[name]
        assert a.dtype == b.dtype and np.array_equal(np.isnan(a), np.isnan(b)), name
        assert np.allclose(a, b, rtol=0, atol=HEIGHT_TOL, equal_nan=True), name
    _assert_same_obstacles(got.obstacles, want.obstacles)


def _assert_same_obstacles(got, want) -> None:
    """The same obstacles cell for cell; their heights and steps within HEIGHT_TOL."""
    assert len(got) == len(want)
    for a, b in zip(got, want, strict=True):
        assert set(a) == set(b)
        exact = {
            "id",
            "kind",
            "cells",
            "area_m2",
            "bbox",
            "cell_bbox",
            "centroid",
            "memory",
            "hits",
        }
        for key in exact & set(a):
            assert a[key] == b[key], key
        for key in set(a) - exact:
            assert np.allclose(a[key], b[key], rtol=0, atol=HEIGHT_TOL), key


CONFIGS = {
    "default": MapConfig(),
    "paper": MapConfig(mode="paper"),
    "mean": MapConfig(grid=GridConfig(aggregate="mean")),
    "last": MapConfig(grid=GridConfig(aggregate="last")),
    "short-visits": MapConfig(grid=GridConfig(revisit_gap=0.05)),
    "min-hits-1": MapConfig(terrain=TerrainConfig(min_hits=1)),
    "min-hits-3-radius-2": MapConfig(
        terrain=TerrainConfig(min_hits=3), smoothing=SmoothingConfig(radius=2, k=0.7)
    ),
    "per-scan-ticks": MapConfig(terrain=TerrainConfig(update_period=0.0)),
    "slow-ticks-fast-forgetting": MapConfig(
        terrain=TerrainConfig(update_period=0.2, forget_period=0.5, forget_window=60)
    ),
    "small-tiles-range-max": MapConfig(grid=GridConfig(tile=8, range_max=3.0)),
    "window": MapConfig(grid=GridConfig(window=1.6)),
    "window-paper-range-max": MapConfig(mode="paper", grid=GridConfig(window=2.0, range_max=2.5)),
}


@pytest.mark.parametrize("name", list(CONFIGS))
def test_compiled_pipeline_equals_the_numpy_pipeline(log, name):
    config = CONFIGS[name]
    want_pipe = MapPipeline(None, config, "none", kernels=False)
    want_pipe.push(log)
    want = want_pipe.finish()
    pipe = MapPipeline(None, config, "none", kernels=True)
    pipe.push(log)
    got = pipe.finish()
    _assert_same_map(got, want)
    assert (want.layers["memory"] >= 1).any()  # the boxes and the walker are obstacles
    for key in ("scans_mapped", "ticks", "points", "cells_observed", "obstacle_cells",
                *DROP_COUNTS):  # fmt: skip
        assert getattr(pipe.stats, key) == getattr(want_pipe.stats, key), key
    assert pipe.stats.t_data == want_pipe.stats.t_data
    assert pipe.memory.forgettings == want_pipe.memory.forgettings
    assert pipe.memory.t0 == want_pipe.memory.t0
    assert pipe.height_map.n_points == want_pipe.height_map.n_points


def test_compiled_pipeline_with_a_moving_turret_and_the_daf(log):
    block = _moving(log, seed=5)
    daf = [{"method": "daf", "sigma": 0.02, "v_target": 1.0, "v_robot": 0.25}]
    want = build_map(block, filters=daf, config=CONFIGS["default"], mount=None)
    pipe = MapPipeline(None, None, daf, kernels=True)
    pipe.push(block)
    got = pipe.finish()
    # the reference path explicitly (the environment may select either for build_map)
    ref = MapPipeline(None, None, daf, kernels=False)
    ref.push(block)
    want = ref.finish()
    _assert_same_map(got, want)


def test_compiled_live_map_is_bit_identical_to_its_offline_map(log):
    """One scan per push, ragged blocks and one block: the same bits (the kernel maps tick by
    tick, whatever the cut)."""
    block = _moving(log, seed=2)
    daf = [{"method": "daf", "sigma": 0.02}]
    offline = MapPipeline(None, None, daf, kernels=True)
    offline.push(block)
    want = offline.finish()
    cuts = [0, 1, 2, 5, 6, 40, 41, 100, 163, block.n_scans]
    for pieces in ([block.scans(slice(i, i + 1)) for i in range(block.n_scans)],
                   [block.scans(slice(a, b)) for a, b in itertools.pairwise(cuts)]):  # fmt: skip
        live = MapPipeline(None, None, daf, kernels=True)
        infos = [live.push(p) for p in pieces]
        got = live.finish()
        for name, arr in want.layers.items():
            assert np.array_equal(got.layers[name], arr, equal_nan=arr.dtype.kind == "f"), name
        assert got.obstacles == want.obstacles
        assert live.stats.ticks == offline.stats.ticks and live.stats.points == offline.stats.points
        assert sum(i.scans_mapped for i in infos) + 1 == block.n_scans  # the DAF holds one
        assert infos[-1].held >= 1


def test_ring_buffers_compact_and_grow(log):
    """Many pushes (the buffers wrap many times) and one block larger than the buffers."""
    long = drive_log(n_scans=700, boxes=BOXES, seed=1)
    one = MapPipeline(None, None, "none", kernels=True)
    one.push(long)
    want = one.finish()
    live = MapPipeline(None, None, "none", kernels=True)
    for i in range(0, 700, 3):
        live.push(long.scans(slice(i, i + 3)))
    got = live.finish()
    for name, arr in want.layers.items():
        assert np.array_equal(got.layers[name], arr, equal_nan=arr.dtype.kind == "f"), name
    mapper = live._mapper
    assert mapper.kin.shape[0] == 64 and mapper.k0 > 600  # compacted, never grown
    assert one._mapper.kin.shape[0] == 64  # grown for the block, given back once mapped
    assert one._mapper.nbytes < 1_000_000


def test_kernel_path_drops_and_counts_points_beyond_reach_as_the_reference():
    """A broken pose (1e9 m: beyond the grid's ±2,000 km) drops and counts its points on both
    paths, and the map of the other scans is the same."""
    block = drive_log(n_scans=4)
    far = block.replace(pose=block.poses() + np.array([1e9, 0, 0, 0, 0, 0]))
    for kernels in (False, True):
        pipe = MapPipeline(None, None, "none", kernels=kernels)
        pipe.push(far)
        pipe.finish()
        assert pipe.stats.dropped_reach == np.isfinite(far.ranges).sum()
        assert pipe.stats.points == 0 and pipe.stats.ticks > 0
    log = drive_log(n_scans=120, boxes=BOXES, walker=WALKER, noise=0.003, seed=4)
    pose = log.poses().copy()
    pose[50:53, 0] += 3e7  # three scans 30,000 km away (x only: beyond the reach in m)
    pose[80, 1] -= 5e6  # one 5,000 km to the side
    broken = log.replace(pose=pose)
    runs = {}
    for kernels in (False, True):
        pipe = MapPipeline(None, None, "none", kernels=kernels)
        infos = [pipe.push(broken.scans(slice(i, i + 10))) for i in range(0, 120, 10)]
        runs[kernels] = (pipe, pipe.finish(), sum(i.dropped_reach for i in infos))
    (ref, want, ref_pushed), (pipe, got, pushed) = runs[False], runs[True]
    _assert_same_map(got, want)
    assert pipe.stats.dropped_reach == ref.stats.dropped_reach > 0
    assert pushed == ref_pushed  # counted by the same pushes
    for key in ("scans_mapped", "ticks", "points", "cells_observed", "obstacle_cells"):
        assert getattr(pipe.stats, key) == getattr(ref.stats, key), key


def test_kernel_path_errors_match_the_reference():
    block = drive_log(n_scans=4)
    for kernels in (False, True):
        pipe = MapPipeline(None, None, "none", kernels=kernels)
        pipe.push(block.scans(slice(0, 2)))
        with pytest.raises(ValueError, match="is not after the previous scan"):
            pipe.push(block.scans(slice(1, 3)))
        bad = block.replace(pose=block.poses() + np.array([0, 0, 0, 0, 1.4, 1.4]))
        with pytest.raises(ValueError, match="not a physical inclinometer pair"):
            pipe = MapPipeline(None, None, "none", kernels=kernels)
            pipe.push(bad)
            pipe.finish()


@pytest.mark.parametrize("mode", ["metric", "paper"])
@pytest.mark.parametrize(("min_hits", "radius"), [(1, 1), (2, 1), (3, 2)])
def test_dense_kernel_is_bit_identical_to_the_reference_analysis(mode, min_hits, radius):
    gen = np.random.default_rng(min_hits + 10 * radius)
    hm = HeightMap(min_hits=min_hits, tile=16)
    n = 20000
    xyz = np.column_stack([gen.uniform(-1, 2, n), gen.uniform(-1, 2, n), gen.normal(0, 0.03, n)])
    xyz[:3000, 2] += 0.1  # steps
    hm.add_points(xyz, np.sort(gen.uniform(0, 10, n)))
    for bounds in (None, (-40, 10, 5, 90), (100, 120, 100, 130)):  # all, a window, empty ground
        want = analyse(hm, bounds, mode=mode, radius=radius, kernels=False)
        got = analyse(hm, bounds, mode=mode, radius=radius, kernels=True)
        assert list(got.layers) == list(want.layers)
        for name, arr in want.layers.items():
            assert got.layers[name].dtype == arr.dtype
            assert np.array_equal(got.layers[name], arr, equal_nan=True), name
        assert got.meta == want.meta and got.obstacles == want.obstacles
    # with a streaming memory (its layer read from the tiles on the compiled path)
    memory = ObstacleMemory(tile=16)
    keys = hm.grid.keys(*hm.cell_of(xyz[:5000, 0], xyz[:5000, 1]))
    memory.observe_keys(np.unique(keys), np.arange(np.unique(keys).size) % 3 == 0)
    for bounds in (None, (-40, 10, 5, 90)):
        want = analyse(hm, bounds, mode=mode, radius=radius, memory=memory, kernels=False)
        got = analyse(hm, bounds, mode=mode, radius=radius, memory=memory, kernels=True)
        assert (want.layers["memory"] >= 1).any()
        for name, arr in want.layers.items():
            assert np.array_equal(got.layers[name], arr, equal_nan=True), name
        assert got.obstacles == want.obstacles


def test_tile_lookup_equals_searchsorted():
    # each kernel module has its own copy (numba's cache rule)
    _assert_find_is_searchsorted(njit(lambda keys, slots, key: ticks._find(keys, slots, key)))
    _assert_find_is_searchsorted(njit(lambda keys, slots, key: dense._find(keys, slots, key)))


def _assert_find_is_searchsorted(find) -> None:
    gen = np.random.default_rng(0)
    for n in (0, 1, 2, 3, 7, 8, 9, 144, 1000):
        keys = np.sort(gen.choice(5000, n, replace=False)).astype(np.int64)
        slots = gen.permutation(n).astype(np.int64)
        for key in [-1, 0, 4999, 5000, *keys[:50].tolist(), *gen.integers(0, 5000, 50).tolist()]:
            i = int(np.searchsorted(keys, key))
            want = int(slots[i]) if i < n and keys[i] == key else -1
            assert find(keys, slots, np.int64(key)) == want, (n, key)


def test_tile_extents_kernel_equals_the_height_maps(log):
    for tile in (8, 64):
        pipe = MapPipeline(None, MapConfig(grid=GridConfig(tile=tile)), "none", kernels=True)
        pipe.push(log)
        grid = pipe.height_map.grid
        grid.index(grid.keys([500], [-500]), create=True)  # a tile without hits
        want = pipe.height_map.tile_extents()
        got = dense.tile_extents(grid.data["hits"], *grid.directory(), grid.bits)
        assert got.dtype == want.dtype and np.array_equal(got, want)
        assert pipe.height_map.regions(extents=got) == pipe.height_map.regions()
    empty = HeightMap().grid
    assert dense.tile_extents(empty.data["hits"], *empty.directory(), empty.bits).shape == (0, 6)


def _digest(layers, names: tuple[str, ...] | None = None) -> str:
    """sha256 of every layer but ``avoidance`` (or of the layers `names`; floats rounded to 1e-9:
    a libm may differ in the last bit) and of the obstacles' cells."""
    h = hashlib.sha256()
    for name, arr in layers.layers.items():
        if (name == "avoidance") if names is None else (name not in names):
            continue
        h.update(name.encode())
        a = np.round(arr, 9) if arr.dtype.kind == "f" else arr
        h.update(np.ascontiguousarray(a).tobytes())
    for ob in layers.obstacles if names is None else ():
        key = (ob["id"], ob["kind"], ob["cells"], ob["cell_bbox"], ob["memory"], ob["hits"])
        h.update(repr(key).encode())
    return h.hexdigest()[:16]


#: the maps of seeded drives as the compiled path built them before its kernels were tuned
#: (issue 14; the same digests as the numpy reference's layers rounded to 1e-9): a change of
#: speed must not change a map
KNOWN_MAPS = {
    "straight-daf": "2944c7b6ba6a60cf",
    "loop-daf": "9fed12e1da330e72",
    "boxes-default": "f8deb4e7a2b98423",
    "boxes-paper": "9499f8c031e84cb7",
    "boxes-mean": "749c7d2fa5405cd4",
    "boxes-min-hits-3-radius-2": "694ec1adc6297807",
    "moving-daf": "b6dd104760cf78d0",
}


#: the segmentation for avoidance of the same maps (issue 22; the paper's map has none)
KNOWN_AVOIDANCE = {
    "straight-daf": "b9bc5f3f2ab7c6eb",
    "loop-daf": "21ae20e741629db4",
    "boxes-default": "3b4b7e0f0df39a4f",
    "boxes-paper": "e3b0c44298fc1c14",  # (no layer: the sha256 of nothing)
    "boxes-mean": "5e9a24f8428379e4",
    "boxes-min-hits-3-radius-2": "ffff1151868684b4",
    "moving-daf": "389b3f1dea753191",  # (rule 3's local drops, issue 22: 21 cells more)
}


@pytest.mark.parametrize("name", list(KNOWN_MAPS))
def test_compiled_maps_of_seeded_drives_are_the_known_maps(log, name):
    daf = [{"method": "daf", "sigma": 0.02, "v_target": 1.0, "v_robot": 0.25}]
    block, config, filters = {
        "straight-daf": (drive_block(300, seed=1), None, daf),
        "loop-daf": (drive_block(400, loop_radius=3.0, seed=2), None, daf),
        "boxes-default": (log, CONFIGS["default"], "none"),
        "boxes-paper": (log, CONFIGS["paper"], "none"),
        "boxes-mean": (log, CONFIGS["mean"], "none"),
        "boxes-min-hits-3-radius-2": (log, CONFIGS["min-hits-3-radius-2"], "none"),
        "moving-daf": (_moving(log, seed=5), None, daf),
    }[name]
    pipe = MapPipeline(None, config, filters, kernels=True)
    pipe.push(block)
    layers = pipe.finish()
    assert _digest(layers) == KNOWN_MAPS[name]
    assert _digest(layers, ("avoidance",)) == KNOWN_AVOIDANCE[name]


def test_dense_kernel_refuses_huge_windows_as_the_reference():
    hm = HeightMap()
    hm.add_points(np.array([[0.0, 0.0, 0.0]]), 0.0)
    for kernels in (False, True):
        with pytest.raises(ValueError, match="max_cells"):
            analyse(hm, (0, 1000, 0, 1000), max_cells=10_000, kernels=kernels)


def test_the_switch_selects_the_reference_path(monkeypatch, log):
    monkeypatch.setenv("WORKBENCH_MAPS_KERNELS", "0")
    assert not kernels_enabled() and not MapPipeline().kernels
    assert "surface" in MapPipeline().height_map.grid.data  # the reference's stored field
    monkeypatch.setenv("WORKBENCH_MAPS_KERNELS", "1")
    pipe = MapPipeline()
    assert kernels_enabled() and pipe.kernels and "surface" not in pipe.height_map.grid.data


def test_compile_all_reports_seconds():
    seconds = kern.compile_all()
    assert math.isfinite(seconds) and seconds >= 0


def test_the_constants_the_kernels_freeze_equal_their_references() -> None:
    """numba freezes a kernel's globals into its on-disk cache and notices changes only in the
    kernel's own file (numba#1833): the kernels write the constants they read themselves, and
    this holds each equal to the module the numpy reference reads it from."""
    from workbench.maps import heightmap, tiles

    for module in (ticks, dense):
        assert module._TILE_OFFSET == tiles._TILE_OFFSET
        assert module._TILE_BITS_AXIS == tiles._TILE_BITS_AXIS
        assert module._QUANTISE_EPS == heightmap.QUANTISE_EPS
    assert ticks._MEAN_SCALE == heightmap._MEAN_SCALE


def test_every_cached_kernel_calls_only_kernels_of_its_own_file() -> None:
    """A cached kernel that calls a kernel of another file keeps the old callee after that file
    changes (numba#1833): no module with kernels imports from another module with kernels."""
    import ast

    root = Path(__file__).resolve().parents[3]
    files = sorted([*root.glob("workbench/**/*.py"), *root.glob("drivers/**/*.py")])
    kernel_modules = {
        ".".join(p.relative_to(root).with_suffix("").parts): p
        for p in files
        if "@njit" in p.read_text()
    }
    assert len(kernel_modules) >= 4
    for name, path in kernel_modules.items():
        for node in ast.walk(ast.parse(path.read_text())):
            if isinstance(node, ast.ImportFrom) and node.module:
                imported = {node.module, *(f"{node.module}.{a.name}" for a in node.names)}
                others = (imported & set(kernel_modules)) - {name}
                assert not others, f"{path}: imports kernels of {sorted(others)}"
