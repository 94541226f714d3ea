"""MCAP recordings: round trips, files cut anywhere, kill -9 of a recorder, ROS 1/2 bag import."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from drivers.lms2xx.client import LMS2xx
from drivers.lms2xx.timing import beam_layout
from drivers.lms2xx.virtual import VirtualLMS291
from drivers.recording import Recorder, RecordingError, import_bag, read_recording
from drivers.url import open_source
from tests.conftest import REPO, make_block
from workbench.scan import ScanBlock

LAYOUT = beam_layout(180, 0.5)


def record_from_device(path: Path, n: int, **rec_kw: object) -> list[ScanBlock]:
    live = []
    with VirtualLMS291(paced=False, seed=5) as dev:
        port = dev.serve_pty()
        with LMS2xx(port, baud=500000) as lms, Recorder(path, joint_states=False, **rec_kw) as rec:
            for block in lms.stream(n):
                rec.write(block, telegram=lms.last_telegram, measuring_mode=lms.measuring_mode)
                live.append(block)
    return live


def test_telegrams_replay_exactly(tmp_path: Path) -> None:
    live = ScanBlock.concat(record_from_device(tmp_path / "run.mcap", 60))
    back = list(read_recording(tmp_path / "run.mcap"))
    got = ScanBlock.concat(back)
    for field in ("t", "ranges", "codes", "angles", "beam_time", "pan", "tilt"):
        np.testing.assert_array_equal(getattr(got, field), getattr(live, field), err_msg=field)
    assert [b.meta["scan_index"] for b in back] == list(range(60))
    with open_source(f"replay://{tmp_path / 'run.mcap'}") as scans:
        assert sum(b.n_scans for b in scans) == 60
    with open_source(str(tmp_path / "run.mcap")) as scans:  # a bare .mcap path works too
        assert sum(b.n_scans for b in scans) == 60


def test_replay_needs_no_pyserial(tmp_path: Path) -> None:
    live = ScanBlock.concat(record_from_device(tmp_path / "run.mcap", 5))
    code = (
        "import sys; sys.modules['serial'] = None  # any `import serial` now fails\n"
        "from drivers.url import open_source\n"
        f"with open_source('replay://{tmp_path / 'run.mcap'}') as scans:\n"
        "    blocks = list(scans)\n"
        "print(sum(b.n_scans for b in blocks), float(sum(b.ranges[0, 100] for b in blocks)))\n"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], cwd=REPO, capture_output=True, text=True, check=True
    )
    n, total = out.stdout.split()
    assert int(n) == 5 and float(total) == pytest.approx(float(live.ranges[:, 100].sum()))


def test_a_file_cut_anywhere_replays_a_prefix(tmp_path: Path) -> None:
    full = tmp_path / "run.mcap"
    live = record_from_device(full, 80, chunk_size=8 * 1024)
    data = full.read_bytes()
    cut = tmp_path / "cut.mcap"
    counts = []
    for k in np.linspace(0, len(data), 23).astype(int):
        cut.write_bytes(data[:k])
        back = list(read_recording(cut))
        counts.append(len(back))
        for a, b in zip(back, live, strict=False):  # exactly the first scans, nothing else
            np.testing.assert_array_equal(a.codes, b.codes)
            assert a.t[0] == b.t[0]
    assert counts == sorted(counts) and counts[0] == 0 and counts[-1] == 80
    assert len(set(counts)) > 5  # the chunks really are small


def test_kill_9_of_a_recorder_then_replay(tmp_path: Path) -> None:
    out = tmp_path / "killed.mcap"
    with VirtualLMS291(paced=True) as dev:
        port = dev.serve_pty()
        env = {**os.environ, "PYTHONPATH": str(REPO)}
        proc = subprocess.Popen(
            [
                sys.executable,
                "-m",
                "workbench.app.cli",
                "record",
                "--port",
                port,
                "--baud",
                "500000",
                "--out",
                str(out),
            ],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            env=env,
        )
        try:
            seen = 0
            deadline = time.monotonic() + 60
            while seen < 25 and time.monotonic() < deadline:  # flushed scans become readable
                time.sleep(0.2)
                if out.exists():
                    seen = len(list(read_recording(out)))
                assert proc.poll() is None, proc.stderr.read().decode() if proc.stderr else ""
            proc.send_signal(signal.SIGKILL)
            proc.wait(timeout=10)
        finally:
            if proc.poll() is None:
                proc.kill()
        back = list(read_recording(out))
        assert len(back) >= seen >= 25  # nothing flushed before the kill is lost
        idx = [b.meta["scan_index"] for b in back]
        assert idx == list(range(len(back)))
        for b in back:
            np.testing.assert_array_equal(b.codes[0], dev.sent_words(b.meta["scan_index"]))
            assert b.t[0] == b.meta["scan_index"] * LAYOUT.scan_period


def test_flusher_makes_scans_readable_while_recording(tmp_path: Path) -> None:
    path = tmp_path / "live.mcap"
    rec = Recorder(path, flush_interval=0.2)
    try:
        rec.write(make_block(4, 361, seed=1))
        deadline = time.monotonic() + 10
        n = 0
        while n < 4 and time.monotonic() < deadline:
            time.sleep(0.05)
            n = len(list(read_recording(path)))
        assert n == 4
    finally:
        rec.close()


def test_source_without_telegrams_round_trips_through_laserscan(tmp_path: Path) -> None:
    block = make_block(5, 361, seed=3, full=True)
    path = tmp_path / "sim.mcap"
    with Recorder(path) as rec:
        rec.write(block)
    got = ScanBlock.concat(list(read_recording(path)))
    np.testing.assert_allclose(got.t, block.t, atol=1e-9)
    np.testing.assert_array_equal(got.ranges, block.ranges.astype(np.float32).astype(np.float64))
    np.testing.assert_allclose(got.angles, block.angles, atol=1e-6)
    np.testing.assert_array_equal(got.pan, block.pan)
    np.testing.assert_array_equal(got.tilt, block.tilt)
    np.testing.assert_allclose(got.pose, block.pose, atol=1e-12)


def test_recorder_never_overwrites_and_names_the_file(tmp_path: Path) -> None:
    path = tmp_path / "a.mcap"
    path.write_bytes(b"precious")
    with pytest.raises(
        RecordingError, match=r"a.mcap: exists already; a recording is never overwritten"
    ):
        Recorder(path)
    assert path.read_bytes() == b"precious"
    with pytest.raises(RecordingError, match=r"a recording is an .mcap file"):
        Recorder(tmp_path / "a.bag")
    with pytest.raises(RecordingError, match=r"nothing.mcap: no such recording"):
        list(read_recording(tmp_path / "nothing.mcap"))
    (tmp_path / "x.txt").write_text("x")
    with pytest.raises(RecordingError, match=r"x.txt: not a recording"):
        list(read_recording(tmp_path / "x.txt"))


# -- ROS bags -------------------------------------------------------------------------------


def _write_bag(path: Path, ros1: bool) -> np.ndarray:
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    T = ts.types["builtin_interfaces/msg/Time"]
    H = ts.types["std_msgs/msg/Header"]
    LS = ts.types["sensor_msgs/msg/LaserScan"]
    JS = ts.types["sensor_msgs/msg/JointState"]
    gen = np.random.default_rng(11)
    ranges = gen.uniform(0.5, 9.0, (4, 181)).astype(np.float32)
    ranges[:, 5] = np.inf
    ranges[:, 6] = 0.01  # below range_min
    if ros1:
        from rosbags.rosbag1 import Writer

        def header(t: float) -> object:
            return H(seq=0, stamp=T(sec=int(t), nanosec=round((t % 1) * 1e9)), frame_id="laser")

        ser = ts.serialize_ros1
        writer = Writer(path)
    else:
        from rosbags.rosbag2 import Writer

        def header(t: float) -> object:
            return H(stamp=T(sec=int(t), nanosec=round((t % 1) * 1e9)), frame_id="laser")

        ser = ts.serialize_cdr
        writer = Writer(path, version=8)
    with writer:
        cs = writer.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=ts)
        cj = writer.add_connection("/joint_states", "sensor_msgs/msg/JointState", typestore=ts)
        for k in range(5):  # joints at 0, 0.1, ... 0.4 s: tilt = -0.1 * k
            t = 100.0 + 0.1 * k
            js = JS(
                header=header(t),
                name=["turret_pan", "turret_tilt"],
                position=np.array([0.05 * k, -0.1 * k]),
                velocity=np.zeros(0),
                effort=np.zeros(0),
            )
            writer.write(cj, int(t * 1e9), ser(js, "sensor_msgs/msg/JointState"))
        for k in range(4):
            t = 100.05 + 0.1 * k
            msg = LS(
                header=header(t), angle_min=-np.pi / 2, angle_max=np.pi / 2, angle_increment=np.pi / 180,
                time_increment=1 / 75 / 360, scan_time=1 / 75, range_min=0.1, range_max=80.0,
                ranges=ranges[k], intensities=np.zeros(0, np.float32),
            )  # fmt: skip
            writer.write(cs, int(t * 1e9), ser(msg, "sensor_msgs/msg/LaserScan"))
    return ranges


@pytest.mark.parametrize("ros1", [True, False], ids=["ros1", "ros2"])
def test_bag_import(tmp_path: Path, ros1: bool) -> None:
    path = tmp_path / ("scans.bag" if ros1 else "scans_bag")
    ranges = _write_bag(path, ros1)
    blocks = list(read_recording(path))
    got = ScanBlock.concat(blocks)
    assert got.n_scans == 4 and got.n_beams == 181
    np.testing.assert_allclose(got.t, 100.05 + 0.1 * np.arange(4), atol=1e-6)
    want = ranges.astype(np.float64)
    want[:, 5:7] = np.nan  # inf and below range_min: no return
    np.testing.assert_array_equal(got.ranges, want)
    np.testing.assert_allclose(got.angles[[0, 90, 180]], [-np.pi / 2, 0, np.pi / 2], atol=1e-6)
    # interpolated, and the joint's REP 103 sign (positive looks down) is the workbench's -tilt
    np.testing.assert_allclose(got.tilt, 0.1 * (np.arange(4) + 0.5), atol=1e-6)
    np.testing.assert_allclose(got.pan, 0.05 * (np.arange(4) + 0.5), atol=1e-6)


def test_bag_without_laserscan_lists_its_topics(tmp_path: Path) -> None:
    from rosbags.rosbag1 import Writer
    from rosbags.typesys import Stores, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC)
    path = tmp_path / "empty.bag"
    with Writer(path) as w:
        c = w.add_connection("/chatter", "std_msgs/msg/String", typestore=ts)
        w.write(
            c,
            1,
            ts.serialize_ros1(ts.types["std_msgs/msg/String"](data="hi"), "std_msgs/msg/String"),
        )
    with pytest.raises(
        RecordingError,
        match=r"no sensor_msgs/LaserScan topic \(topics: /chatter \(std_msgs/msg/String\)\)",
    ):
        list(import_bag(path))
