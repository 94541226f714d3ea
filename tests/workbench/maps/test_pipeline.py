"""The map pipeline: streaming = offline, deskew, filters, the survey path, configs."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from tests.workbench.maps.synth import drive_log
from workbench.app import root
from workbench.geometry import Mount, scan_to_world
from workbench.io.mapfile import load_map, save_map
from workbench.maps import (
    MapConfig,
    MapPipeline,
    TerrainConfig,
    build_map,
    deskewed_points,
    load_map_config,
    map_from_cloud,
)
from workbench.rangelog import save_range_log
from workbench.schema import ConfigError

BOXES = [(1.5, -0.3, 1.8, 0.0, 0.05), (1.5, 0.3, 1.8, 0.6, 0.03), (2.0, -1.0, 2.3, -0.7, 0.2)]


@pytest.fixture(scope="module")
def log():
    return drive_log(n_scans=240, boxes=BOXES, noise=0.002, seed=4)


def _same(a, b):
    assert a.shape == b.shape
    assert np.array_equal(a.origin, b.origin)
    for name in a.layers:
        assert np.array_equal(a.layers[name], b.layers[name], equal_nan=True), name
    assert a.obstacles == b.obstacles
    assert len(a.regions) == len(b.regions)
    for ra, rb in zip(a.regions, b.regions, strict=True):
        _same(ra, rb)


@pytest.mark.parametrize("update_period", [0.0, 0.04, 0.3])
def test_streaming_and_offline_maps_of_the_same_log_are_identical(log, update_period):
    # forgetting every 2 s so that the data clock splits batches too
    cfg = MapConfig(terrain=TerrainConfig(update_period=update_period, forget_period=2.0))
    offline = build_map(log, config=cfg)
    pipe = MapPipeline(None, cfg)
    for scan in log:
        info = pipe.push(scan)
        assert info.scans_in == 1
    streaming = pipe.finish()
    _same(offline, streaming)
    chunked = build_map(
        [log.scans(slice(0, 7)), log.scans(slice(7, 100)), log.scans(slice(100, None))], config=cfg
    )
    _same(offline, chunked)
    assert offline.meta["scans"] == log.n_scans


def test_streaming_equals_offline_through_the_daf_and_a_range_log(log, tmp_path):
    path = save_range_log(tmp_path / "drive.npz", log)
    chain = [{"method": "daf", "sigma": 0.02, "v_target": 1.0, "v_robot": 0.25}]
    offline = build_map(log, filters=chain)
    streaming = root.build_map(f"npz://{path}", filters=chain)
    _same(offline, streaming)
    plain = build_map(log, filters="none")
    assert plain.layers["hits"].sum() >= offline.layers["hits"].sum()
    assert offline.meta["filters"][0]["method"] == "daf"


def test_the_daf_delay_is_honoured_and_none_holds_one_scan_for_the_deskew(log):
    cfg = MapConfig(terrain=TerrainConfig(update_period=0.0))
    pipe = MapPipeline(None, cfg, "daf")
    held = [pipe.push(scan).held for scan in log.scans(slice(0, 5))]
    assert held == [1, 1, 1, 1, 1]  # the DAF's one scan; the deskew adds nothing
    pipe = MapPipeline(None, cfg, "none")
    first = pipe.push(log.scans(0))
    assert (first.scans_mapped, first.held) == (0, 1)
    second = pipe.push(log.scans(1))
    assert (second.scans_mapped, second.held) == (1, 1)


def _overlaps(bbox, box, margin=0.06):
    x0, y0, x1, y1 = bbox
    bx0, by0, bx1, by1, _ = box
    return x0 < bx1 + margin and bx0 - margin < x1 and y0 < by1 + margin and by0 - margin < y1


def test_boxes_of_5_and_20cm_are_obstacles_and_3cm_is_not(log):
    layers = build_map(log)
    for box in BOXES:
        found = [o for o in layers.obstacles if _overlaps(o["bbox"], box)]
        if box[4] >= 0.05:
            assert found, box
            assert max(o["max_height"] for o in found) == pytest.approx(box[4], abs=0.01)
        else:
            assert found == [], box
    # no obstacle anywhere else (flat ground, 2 mm range noise)
    assert all(any(_overlaps(o["bbox"], b) for b in BOXES) for o in layers.obstacles)
    mem = layers.layers["memory"]
    assert mem.min() == -1 and mem.max() == 9
    # the observed ground away from the boxes: free and at 0 within the noise
    xc, yc = layers.cell_centres()
    xx, yy = np.meshgrid(xc, yc, indexing="ij")
    on_box = np.zeros(mem.shape, bool)
    for bx0, by0, bx1, by1, _ in BOXES:
        on_box |= (xx > bx0 - 0.06) & (xx < bx1 + 0.06) & (yy > by0 - 0.06) & (yy < by1 + 0.06)
    ground = (layers.layers["hits"] >= 2) & ~on_box  # min_hits = 2: observed cells
    assert (mem[ground] == 0).all()
    assert (mem[layers.layers["hits"] < 2] == -1).all()
    assert np.abs(layers.layers["height"][ground]).max() < 0.02


def test_deskewed_points_equal_scan_to_world_of_the_whole_log(mount):
    block = drive_log(n_scans=12, speed=0.3, heading=3.1)
    pose = block.pose.copy()
    pose[:, 3] = np.linspace(3.0, 3.3, 12)  # wraps through ±π
    pose[:, 4] = np.linspace(0.0, 0.05, 12)
    block = block.replace(
        ranges=np.full(block.ranges.shape, 2.0), pose=pose, pan=np.linspace(0, 0.2, 12)
    )
    want = scan_to_world(block, mount)
    args = (block.ranges, block.angles, block.beam_time)

    def part(a, b, final):
        nxt = None if final else b
        prv = a - 1 if a else None
        return deskewed_points(
            block.ranges[a:b],
            block.angles,
            block.beam_time,
            block.t[a:b],
            block.pan[a:b],
            block.tilt[a:b],
            pose[a:b],
            t_next=None if nxt is None else block.t[nxt],
            pan_next=None if nxt is None else block.pan[nxt],
            tilt_next=None if nxt is None else block.tilt[nxt],
            pose_next=None if nxt is None else pose[nxt],
            t_prev=None if prv is None else block.t[prv],
            pan_prev=None if prv is None else block.pan[prv],
            tilt_prev=None if prv is None else block.tilt[prv],
            pose_prev=None if prv is None else pose[prv],
            mount=mount,
        )

    assert args[0].shape == (12, 361)
    whole = part(0, 12, True)
    assert np.allclose(whole, want, atol=1e-9)
    pieces = np.concatenate([part(0, 5, False), part(5, 6, False), part(6, 12, True)])
    assert np.array_equal(pieces, whole)


def test_map_from_cloud_survey_path():
    gen = np.random.default_rng(1)
    x, y = gen.uniform(0, 2, 20000), gen.uniform(0, 2, 20000)
    z = np.where((x > 1) & (x < 1.3) & (y > 1) & (y < 1.3), 0.1, 0.0)
    layers = map_from_cloud(np.column_stack([x, y, z]), 0.0)
    assert len(layers.obstacles) == 1
    assert layers.obstacles[0]["max_height"] == 0.1
    assert set(np.unique(layers.layers["memory"]).tolist()) <= {-1, 0, 2}
    with pytest.raises(ValueError, match=r"xyz must be \(n, 3\)"):
        map_from_cloud(np.zeros((3, 2)))


def test_map_file_round_trip_of_a_pipeline_map(log, tmp_path):
    layers = build_map(log)
    back = load_map(save_map(tmp_path / "map.npz", layers))
    _same(layers, back)
    assert back.meta["config"]["terrain"]["threshold"] == 0.04


def test_growth_without_clipping_far_negative_and_positive_drives():
    a = drive_log(n_scans=30, start=(-5000.0, -3000.0), boxes=[])
    b = drive_log(n_scans=30, start=(4000.0, 6000.0), boxes=[], t0=100.0)
    pipe = MapPipeline()
    pipe.push(a)
    pipe.push(b)
    whole = pipe.finish()  # not 300 km x 300 km of cells: one region per place
    regions = sorted(whole.all_regions(), key=lambda r: r.origin[0])
    assert len(regions) == 2 and whole.n_cells < 1e6
    # no hit is lost, and each region holds what the map holds at its cells
    hits = pipe.height_map.grid.data["hits"]
    assert sum(int(r.layers["hits"].sum()) for r in regions) == int(hits.sum()) > 0
    for region in regions:
        assert region.origin[0] < -4990 if region is regions[0] else region.origin[0] > 3990
        alone = dataclasses.replace(region, regions=[])
        _same(alone, pipe.layers(tuple(region.meta["cell_bounds"])))
    with pytest.raises(ValueError, match="ask for a window"):
        pipe.layers(pipe.height_map.bounds())  # the box over both is still refused
    near_a = pipe.window(-4999.0, -3000.0, 20)
    near_b = pipe.window(4001.0, 6000.0, 20)
    assert near_a.layers["hits"].sum() > 0 and near_b.layers["hits"].sum() > 0
    assert np.isfinite(near_a.layers["height"]).sum() > 200
    # memory is bounded by the area seen, not the span between the two places
    assert pipe.height_map.nbytes < 50e6


def test_pipeline_errors():
    pipe = MapPipeline()
    blk = drive_log(n_scans=3)
    pipe.push(blk)
    with pytest.raises(ValueError, match="is not after the previous scan's"):
        pipe.push(blk)
    with pytest.raises(TypeError, match="expected a ScanBlock, got int"):
        pipe.push(3)
    pipe.finish()
    with pytest.raises(RuntimeError, match="finished"):
        pipe.push(drive_log(n_scans=1, t0=10.0))


def test_map_configs_load_and_reject_bad_keys(tmp_path):
    from workbench.resources import CONFIG_DIR

    default = load_map_config(CONFIG_DIR / "maps" / "default.toml")
    assert default == MapConfig()
    paper = load_map_config(CONFIG_DIR / "maps" / "paper.toml")
    assert paper.mode == "paper" and paper.grid.aggregate == "last"
    bad = tmp_path / "bad.toml"
    bad.write_text("[grid]\ncell = -0.03\n")
    with pytest.raises(
        ConfigError, match=r"bad.toml: grid.cell: out of range: got -0.03, must be > 0.0"
    ):
        load_map_config(bad)
    bad.write_text("[terrain]\nthreshhold = 0.04\n")
    with pytest.raises(ConfigError, match=r"terrain.threshhold: unknown key"):
        load_map_config(bad)
    bad.write_text("[grid]\ntile = 48\n")
    with pytest.raises(ConfigError, match=r"grid.tile: must be a power of two, got 48"):
        load_map_config(bad)
    bad.write_text('mode = "fast"\n')
    with pytest.raises(ConfigError, match=r"mode: expected one of 'metric', 'paper', got 'fast'"):
        load_map_config(bad)


def test_mount_from_robot_config():
    from workbench.app.config import load_robot

    pipe = MapPipeline(load_robot())
    assert pipe.mount == Mount(0.80, 0.025, 0.075)
    with pytest.raises(TypeError, match="mount must be a Mount, a RobotConfig or None, not str"):
        MapPipeline("morcs1")


def test_the_maps_wiring_opens_no_urls_the_root_does(log, tmp_path):
    """`workbench.maps.build_map` maps ScanBlocks and names the root for a URL;
    `workbench.app.root.build_map` opens the URL (or a log file) and gives the map of the same
    scans, and names `workbench.maps.build_map` for ScanBlocks: one way per input."""
    path = save_range_log(tmp_path / "drive.npz", log)
    with pytest.raises(TypeError, match=r"use workbench\.app\.root\.build_map"):
        build_map(f"npz://{path}")
    with pytest.raises(TypeError, match=r"map ScanBlocks with workbench\.maps\.build_map"):
        root.build_map(log)
    _same(build_map(log, filters="none"), root.build_map(str(path), filters="none"))


def test_memory_forgets_on_the_data_clock_through_the_pipeline():
    """A box seen for 1 s, then scans without returns: −1 per 10 s of scan time, whether the
    scans keep coming or jump over the gap."""
    seen = drive_log(n_scans=40, boxes=[(0.85, -0.2, 1.3, 0.2, 0.1)], seed=1)
    t_seen = seen.t[-1]

    def blank(t):
        n = t.size
        return seen.scans(slice(0, 1)).replace(
            t=t,
            ranges=np.full((n, seen.n_beams), np.nan),
            pan=np.zeros(n),
            tilt=np.full(n, seen.tilt[0]),
            pose=np.tile(seen.pose[-1], (n, 1)),  # the robot stopped
        )

    def memory_after(later):
        pipe = MapPipeline(None, MapConfig())
        pipe.push(seen)
        pipe.push(later)
        pipe.finish()
        return pipe.layers().layers["memory"]

    start = memory_after(blank(np.array([t_seen + 0.5])))
    assert start.max() == 9
    period = seen.t[1] - seen.t[0]
    steady = memory_after(blank(t_seen + period * np.arange(1, round(25.0 / period))))
    jump = memory_after(blank(np.array([seen.t[0] + 25.0])))
    # 25 s of data after the first scan: forgetting at 10 s and 20 s
    assert np.array_equal(steady, jump)
    marked = start >= 1
    assert np.array_equal(steady[marked], np.maximum(start[marked] - 2, 0))
    assert np.array_equal(steady[~marked], start[~marked])
