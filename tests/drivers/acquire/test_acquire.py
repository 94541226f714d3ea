"""Acquisition: survey plans, surveys of the room, drives of the yard, timing, determinism."""

from __future__ import annotations

import math

import numpy as np
import pytest

from drivers.acquire import Acquisition, observed_ground_truth, plan_survey
from drivers.lms2xx.timing import beam_layout
from drivers.sim.rays import beam_rays
from drivers.turret import TurretError
from drivers.url import open_source
from drivers.urlhandler import SourceError
from workbench.cloud import block_to_cloud
from workbench.geometry import ground_ranges, scan_to_world
from workbench.resources import CONFIG_DIR
from workbench.scan import Label

ROOM = CONFIG_DIR / "scenes" / "room.toml"
YARD = CONFIG_DIR / "scenes" / "yard.toml"


@pytest.fixture(scope="module")
def room_survey():
    """Both half circles of the room, tilt -30 ... 0 deg: 24 s of scans."""
    plan = plan_survey((-180.0, 180.0), (-30.0, 0.0), overlap_deg=0.0)  # stops at -90, 90
    acq = Acquisition.survey(
        ROOM,
        plan,
        seed=7,
        truth_fields=("true_range", "fg", "bg", "fg_object", "bg_object", "object_id"),
    )
    return acq, acq.run()


def _surface_distance(scene, points: np.ndarray) -> np.ndarray:
    return scene.build()["static"].compute_distance(points.astype(np.float32)).numpy()


def test_plan_covers_the_field_of_view_within_the_turret() -> None:
    full = plan_survey()
    # three fans of 180 deg overlapping by 60 deg
    assert [math.degrees(p) for p in full.pan_stops] == pytest.approx([-120.0, 0.0, 120.0])
    halves = plan_survey(overlap_deg=0.0)
    assert [math.degrees(p) for p in halves.pan_stops] == pytest.approx([-90.0, 90.0])
    assert math.degrees(full.tilt_rate) == pytest.approx(8.0)
    assert math.degrees(full.line_spacing) == pytest.approx(8.0 * 2 / 75)
    assert full.n_scans == math.ceil(full.duration / (2 / 75))
    assert full.expected_readings == full.n_scans * 361
    text = full.describe()
    assert "3 pan stop(s) at -120.0, 0.0, 120.0 deg" in text
    assert "tilt -50.0 ... 15.0 deg at 8.00 deg/s" in text
    # three tilt sweeps of 65 deg at 8 deg/s (0.2 s ramps) and the pan moves at 16 deg/s
    for t0, t1, _pan, a, b in full.sweeps:
        assert t1 - t0 == pytest.approx(0.4 + (65.0 - 1.6) / 8.0)
        assert sorted([math.degrees(a), math.degrees(b)]) == pytest.approx([-50.0, 15.0])
    front = plan_survey((-60.0, 60.0), (-20.0, 0.0), tilt_rate_deg_s=4.0)
    assert front.pan_stops == (0.0,)
    wide = plan_survey((-240.0, 60.0), (-20.0, 0.0))  # 300 deg: (300 - 180) / 120 + 1 stops
    assert [math.degrees(p) for p in wide.pan_stops] == pytest.approx([-150.0, -30.0])
    three = plan_survey((-200.0, 100.0), (-20.0, 0.0), overlap_deg=90.0)
    assert [math.degrees(p) for p in three.pan_stops] == pytest.approx([-110.0, -50.0, 10.0])


def test_plan_errors_name_axis_value_and_limit() -> None:
    with pytest.raises(TurretError, match=r"tilt: speed 10\.000 deg/s exceeds the cap 8\.0 deg/s"):
        plan_survey(tilt_rate_deg_s=10.0)
    with pytest.raises(
        TurretError, match=r"tilt: target -60\.000 deg is outside the limit -50\.0 \.\.\. 15\.0 deg"
    ):
        plan_survey(tilt_deg=(-60.0, 0.0))
    with pytest.raises(
        TurretError,
        match=r"pan: a stop at -170\.0 deg is needed to cover azimuth -260\.0 \.\.\. -80\.0 deg",
    ):
        plan_survey((-260.0, -80.0))


def test_room_survey_valid_points_lie_within_3_sigma_of_the_walls_and_floor(room_survey) -> None:
    acq, blk = room_survey
    assert blk.n_scans == acq.plan.n_scans and blk.labels is not None and blk.pose is not None
    pts = scan_to_world(blk, acq.mount)
    valid = blk.labels == Label.VALID
    assert valid.sum() > 0.8 * blk.ranges.size
    dist = _surface_distance(acq.scene, pts[valid])
    tol = 3 * acq.model.sigma(blk.ranges[valid], 0.4) + 0.005  # + half a centimetre (quantisation)
    assert (dist <= tol).mean() > 0.995
    assert (dist <= tol * 5 / 3).all()
    # mixed pixels are off the surfaces: in the air between an edge and what lies behind it
    mixed = blk.labels == Label.MIXED
    assert mixed.sum() > 100
    assert np.median(_surface_distance(acq.scene, pts[mixed])) > 3 * 0.012


def test_every_depth_edge_in_the_room_gives_mixed_pixels_between_the_surfaces(room_survey) -> None:
    acq, blk = room_survey
    labels, ranges = blk.labels, blk.ranges
    true = acq.truth("true_range")
    obj = acq.truth("object_id")
    # depth edges: neighbouring centre rays (beam or scan neighbours) on different objects more
    # than 0.3 m apart in range
    seen = set()
    for a, b, oa, ob in (
        (true[:, 1:], true[:, :-1], obj[:, 1:], obj[:, :-1]),
        (true[1:], true[:-1], obj[1:], obj[:-1]),
    ):
        with np.errstate(invalid="ignore"):
            jump = (np.abs(a - b) > 0.3) & (oa != ob)
        near = np.where(a < b, oa, ob)[jump]
        seen |= set(near.tolist())
    seen.discard(-1)
    names = {acq.scene.object_name(i) for i in seen}
    assert {"table", "cabinet", "pillar", "crate"} <= names
    mixed = labels == Label.MIXED
    fg_obj = acq.truth("fg_object")
    for oid in seen:
        assert (mixed & (fg_obj == oid)).sum() >= 3, acq.scene.object_name(oid)
    # each mixed value lies between the nearest and the farthest true range around it
    pad = np.pad(true, 2, constant_values=np.nan)
    win = np.lib.stride_tricks.sliding_window_view(pad, (5, 5))[mixed]
    lo, hi = np.nanmin(win, axis=(1, 2)), np.nanmax(win, axis=(1, 2))
    sig = acq.model.sigma(ranges[mixed], 0.4)
    inside = (ranges[mixed] >= lo - 3 * sig) & (ranges[mixed] <= hi + 3 * sig)
    assert inside.mean() > 0.99
    fg, bg = acq.truth("fg")[mixed], acq.truth("bg")[mixed]
    assert ((ranges[mixed] > fg) & (ranges[mixed] < bg)).all()


def test_beam_times_follow_the_75_hz_mirror_and_the_interlace() -> None:
    acq = Acquisition.survey(ROOM, plan_survey((-60.0, 60.0), (-20.0, 0.0)), seconds=0.2)
    calls = []
    measure = acq.source.measure

    def spy(times, angles):
        calls.append((np.array(times), np.array(angles)))
        return measure(times, angles)

    acq.source.measure = spy
    blk = acq.run()
    lay = beam_layout(180.0, 0.5)
    np.testing.assert_allclose(blk.t, np.arange(blk.n_scans) * 2 / 75)
    np.testing.assert_array_equal(blk.beam_time, lay.beam_time)
    times = np.concatenate([c[0] for c in calls])
    angles = np.concatenate([c[1] for c in calls])
    turn = np.floor(times * 75 + 1e-6).astype(int)
    assert (np.diff(turn) >= 0).all() and set(np.unique(turn)) == set(range(2 * blk.n_scans))
    device_deg = np.degrees(angles) + 90.0
    # turn k starts at k/75 s; a beam at device angle a is measured a/360 of a turn later
    np.testing.assert_allclose(times, turn / 75 + device_deg / 360 / 75, atol=1e-9)
    # even turns measure the whole degrees, odd turns the half degrees
    half = np.abs(device_deg - np.round(device_deg)) > 0.25
    np.testing.assert_array_equal(half, turn % 2 == 1)
    assert np.bincount(turn).tolist() == [181, 180] * blk.n_scans


def test_each_beam_sees_the_turret_where_it_is_at_that_moment(room_survey) -> None:
    # during a tilt sweep at 8 deg/s the turret turns 0.21 deg within one scan; the simulator
    # casts every beam from where the turret is at that beam's time, so the recorded block
    # (scan time, per-beam offsets, encoder angles) rebuilds the true hit points only when the
    # per-beam times are used
    acq, blk = room_survey
    during = np.zeros(blk.n_scans, bool)
    for t0, t1, *_ in acq.plan.sweeps:
        during |= (blk.t > t0 + 0.3) & (blk.t < t1 - 0.3)
    idx = np.flatnonzero(during)
    true_r = acq.true_ranges[idx]
    # the beams near +-90 deg lie along the tilt axis and hardly move: take the central ones
    ok = np.isfinite(true_r) & (np.abs(blk.angles) < math.radians(45.0))[None, :]
    exact = blk.replace(ranges=np.nan_to_num(acq.true_ranges, nan=0.0))
    times = exact.beam_times()[idx][ok]
    pan, tilt = acq.turret.angles_at(times)
    o, d, _, _ = beam_rays(
        np.broadcast_to(exact.angles, true_r.shape)[ok], pan, tilt, acq.true_poses(times), acq.mount
    )
    hit = o + true_r[ok][:, None] * d
    with_times = np.linalg.norm(scan_to_world(exact, acq.mount)[idx][ok] - hit, axis=1)
    flat = exact.replace(beam_time=np.zeros(exact.n_beams))
    without = np.linalg.norm(scan_to_world(flat, acq.mount)[idx][ok] - hit, axis=1)
    assert np.median(with_times) < 0.0005 and with_times.max() < 0.002
    assert np.median(without) > 0.002 and np.median(without) > 5 * np.median(with_times)


def test_same_seed_same_data_whatever_the_grouping() -> None:
    def run(seed, scans_per_block):
        acq = Acquisition.drive(YARD, seed=seed, seconds=1.0)
        return acq.run(scans_per_block=scans_per_block)

    a, b, c = run(3, 8), run(3, 1), run(4, 8)
    for f in ("t", "ranges", "codes", "labels", "pan", "tilt", "pose", "beam_time", "angles"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f))
    assert not np.array_equal(a.ranges, c.ranges, equal_nan=True)


def test_drive_of_the_yard() -> None:
    seen = []
    acq = Acquisition.drive(YARD, seed=2, seconds=2.0)
    blk = acq.run(on_block=seen.append, scans_per_block=5)
    assert blk.n_scans == 75 and sum(b.n_scans for b in seen) == 75 and seen[0].n_scans == 5
    np.testing.assert_allclose(np.degrees(blk.tilt), -45.0, atol=0.006)
    speed = np.diff(acq.true_poses(blk.t)[:, 0]) / np.diff(blk.t)
    np.testing.assert_allclose(speed, 0.30, rtol=1e-9)
    # the centre beam meets the flat ground 1.08 m away (0.81 m ahead of the robot)
    cloud = block_to_cloud(blk, acq.mount)
    assert set(np.unique(cloud["label"])) <= {0, 1, 2}
    expected = ground_ranges(blk.angles, math.radians(-45.0), acq.mount)
    assert expected[180] == pytest.approx(1.08, abs=0.01)
    np.testing.assert_allclose(
        np.nanmedian(blk.ranges, axis=0)[120:241], expected[120:241], atol=0.01
    )
    valid = cloud["label"] == Label.VALID
    assert np.median(np.abs(cloud["z"][valid])) < 0.02
    truth = observed_ground_truth(acq.scene, blk, acq.mount)
    h = truth["heights"]
    assert h.ndim == 2 and truth["cell"] == 0.03 and truth["obstacle"].shape == h.shape
    x0, y0 = truth["origin"]
    assert x0 <= cloud["x"][valid].min() and y0 <= cloud["y"][valid].min()
    assert x0 + h.shape[0] * 0.03 >= cloud["x"][valid].max()
    # the pedestrians' trail: the walker, at x = 13 … 11.4 m during these 2 s, is off this grid;
    # moved onto it (the grid's origin shifted under the walker), its disc is the trail
    assert truth["moving"].shape == h.shape and not truth["moving"].any()
    walker = acq.scene.pedestrian_positions(blk.t[:1])
    ((wx, wy),) = [p[0] for p in walker.values()]
    shifted = blk.replace(pose=blk.poses() + np.array([wx - 0.5, wy - 1.0, 0, 0, 0, 0]))
    moved = observed_ground_truth(acq.scene, shifted, acq.mount)
    m = int((wx - moved["origin"][0]) / 0.03)
    n = int((wy - moved["origin"][1]) / 0.03)
    assert moved["moving"][m, n] and moved["moving"].sum() < 0.1 * moved["moving"].size


def test_sim_source_url() -> None:
    with open_source(
        "sim://configs/scenes/room.toml?mode=survey&seconds=0.5&scans=5&seed=1"
    ) as blocks:
        got = list(blocks)
    assert [b.n_scans for b in got] == [5, 5, 5, 4]
    assert got[0].labels is not None and got[0].meta["scene"] == "room"
    with pytest.raises(SourceError, match=r"unknown option 'sped'"):
        with open_source("sim://configs/scenes/yard.toml?sped=0.3"):
            pass
    with pytest.raises(SourceError, match=r"mode must be 'survey' or 'drive', got 'fly'"):
        with open_source("sim://configs/scenes/yard.toml?mode=fly"):
            pass


@pytest.mark.parametrize(("kind", "units"), [("survey", "cm"), ("drive", "cm"), ("drive", "mm")])
def test_same_seed_same_data_through_the_pty_and_in_process(kind: str, units: str) -> None:
    def make() -> Acquisition:
        if kind == "survey":
            return Acquisition.survey(
                ROOM, plan_survey((-60.0, 60.0), (-20.0, 0.0)), seed=5, seconds=1.0
            )
        return Acquisition.drive(YARD, seed=5, seconds=1.0, model={"units": units})

    a = make().run("inprocess")
    b = make().run("pty")
    assert a.n_scans == b.n_scans == 38
    assert a.meta["units"] == b.meta["units"] == units
    # mm: every range is a whole number of millimetres, and some are not whole centimetres
    scale = 100 if units == "cm" else 1000
    finite = b.ranges[np.isfinite(b.ranges)]
    np.testing.assert_array_equal(np.rint(finite * scale) / scale, finite)
    if units == "mm":
        assert (np.rint(finite * 100) / 100 != finite).mean() > 0.5
    for f in ("t", "ranges", "codes", "labels", "pan", "tilt", "pose", "beam_time", "angles"):
        np.testing.assert_array_equal(getattr(a, f), getattr(b, f), err_msg=f)
    assert b.meta["mode"] == kind and b.meta["sensor"] == "SICK LMS291 (simulated)"


def test_a_device_url_runs_the_plan_against_a_real_lms() -> None:
    # an LMS on a serial-to-Ethernet converter (here the virtual one with its built-in room):
    # the scans come from the device, the turret angles and the pose from the acquisition
    from drivers.lms2xx import virtual

    plan = plan_survey((-60.0, 60.0), (-20.0, 0.0))
    with virtual.VirtualLMS291(paced=False) as dev:
        host, port = dev.serve_tcp()
        acq = Acquisition.survey(ROOM, plan, seconds=0.5)
        blk = acq.run(f"lms+socket://{host}:{port}?baud=500000")
    assert blk.n_scans == 19 and blk.labels is None
    np.testing.assert_allclose(blk.t, np.arange(19) * 2 / 75)
    pan, tilt = acq.turret.encoder_at(blk.t)
    np.testing.assert_array_equal(blk.pan, pan)
    np.testing.assert_array_equal(blk.tilt, tilt)
    assert blk.tilt[-1] < blk.tilt[0]  # moving down to the first sweep's start
    assert np.isfinite(blk.ranges).mean() > 0.5 and blk.meta["mode"] == "survey"


def test_sim_url_beam_model_overrides() -> None:
    url = "sim://configs/scenes/yard.toml?mode=drive&seconds=0.5&scans=19&impulse_rate=0.2&seed=2"
    with open_source(url) as blocks:
        blk = next(iter(blocks))
    assert (blk.labels == Label.IMPULSE).mean() == pytest.approx(0.2, abs=0.02)
    with pytest.raises(Exception, match=r"lidar\.impulse_rate: out of range: got 2\.0"):
        with open_source("sim://configs/scenes/yard.toml?impulse_rate=2.0"):
            pass
