"""Bounded maps: memory follows the area seen (regions of tiles), readings beyond the sensor's range
or a window are dropped with a count, time gaps of any length (issue 17 item 3)."""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from tests.workbench.maps.synth import drive_log
from workbench.io.mapfile import MapFileError, load_map, save_map
from workbench.io.obstacles import write_obstacles_json
from workbench.maps import GridConfig, MapConfig, MapPipeline, build_map
from workbench.maps.heightmap import HeightMap
from workbench.maps.memory import ObstacleMemory, reference_cell
from workbench.maps.tiles import partition_tiles
from workbench.rangelog import save_range_log
from workbench.scan import ScanBlock

ROOT = Path(__file__).resolve().parents[3]
BOX = (1.5, -0.3, 1.8, 0.3, 0.2)  # a 20 cm box ahead of every drive


def _box_at(x: float, y: float) -> tuple[float, float, float, float, float]:
    return (x + BOX[0], y + BOX[1], x + BOX[2], y + BOX[3], BOX[4])


def _two_places(dx: float, dy: float, *, gap: float = 3600.0, n: int = 150) -> ScanBlock:
    """A drive past a box at the origin, then (`gap` s later) one past a box at (dx, dy)."""
    a = drive_log(n_scans=n, boxes=[BOX])
    b = drive_log(
        n_scans=n, start=(dx, dy), t0=float(a.t[-1]) + gap, boxes=[_box_at(dx, dy)], seed=1
    )
    return ScanBlock.concat([a, b])


# -- partition_tiles ------------------------------------------------------------------------------


def _check_partition(tm, tn, parts, *, waste, max_tiles):
    """Every tile in exactly one part; the parts' boxes disjoint, each within the limits."""
    every = np.concatenate(parts)
    assert np.array_equal(np.sort(every), np.arange(tm.size))
    boxes = []
    for idx in parts:
        a0, a1, b0, b1 = tm[idx].min(), tm[idx].max(), tn[idx].min(), tn[idx].max()
        area = (a1 - a0 + 1) * (b1 - b0 + 1)
        assert idx.size == 1 or (area <= waste * idx.size and area <= max_tiles)
        boxes.append((a0, a1, b0, b1))
    for i, (a0, a1, b0, b1) in enumerate(boxes):
        for c0, c1, d0, d1 in boxes[i + 1 :]:
            assert a1 < c0 or c1 < a0 or b1 < d0 or d1 < b0  # disjoint boxes


def test_a_compact_set_of_tiles_is_one_region():
    tm, tn = np.meshgrid(np.arange(-3, 20), np.arange(5, 30), indexing="ij")
    keep = (tm + tn) % 3 != 0  # holes, but a small box: the map as before
    parts = partition_tiles(tm[keep], tn[keep])
    assert len(parts) == 1 and np.array_equal(parts[0], np.arange(int(keep.sum())))


def test_patches_far_apart_are_cut_at_the_gap():
    a = np.array([(m, n) for m in range(4) for n in range(3)])
    b = a + np.array([2600, 2600])  # 5 km apart at 64 cells of 3 cm
    tiles = np.concatenate([a, b])
    parts = partition_tiles(tiles[:, 0], tiles[:, 1])
    assert [p.tolist() for p in parts] == [list(range(12)), list(range(12, 24))]


def test_a_long_diagonal_strip_is_cut_into_full_boxes():
    # a 3-tile wide diagonal drive of 2,000 tiles (3.8 km): no empty row to cut at
    k = np.arange(2000)
    tm = np.concatenate([k, k, k])
    tn = np.concatenate([k, k + 1, k + 2])
    parts = partition_tiles(tm, tn)
    _check_partition(tm, tn, parts, waste=4.0, max_tiles=4096)
    held = sum((np.ptp(tm[p]) + 1) * (np.ptp(tn[p]) + 1) for p in parts)
    assert held <= 4 * tm.size  # vs 2002² = 4 M tiles for the box over all


@pytest.mark.parametrize("seed", range(5))
def test_random_sparse_sets_partition_into_disjoint_full_boxes(seed):
    gen = np.random.default_rng(seed)
    centres = gen.integers(-5000, 5000, size=(6, 2))
    tiles = np.unique(
        np.concatenate([c + gen.integers(-15, 15, size=(80, 2)) for c in centres]), axis=0
    )
    parts = partition_tiles(tiles[:, 0], tiles[:, 1])
    _check_partition(tiles[:, 0], tiles[:, 1], parts, waste=4.0, max_tiles=4096)


# -- regions of a map ---------------------------------------------------------------------------


def test_an_ordinary_drive_is_one_region_with_the_tight_bounds():
    pipe = MapPipeline(None, None, "none")
    pipe.push(drive_log(n_scans=120, boxes=[BOX]))
    assert pipe.height_map.regions() == [pipe.height_map.bounds()]
    layers = pipe.finish()
    assert layers.regions == [] and layers.meta["cell_bounds"] == list(pipe.height_map.bounds())


def test_obstacle_ids_run_on_across_regions_and_the_file_keeps_every_region(tmp_path):
    layers = build_map(_two_places(3000.0, -4000.0), filters="none")
    regions = layers.all_regions()
    assert len(regions) == 2
    ids = [ob["id"] for r in regions for ob in r.obstacles]
    assert sorted(ids) == list(range(1, len(ids) + 1)) and len(ids) >= 2
    # one box in each place, listed in its own region's grid
    for r in regions:
        assert any(ob["max_height"] == pytest.approx(0.2, abs=0.02) for ob in r.obstacles)
        for ob in r.obstacles:
            m0, m1, n0, n1 = ob["cell_bbox"]
            assert 0 <= m0 < m1 <= r.shape[0] and 0 <= n0 < n1 <= r.shape[1]
    path = save_map(tmp_path / "map.npz", layers)
    back = load_map(path)
    assert len(back.regions) == 1
    for got, want in zip(back.all_regions(), regions, strict=True):
        assert np.array_equal(got.origin, want.origin)
        assert got.obstacles == want.obstacles
        for name, arr in want.layers.items():
            assert np.array_equal(got.layers[name], arr, equal_nan=True), name
    # a workbench-map/1 reader (the top-level keys) reads the main region, intact
    with np.load(path) as npz:
        assert json.loads(str(npz["meta"]))["format"] == "workbench-map/2"
        assert np.array_equal(npz["origin"], layers.origin)
        assert np.array_equal(npz["layer_memory"], layers.layers["memory"])
    doc = json.loads(write_obstacles_json(tmp_path / "o.json", layers).read_text())
    assert len(doc["obstacles"]) + sum(len(r["obstacles"]) for r in doc["regions"]) == len(ids)


def test_a_dense_map_file_is_still_format_1_and_a_broken_region_is_named(tmp_path):
    layers = build_map(drive_log(n_scans=60, boxes=[BOX]), filters="none")
    path = save_map(tmp_path / "map.npz", layers)
    with np.load(path) as npz:
        assert json.loads(str(npz["meta"]))["format"] == "workbench-map/1"
        assert not any(k.startswith("region") for k in npz.files)
        arrays = {k: npz[k] for k in npz.files}
    assert load_map(path).regions == []
    arrays["region1_origin"] = np.zeros(2)  # a region without its height layer
    np.savez(tmp_path / "broken.npz", **arrays)
    with pytest.raises(MapFileError, match=r"broken\.npz: region 1: .*'height' layer"):
        load_map(tmp_path / "broken.npz")


#: the peak RSS of the child's own address space: VmHWM (ru_maxrss would carry over the
#: parent's peak across fork + exec)
_RSS_CHILD = """
import sys
from pathlib import Path
from workbench.app.cli import main
rc = main(["map", "--input", sys.argv[1], "--out", sys.argv[2], "--filter", "none"])
status = Path("/proc/self/status").read_text().splitlines()
print("maxrss_kb", next(line.split()[1] for line in status if line.startswith("VmHWM:")))
sys.exit(rc)
"""


def _peak_rss_mb(log: Path, out: Path) -> tuple[float, str]:
    """The peak RSS (MB) of `workbench map` on `log` in a fresh interpreter, and its output."""
    run = subprocess.run(
        [sys.executable, "-c", _RSS_CHILD, str(log), str(out)],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={"PYTHONPATH": str(ROOT), "PATH": "/usr/bin:/bin"},
        check=False,
    )
    assert run.returncode == 0, run.stderr
    return int(run.stdout.split("maxrss_kb")[-1]) / 1024, run.stdout


def test_poses_5_km_apart_map_in_the_memory_of_one_place(tmp_path):
    """Memory follows the area seen, not the box over it: two drives 5 km apart (a box of
    1.4e10 cells, 14 GB at a byte a cell) peak within 50 MB of the same two drives over one
    place (measured: 187 vs 177 MB; the interpreter, numpy, numba and its kernels are most of
    either)."""
    far = save_range_log(
        tmp_path / "far.npz", _two_places(5000 / math.sqrt(2), 5000 / math.sqrt(2))
    )
    near = save_range_log(tmp_path / "one-place.npz", _two_places(0.0, 0.0))
    out = tmp_path / "run"
    near_mb, _ = _peak_rss_mb(near, tmp_path / "near-run")
    rss_mb, stdout = _peak_rss_mb(far, out)
    assert rss_mb < near_mb + 50, (rss_mb, near_mb)
    layers = load_map(out / "map.npz")
    assert len(layers.all_regions()) == 2
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["results"]["map"]["regions"] == 2
    assert manifest["results"]["map"]["obstacles"] >= 2
    assert "a sparse map: 2 regions" in stdout


# -- drops ------------------------------------------------------------------------------------


def test_a_1e6_m_reading_is_dropped_and_counted_not_the_map():
    log = drive_log(n_scans=120, boxes=[BOX])
    valid = np.flatnonzero(np.isfinite(log.ranges.ravel()))
    ranges = log.ranges.copy().ravel()
    ranges[valid[len(valid) // 2]] = 1e6
    ranges[valid[len(valid) // 3]] = 80.5  # beyond the LMS291's 80 m too
    bad = log.replace(ranges=ranges.reshape(log.ranges.shape))
    pipe = MapPipeline(None, None, "none")
    pipe.push(bad)
    got = pipe.finish()
    assert pipe.stats.dropped_range == 2 and got.meta["dropped"]["dropped_range"] == 2
    gone = ranges.copy()
    gone[gone > 80] = np.nan
    want = build_map(log.replace(ranges=gone.reshape(log.ranges.shape)), filters="none")
    for name in want.layers:
        assert np.array_equal(got.layers[name], want.layers[name], equal_nan=True), name
    # range_max = 0: no limit (the old behaviour: the reading is mapped, 33 km away)
    nolimit = MapConfig(grid=GridConfig(range_max=0.0))
    assert len(build_map(bad, filters="none", config=nolimit).all_regions()) > 1


def test_points_outside_the_window_are_dropped_and_counted():
    log = drive_log(n_scans=120, boxes=[BOX])
    every = MapPipeline(None, None, "none")
    every.push(log)
    every.finish()
    assert every.stats.dropped_window == 0
    pipe = MapPipeline(None, MapConfig(grid=GridConfig(window=2.0)), "none")
    pipe.push(log)
    layers = pipe.finish()
    assert pipe.stats.dropped_window > 0
    assert pipe.stats.points + pipe.stats.dropped_window == every.stats.points
    # every hit cell is within 2 m (+ a cell's diagonal) of a pose of the drive
    x, y = layers.cell_centres()
    hit = layers.layers["hits"] > 0
    xx, yy = np.meshgrid(x, y, indexing="ij")
    pose = log.poses()[:, :2]
    d = np.hypot(xx[hit][:, None] - pose[None, :, 0], yy[hit][:, None] - pose[None, :, 1])
    assert d.min(axis=1).max() <= 2.0 + 0.03 * math.sqrt(2)


def test_map_window_and_range_max_options(tmp_path, capsys):
    from workbench.app.cli import main

    log = save_range_log(tmp_path / "log.npz", drive_log(n_scans=60, boxes=[BOX]))
    out = tmp_path / "run"
    args = ["map", "-i", str(log), "-o", str(out), "-f", "none"]
    assert main([*args, "--window", "1.5", "--range-max", "2.5"]) == 0
    printed = capsys.readouterr().out
    dropped = json.loads((out / "manifest.json").read_text())["results"]["map"]["dropped"]
    assert dropped["dropped_range"] > 0 and dropped["dropped_window"] > 0
    assert f"dropped: {dropped['dropped_range']} readings beyond 2.5 m" in printed
    assert main([*args[:-4], "-o", str(tmp_path / "bad"), "--window", "-1"]) == 2
    assert "--window: must be a number of metres >= 0" in capsys.readouterr().err


def test_a_pose_beyond_the_grids_reach_drops_its_points_not_the_map():
    a = drive_log(n_scans=120, boxes=[BOX])
    b = drive_log(n_scans=30, start=(1e8, 0.0), t0=float(a.t[-1]) + 3600.0)  # 100,000 km
    # both paths drop and count such points (the compiled one in its kernel) and map the rest
    stats = []
    for kernels in (False, True):
        pipe = MapPipeline(None, None, "none", kernels=kernels)
        pipe.push(ScanBlock.concat([a, b]))
        layers = pipe.finish()
        assert pipe.stats.dropped_reach > 0
        # the drive's map survives (its last beams, deskewed toward the broken pose, are
        # smeared over a line of small regions), and every mapped point is in a region
        obstacles = [ob for r in layers.all_regions() for ob in r.obstacles]
        assert any(ob["max_height"] > 0.1 and ob["centroid"][0] < 2 for ob in obstacles)
        held = sum(int(r.layers["hits"].sum()) for r in layers.all_regions())
        assert held == pipe.stats.points
        stats.append((pipe.stats.dropped_reach, pipe.stats.points, len(layers.all_regions())))
    assert stats[0] == stats[1]


# -- time gaps --------------------------------------------------------------------------------


@pytest.mark.parametrize("steps", [1, 126, 127, 128, 32_768, 86_400, 315_576_000])
def test_forgetting_any_number_of_steps_matches_the_reference(steps):
    # 315,576,000 steps: 100 years of 10 s periods (int16 overflowed from 32,768: 3.8 days)
    mem = ObstacleMemory()
    observations = {-1: None, 0: [False], 2: [True], 4: [True] * 2, 8: [True] * 4, 9: [True] * 5}
    for i, obs in enumerate(observations.values()):
        for o in obs or []:
            mem.observe([0], [i], [o])
    values = list(observations)
    assert mem.values((0, 1, 0, 6))[0].tolist() == values
    mem.forget((0, 0), steps)
    want = [reference_cell(["forget"] * min(steps, 200), value=v) for v in values]
    assert mem.values((0, 1, 0, 6))[0].tolist() == want


@pytest.mark.parametrize("gap_days", [10, 365.25 * 100])
def test_time_gaps_of_any_length_map(gap_days):
    gap = gap_days * 86400.0
    a = drive_log(n_scans=120, boxes=[BOX])
    b = drive_log(n_scans=120, t0=float(a.t[-1]) + gap, boxes=[BOX], seed=1)
    for chain in ("none", None):  # None: the default chain of `workbench map` (DAF in motion)
        pipe = MapPipeline(None, None, chain)
        pipe.push(a)
        pipe.push(b)
        layers = pipe.finish()
        period = pipe.memory.forget_period
        assert pipe.memory.forgettings == math.floor((float(b.t[-1]) - float(a.t[0])) / period)
        assert pipe.stats.scans_mapped == 240
        # the box, seen again after the gap, is an obstacle with its height
        tall = [ob for ob in layers.obstacles if ob["max_height"] and ob["max_height"] > 0.1]
        assert tall and all(1.4 < ob["centroid"][0] < 1.9 for ob in tall)
        assert int(layers.layers["memory"].max()) >= 2


def test_height_map_time_gap_keeps_last_hit_exact():
    hm = HeightMap()
    t_far = 100 * 365.25 * 86400.0
    hm.add_points(np.array([[0.01, 0.01, 0.1]]), 0.0)
    hm.add_points(np.array([[0.01, 0.01, 0.3]]), t_far)
    layers = hm.to_layers()
    assert layers.layers["last_hit"][0, 0] == t_far
    assert layers.layers["height"][0, 0] == 0.3  # a new visit after the gap
