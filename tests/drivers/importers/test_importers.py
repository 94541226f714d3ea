"""3DTK uos and CARMEN importers: known answers, round trips, errors, and the shared recordings."""

from __future__ import annotations

import gzip
import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.importers import (
    THREEDTK_MOUNT,
    CarmenError,
    ThreeDTKError,
    carmen_angles,
    load_3dtk_pose,
    load_3dtk_scan,
    load_carmen_log,
    pose_from_3dtk,
    robot_to_threedtk,
    save_3dtk_scan,
    threedtk_to_robot,
)
from drivers.url import open_source
from tests.conftest import SHARED_DATA
from workbench.app.cli import main
from workbench.geometry import pose_matrix, robot_to_world, scan_to_robot
from workbench.rangelog import load_range_log
from workbench.scan import ScanBlock

UOS_DIR = SHARED_DATA / "real" / "3dtk-nodding-sick"
CARMEN_DIR = SHARED_DATA / "real" / "carmen-sick-2d"
needs_uos = pytest.mark.skipif(not UOS_DIR.is_dir(), reason="shared 3DTK data absent")
needs_carmen = pytest.mark.skipif(not CARMEN_DIR.is_dir(), reason="shared CARMEN data absent")


# -- 3DTK: conventions by hand ---------------------------------------------------------------------
def test_uos_known_answer_tilt_sign_and_beam_order(tmp_path: Path) -> None:
    # two lines of three beams (right, ahead, left), 1 m; line 1 looks 30° down
    s, c = 50.0, 100 * math.cos(math.radians(30))
    text = "100 0 0\n0 0 100\n-100 0 0\n100 0 0\n0 -50 86.60254\n-100 0 0\n"
    (tmp_path / "scan000.3d").write_text(text)
    block = load_3dtk_scan(tmp_path / "scan000.3d")
    assert (block.n_scans, block.n_beams) == (2, 3)
    np.testing.assert_allclose(np.degrees(block.angles), [-90, 0, 90], atol=1e-6)
    np.testing.assert_allclose(np.degrees(block.tilt), [0, -30], atol=1e-4)
    np.testing.assert_allclose(block.ranges, 1.0, atol=1e-6)
    assert block.pose is None and block.meta["pose_file"] is None
    robot = scan_to_robot(block.ranges, block.angles, 0.0, block.tilt, THREEDTK_MOUNT)
    # ahead and 30° down: forward c, below s
    np.testing.assert_allclose(robot[1, 1], [c / 100, 0, -s / 100], atol=1e-6)
    np.testing.assert_allclose(robot[0, 0], [0, -1, 0], atol=1e-9)  # first beam is on the right


def test_frame_change_round_trip_and_handedness() -> None:
    pts = np.random.default_rng(3).normal(0, 500, (50, 3))
    np.testing.assert_allclose(robot_to_threedtk(threedtk_to_robot(pts)), pts, atol=1e-9)
    # forward, left, up in the robot frame are z, -x, y in 3DTK
    np.testing.assert_allclose(
        robot_to_threedtk(np.eye(3)), [[0, 0, 100], [-100, 0, 0], [0, 100, 0]], atol=1e-12
    )


def _synthetic_nod(n_lines: int = 40, n_beams: int = 361, seed: int = 0) -> ScanBlock:
    gen = np.random.default_rng(seed)
    ranges = gen.uniform(0.2, 30.0, (n_lines, n_beams))
    ranges[gen.random(ranges.shape) < 0.05] = np.nan
    return ScanBlock(
        t=np.arange(n_lines) / 37.5,
        ranges=ranges,
        angles=np.deg2rad(np.linspace(-90, 90, n_beams)),
        pan=np.zeros(n_lines),
        tilt=np.deg2rad(np.linspace(-48.7, 67.6, n_lines)),
    )


def test_uos_writer_reader_round_trip(tmp_path: Path) -> None:
    block = _synthetic_nod()
    save_3dtk_scan(tmp_path / "scan007.3d", block)
    back = load_3dtk_scan(tmp_path / "scan007.3d")
    assert back.ranges.shape == block.ranges.shape
    np.testing.assert_array_equal(np.isnan(back.ranges), np.isnan(block.ranges))
    np.testing.assert_allclose(back.ranges, block.ranges, atol=1e-6, equal_nan=True)
    np.testing.assert_allclose(back.tilt, block.tilt, atol=1e-6)
    np.testing.assert_allclose(back.angles, block.angles, atol=1e-12)
    assert back.meta["n_no_return"] == int(np.isnan(block.ranges).sum())


@settings(max_examples=25, deadline=None)
@given(
    st.integers(2, 12),
    st.sampled_from([(91, 2.0), (181, 1.0), (361, 0.5), (46, 2.0)]),
    st.integers(0, 2**32 - 1),
)
def test_uos_round_trip_property(n_lines: int, layout: tuple[int, float], seed: int) -> None:
    import tempfile

    n_beams, step = layout
    gen = np.random.default_rng(seed)
    ranges = gen.uniform(0.05, 32.0, (n_lines, n_beams))
    ranges[gen.random(ranges.shape) < 0.1] = np.nan
    first = -step * (n_beams - 1) / 2
    block = ScanBlock(
        t=np.arange(n_lines) / 37.5,
        ranges=ranges,
        angles=np.deg2rad(first + step * np.arange(n_beams)),
        pan=np.zeros(n_lines),
        tilt=np.sort(gen.uniform(-1.2, 1.2, n_lines)),
    )
    with tempfile.TemporaryDirectory() as tmp:
        back = load_3dtk_scan(save_3dtk_scan(Path(tmp) / "s.3d", block))
    np.testing.assert_array_equal(np.isnan(back.ranges), np.isnan(ranges))
    np.testing.assert_allclose(back.ranges, ranges, atol=1e-6, equal_nan=True)
    np.testing.assert_allclose(back.tilt, block.tilt, atol=1e-6)
    np.testing.assert_allclose(back.angles, block.angles, atol=1e-9)


def test_uos_reads_pose_beside_the_scan(tmp_path: Path) -> None:
    save_3dtk_scan(tmp_path / "scan001.3d", _synthetic_nod(6, 91))
    (tmp_path / "scan001.pose").write_text("-3.1 -7.5 156.9\n1.36 -0.85 -0.56\n")
    block = load_3dtk_scan(tmp_path / "scan001.3d")
    assert block.pose.shape == (6, 6)
    np.testing.assert_allclose(block.pose[:, :3], [[1.569, 0.031, -0.075]] * 6, atol=1e-12)
    assert load_3dtk_scan(tmp_path / "scan001.3d", pose=False).pose is None


def test_pose_from_3dtk_moves_points_like_3dtk() -> None:
    # oracle: 3DTK's own p' = Rx·Ry·Rz·p + t (its EulerToMatrix4) in its frame, against eq. (5)
    gen = np.random.default_rng(8)
    for _ in range(20):
        t_cm = gen.normal(0, 300, 3)
        e_deg = gen.uniform(-40, 40, 3)
        rx, ry, rz = np.deg2rad(e_deg)
        rot_x = np.array([[1, 0, 0], [0, np.cos(rx), -np.sin(rx)], [0, np.sin(rx), np.cos(rx)]])
        rot_y = np.array([[np.cos(ry), 0, np.sin(ry)], [0, 1, 0], [-np.sin(ry), 0, np.cos(ry)]])
        rot_z = np.array([[np.cos(rz), -np.sin(rz), 0], [np.sin(rz), np.cos(rz), 0], [0, 0, 1]])
        pts = gen.normal(0, 500, (30, 3))
        moved = pts @ (rot_x @ rot_y @ rot_z).T + t_cm
        pose = pose_from_3dtk(t_cm, e_deg)
        ours = robot_to_world(threedtk_to_robot(pts), pose)
        np.testing.assert_allclose(ours, threedtk_to_robot(moved), atol=1e-9)
    np.testing.assert_allclose(pose_from_3dtk([0, 0, 0], [0, 0, 0]), np.zeros(6), atol=1e-15)
    # turning about 3DTK's up axis is a heading change; its sign follows the handedness flip
    pose = pose_from_3dtk([0, 0, 100], [0, 10, 0])
    np.testing.assert_allclose(pose, [1, 0, 0, math.radians(-10), 0, 0], atol=1e-12)
    assert pose_matrix(pose).shape == (4, 4)


def test_uos_errors_name_file_and_line(tmp_path: Path) -> None:
    bad = tmp_path / "scan000.3d"
    bad.write_text("1 2 3\n4 5\n")
    with pytest.raises(
        ThreeDTKError, match=r"scan000\.3d:2: a uos point is 3 numbers 'x y z' in cm, got '4 5'"
    ):
        load_3dtk_scan(bad)
    bad.write_text("1 2 3\n4 five 6\n")
    with pytest.raises(ThreeDTKError, match=r"scan000\.3d:2: .*got '4 five 6'"):
        load_3dtk_scan(bad)
    bad.write_text("")
    with pytest.raises(ThreeDTKError, match="empty 3DTK scan"):
        load_3dtk_scan(bad)
    # a line that is not planar with the tilt axis: not a nodding scan
    bad.write_text("100 0 0\n0 0 100\n-100 30 30\n100 0 0\n0 0 100\n-100 0 0\n")
    with pytest.raises(
        ThreeDTKError, match=r"off its scan line's plane .*not a nodding 2D scan with 3 beams"
    ):
        load_3dtk_scan(bad)
    bad.write_text("100 0 0\n0 0 100\n-100 0 0\n100 0 0\n-100 0 0\n")
    with pytest.raises(ThreeDTKError, match="scan line 1 has 2 points, the first has 3"):
        load_3dtk_scan(bad)
    (tmp_path / "bad.pose").write_text("1 2 3\n4 5\n")
    with pytest.raises(ThreeDTKError, match="a 3DTK pose is 6 numbers 'x y z rx ry rz', got 5"):
        load_3dtk_pose(tmp_path / "bad.pose")


# -- 3DTK: the shared recordings -------------------------------------------------------------------
@needs_uos
@pytest.mark.parametrize("name", ["scan000", "scan001", "scan002"])
def test_survey_path_rebuilds_3dtk_points_within_1mm(name: str) -> None:
    path = UOS_DIR / f"{name}.3d"
    original = np.loadtxt(path)
    block = load_3dtk_scan(path)
    assert (block.n_scans, block.n_beams) == (226, 360)
    np.testing.assert_allclose(np.degrees(block.angles), -90 + 0.5 * np.arange(360), atol=1e-9)
    assert block.tilt[0] < 0 < block.tilt[-1]  # the nod starts looking down
    # rebuild from (tilt, beam, range): no-return readings at their raw code along the beam
    rho = np.where(np.isnan(block.ranges), block.codes / 1000.0, block.ranges)
    robot = scan_to_robot(rho, block.angles, block.pan, block.tilt, THREEDTK_MOUNT)
    rebuilt = robot_to_threedtk(robot).reshape(-1, 3)
    err_m = np.linalg.norm(rebuilt - original, axis=1) / 100.0
    assert err_m.max() < 1e-3
    # every LMS mm-mode special code (>= 32759 mm) and nothing else is NaN
    np.testing.assert_array_equal(
        np.isnan(block.ranges).ravel(), np.linalg.norm(original, axis=1) >= 3275.85
    )


@needs_uos
def test_3dtk_poses_are_the_drive_forward() -> None:
    p1 = load_3dtk_scan(UOS_DIR / "scan001.3d").pose[0]
    p2 = load_3dtk_scan(UOS_DIR / "scan002.3d").pose[0]
    assert 1.5 < p1[0] < 1.6 and 3.3 < p2[0] < 3.4  # ~1.6 m per scan along +z (our +x)
    assert np.abs(p2[3:]).max() < math.radians(2)


# -- CARMEN ----------------------------------------------------------------------------------------
def _flaser(ranges, pose, odom, t) -> str:
    rs = " ".join(f"{r:.2f}" for r in ranges)
    return (
        f"FLASER {len(ranges)} {rs} {pose[0]} {pose[1]} {pose[2]} {odom[0]} {odom[1]} {odom[2]} "
        f"{t} pippo {t + 0.001}\n"
    )


def _write_log(path: Path, lines: list[str], *, gz: bool) -> Path:
    head = "# CARMEN Logfile\nPARAM robot_frontlaser_offset 0.0 nohost 0\nODOM 0 0 0 0 0 0 0.1 pippo 0.1\n"
    text = head + "".join(ln + "NEFF 1\nODOM 0 0 0 0 0 0 1 pippo 1\n" for ln in lines)
    if gz:
        with gzip.open(path, "wt") as fh:
            fh.write(text)
    else:
        path.write_text(text)
    return path


@pytest.mark.parametrize("gz", [False, True])
def test_carmen_known_answer(tmp_path: Path, gz: bool) -> None:
    r0 = np.full(180, 2.5)
    r0[10] = 81.83  # LMS cm-mode code: no return
    r1 = np.linspace(0.5, 10, 180)
    lines = [
        _flaser(r0, (1.0, 2.0, 0.5), (9, 9, 9), 10.0),
        _flaser(r1, (1.5, 2.5, -0.5), (8, 8, 8), 10.2),
    ]
    block = load_carmen_log(_write_log(tmp_path / "a.log.gz", lines, gz=gz))
    assert (block.n_scans, block.n_beams) == (2, 180)
    np.testing.assert_allclose(block.t, [10.0, 10.2])
    np.testing.assert_allclose(block.pose[0], [1, 2, 0, 0.5, 0, 0])
    np.testing.assert_allclose(np.degrees(block.angles[[0, 1, -1]]), [-90, -89, 89])
    assert np.isnan(block.ranges[0, 10]) and np.isfinite(block.ranges[0, 11])
    assert block.codes[0, 10] == 8183
    np.testing.assert_allclose(block.ranges[1], np.round(r1, 2))
    odom = load_carmen_log(tmp_path / "a.log.gz", pose_fields="odom")
    np.testing.assert_allclose(odom.pose[1], [8, 8, 0, 8, 0, 0])
    assert load_carmen_log(tmp_path / "a.log.gz", 1).n_scans == 1


def test_carmen_detects_the_loggers_max_range_and_repairs_time(tmp_path: Path) -> None:
    gen = np.random.default_rng(2)
    lines = []
    for i in range(20):
        r = gen.uniform(0.3, 30, 361)
        r[gen.random(361) < 0.1] = 50.0  # the logger's "no return"
        lines.append(_flaser(r, (0, 0, 0), (0, 0, 0), 1.0 if i < 5 else float(i)))
    block = load_carmen_log(_write_log(tmp_path / "b.log", lines, gz=False))
    assert np.nanmax(block.ranges) < 30.0
    assert block.meta["no_return_threshold_m"] == pytest.approx(49.94)
    assert (np.diff(block.t) > 0).all() and block.meta["timestamps_repaired"] == 4
    np.testing.assert_allclose(np.degrees(block.angles[[0, -1]]), [-90, 90])
    kept = load_carmen_log(tmp_path / "b.log", max_range=60.0)
    assert np.nanmax(kept.ranges) == 50.0


def test_carmen_angles_and_errors(tmp_path: Path) -> None:
    np.testing.assert_allclose(np.degrees(carmen_angles(360))[[0, -1]], [-90, 89.5])
    np.testing.assert_allclose(np.degrees(carmen_angles(181))[[0, -1]], [-90, 90])
    np.testing.assert_allclose(np.degrees(carmen_angles(100, 1.8))[-1], 88.2)
    with pytest.raises(CarmenError, match="CARMEN laser with 100 beams: unknown layout"):
        carmen_angles(100)
    log = tmp_path / "c.log"
    log.write_text("FLASER 3 1 2 3 0 0 0 0 0 0 5.0 host\n")
    with pytest.raises(
        CarmenError, match=r"c\.log:1: FLASER with 3 beams needs 14 fields .* got 13"
    ):
        load_carmen_log(log)
    log.write_text(
        "FLASER 180 "
        + "1 " * 180
        + "0 0 0 0 0 0 1 h 1\nFLASER 181 "
        + "1 " * 181
        + "0 0 0 0 0 0 2 h 2\n"
    )
    with pytest.raises(CarmenError, match=r"c\.log:2: FLASER has 181 beams, earlier scans 180"):
        load_carmen_log(log)
    log.write_text("ODOM 0 0 0 0 0 0 1 h 1\n")
    with pytest.raises(CarmenError, match="no FLASER lines"):
        load_carmen_log(log)
    with pytest.raises(CarmenError, match="pose_fields must be 'laser' or 'odom', got 'gps'"):
        load_carmen_log(log, pose_fields="gps")


ONE_DEGREE = math.radians(1.0)


def _robotlaser(
    ranges, laser, robot, t, *, start=-math.pi / 2, res=ONE_DEGREE, max_range=50.0
) -> str:
    rs = " ".join(f"{r:.2f}" for r in ranges)
    return (
        f"ROBOTLASER1 0 {start} {math.pi} {res} {max_range} 0.01 0 {len(ranges)} {rs} 2 0.5 0.6 "
        f"{laser[0]} {laser[1]} {laser[2]} {robot[0]} {robot[1]} {robot[2]} 0.1 0.0 0.5 0.5 1.0 "
        f"{t} nohost {t + 0.01}\n"
    )


def test_carmen_robotlaser1_takes_angles_and_max_range_from_the_line(tmp_path: Path) -> None:
    r = np.linspace(0.5, 10.0, 91)
    r[3] = 50.0  # at the stated maximum range: no return
    lines = [
        _robotlaser(
            r, (1.0, 2.0, 0.3), (0.9, 2.0, 0.3), 5.0, start=-math.pi / 4, res=math.radians(1.0)
        ),
        _robotlaser(
            r, (1.5, 2.0, 0.3), (1.4, 2.0, 0.3), 5.5, start=-math.pi / 4, res=math.radians(1.0)
        ),
    ]
    log = _write_log(tmp_path / "r.log", lines, gz=False)
    block = load_carmen_log(log, message="ROBOTLASER1")
    assert (block.n_scans, block.n_beams) == (2, 91)
    np.testing.assert_allclose(np.degrees(block.angles[[0, -1]]), [-45.0, 45.0], atol=1e-9)
    assert np.isnan(block.ranges[0, 3]) and block.meta["no_return_threshold_m"] == 50.0
    assert block.meta["angles_assumed"] is False
    np.testing.assert_allclose(block.t, [5.0, 5.5])
    np.testing.assert_allclose(block.pose[1, [0, 1, 3]], [1.5, 2.0, 0.3])
    robot = load_carmen_log(log, message="ROBOTLASER1", pose_fields="odom")
    np.testing.assert_allclose(robot.pose[1, [0, 1, 3]], [1.4, 2.0, 0.3])
    # the FLASER reader ignores these lines, and a cut line is an error naming it
    with pytest.raises(CarmenError, match="no FLASER lines"):
        load_carmen_log(log)
    (tmp_path / "cut.log").write_text(lines[0].rsplit(" ", 3)[0] + "\n")
    with pytest.raises(
        CarmenError,
        match=r"cut\.log:1: ROBOTLASER1 with 91 beams and 2 remissions needs 117 fields, got 114",
    ):
        load_carmen_log(tmp_path / "cut.log", message="ROBOTLASER1")


@settings(max_examples=30, deadline=None)
@given(
    st.integers(1, 6),
    st.sampled_from([180, 181, 360, 361]),
    st.integers(0, 2**32 - 1),
)
def test_carmen_parser_round_trip_property(n_scans: int, n_beams: int, seed: int) -> None:
    import tempfile

    gen = np.random.default_rng(seed)
    ranges = np.round(gen.uniform(0.1, 40.0, (n_scans, n_beams)), 2)
    poses = gen.normal(0, 10, (n_scans, 3))
    times = np.cumsum(gen.uniform(0.01, 1.0, n_scans)) + 1000.0
    lines = [_flaser(ranges[i], poses[i], poses[i] * 0, times[i]) for i in range(n_scans)]
    with tempfile.TemporaryDirectory() as tmp:
        block = load_carmen_log(_write_log(Path(tmp) / "p.log", lines, gz=False), max_range=90.0)
    np.testing.assert_allclose(block.ranges, ranges)
    np.testing.assert_allclose(block.pose[:, [0, 1, 3]], poses)
    np.testing.assert_allclose(block.t, times)


@needs_carmen
def test_carmen_shared_logs() -> None:
    intel = load_carmen_log(CARMEN_DIR / "intel-corrected.log.gz")
    assert (intel.n_scans, intel.n_beams) == (910, 180)
    assert (np.diff(intel.t) > 0).all()
    assert not (intel.ranges >= 81.83).any()
    csail = load_carmen_log(CARMEN_DIR / "csail-corrected.log.gz", max_scans=50)
    assert (csail.n_scans, csail.n_beams) == (50, 361)
    # the FLASER pose fields, read independently from the first line
    with gzip.open(CARMEN_DIR / "intel-corrected.log.gz", "rt") as fh:
        first = next(ln for ln in fh if ln.startswith("FLASER")).split()
    np.testing.assert_allclose(intel.pose[0, [0, 1, 3]], [float(w) for w in first[182:185]])
    np.testing.assert_allclose(intel.ranges[0][:5], [float(w) for w in first[2:7]])


# -- the command and the URL sources ---------------------------------------------------------------
def test_import_command_joins_3dtk_scans(tmp_path: Path, capsys) -> None:
    for k in range(2):
        save_3dtk_scan(tmp_path / f"scan00{k}.3d", _synthetic_nod(8, 91, seed=k))
    out = tmp_path / "nod.npz"
    args = [
        "import",
        "--format",
        "3dtk",
        str(tmp_path / "scan000.3d"),
        str(tmp_path / "scan001.3d"),
    ]
    assert main([*args, "--out", str(out)]) == 0
    assert "16 scans x 91 beams from 2 3dtk file(s)" in capsys.readouterr().out
    block = load_range_log(out)
    assert block.n_scans == 16 and (np.diff(block.t) > 0).all()
    assert block.meta["scans_per_source"] == [8, 8]


def test_import_command_carmen_and_errors(tmp_path: Path, capsys) -> None:
    lines = [_flaser(np.full(361, 3.0), (0, 0, 0), (0, 0, 0), float(i)) for i in range(5)]
    log = _write_log(tmp_path / "x.log", lines, gz=True)
    assert (
        main(
            ["import", "-f", "carmen", str(log), "--max-scans", "3", "-o", str(tmp_path / "x.npz")]
        )
        == 0
    )
    assert load_range_log(tmp_path / "x.npz").n_scans == 3
    assert main(["import", "-f", "carmen", str(log), "-o", str(tmp_path / "x.ply")]) == 2
    assert "a range log must end in .npz" in capsys.readouterr().err
    assert (
        main(["import", "-f", "carmen", str(tmp_path / "none.log"), "-o", str(tmp_path / "y.npz")])
        == 2
    )
    assert "no such file" in capsys.readouterr().err


def test_url_sources(tmp_path: Path) -> None:
    save_3dtk_scan(tmp_path / "scan000.3d", _synthetic_nod(10, 91))
    with open_source(f"uos://{tmp_path / 'scan000.3d'}?scans=4") as stream:
        sizes = [b.n_scans for b in stream]
    assert sizes == [4, 4, 2]
    lines = [_flaser(np.full(180, 3.0), (0, 0, 0), (0, 0, 0), float(i)) for i in range(5)]
    log = _write_log(tmp_path / "x.log", lines, gz=False)
    with open_source(f"carmen://{log}?max_scans=4&scans=2") as stream:
        assert [b.n_scans for b in stream] == [2, 2]
