"""ROS bags as real robots record them: LaserScan and other topics (a log) but no JointState.
rosbags reads `messages(connections=[])` as every topic, so the import used to deserialize the
log as a JointState (AttributeError); the tilt then comes from /tf_static, /tf, or is given."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from drivers.recording import RecordingError, import_bag, read_recording
from drivers.url import open_source
from workbench.app.cli import main
from workbench.scan import ScanBlock

N_SCANS = 6


def _typestore(ros1: bool):
    from rosbags.typesys import Stores, get_types_from_msg, get_typestore

    ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
    if "tf2_msgs/msg/TFMessage" not in ts.types:  # (not in the noetic store)
        ts.register(
            get_types_from_msg(
                "geometry_msgs/TransformStamped[] transforms", "tf2_msgs/msg/TFMessage"
            )
        )
    return ts


def write_bag(path: Path, *, ros1: bool, tf: str | None = None, pitch: float = 0.0) -> np.ndarray:
    """LaserScan on /scan (frame 'laser'), a log topic, and with `tf` ('static' or 'dynamic')
    the laser's transform from 'base_link' pitched by `pitch` (rad, REP 103: positive looks
    down; the dynamic one grows to 2 × pitch over the scans)."""
    ts = _typestore(ros1)
    T = ts.types["builtin_interfaces/msg/Time"]
    H = ts.types["std_msgs/msg/Header"]
    LS = ts.types["sensor_msgs/msg/LaserScan"]
    gm = "geometry_msgs/msg/"
    TS, TR = ts.types[gm + "TransformStamped"], ts.types[gm + "Transform"]
    V, Q = ts.types[gm + "Vector3"], ts.types[gm + "Quaternion"]
    TF = ts.types["tf2_msgs/msg/TFMessage"]

    def stamp(t: float):
        return T(sec=int(t), nanosec=round((t % 1) * 1e9))

    def header(t: float, frame: str):
        if ros1:
            return H(seq=0, stamp=stamp(t), frame_id=frame)
        return H(stamp=stamp(t), frame_id=frame)

    if ros1:
        from rosbags.rosbag1 import Writer

        Log, log_type = ts.types["rosgraph_msgs/msg/Log"], "rosgraph_msgs/msg/Log"
        ser = ts.serialize_ros1
        writer = Writer(path)
    else:
        from rosbags.rosbag2 import Writer

        Log, log_type = ts.types["rcl_interfaces/msg/Log"], "rcl_interfaces/msg/Log"
        ser = ts.serialize_cdr
        writer = Writer(path, version=8)

    def log(t: float):
        common = {
            "level": 2,
            "name": "node",
            "msg": "hello",
            "file": "f",
            "function": "g",
            "line": 1,
        }
        if ros1:
            return Log(header=header(t, ""), topics=[], **common)
        return Log(stamp=stamp(t), **common)

    def transform(t: float, p: float):
        q = Q(x=0.0, y=math.sin(p / 2), z=0.0, w=math.cos(p / 2))
        tr = TR(translation=V(x=0.1, y=0.0, z=0.5), rotation=q)
        return TF(
            transforms=[TS(header=header(t, "base_link"), child_frame_id="laser", transform=tr)]
        )

    ranges = np.random.default_rng(3).uniform(1.0, 9.0, (N_SCANS, 181)).astype(np.float32)
    with writer:
        cs = writer.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=ts)
        cl = writer.add_connection("/rosout", log_type, typestore=ts)
        if tf == "static":
            ct = writer.add_connection("/tf_static", "tf2_msgs/msg/TFMessage", typestore=ts)
            writer.write(ct, int(99e9), ser(transform(99.0, pitch), "tf2_msgs/msg/TFMessage"))
        elif tf == "dynamic":
            ct = writer.add_connection("/tf", "tf2_msgs/msg/TFMessage", typestore=ts)
            for k in range(N_SCANS):  # the pitch from pitch to 2 pitch, at the scans' stamps
                t, p = 100.0 + 0.1 * k, pitch * (1 + k / (N_SCANS - 1))
                writer.write(ct, int(t * 1e9), ser(transform(t, p), "tf2_msgs/msg/TFMessage"))
        for k in range(N_SCANS):
            t = 100.0 + 0.1 * k
            writer.write(cl, int(t * 1e9) - 1, ser(log(t), log_type))
            msg = LS(
                header=header(t, "laser"), angle_min=-np.pi / 2, angle_max=np.pi / 2,
                angle_increment=np.pi / 180, time_increment=1 / 75 / 360, scan_time=1 / 75,
                range_min=0.1, range_max=80.0, ranges=ranges[k], intensities=np.zeros(0, np.float32),
            )  # fmt: skip
            writer.write(cs, int(t * 1e9), ser(msg, "sensor_msgs/msg/LaserScan"))
    return ranges


def _path(tmp_path: Path, ros1: bool) -> Path:
    return tmp_path / ("scans.bag" if ros1 else "scans_bag")


@pytest.mark.parametrize("ros1", [True, False], ids=["ros1", "ros2"])
def test_bag_without_jointstate_imports_with_tilt_zero(tmp_path, ros1, caplog) -> None:
    path = _path(tmp_path, ros1)
    ranges = write_bag(path, ros1=ros1)
    got = ScanBlock.concat(list(import_bag(path)))
    assert got.n_scans == N_SCANS
    np.testing.assert_array_equal(got.ranges, ranges.astype(np.float64))
    np.testing.assert_array_equal(got.tilt, 0.0)
    np.testing.assert_array_equal(got.pan, 0.0)
    assert "no JointState and no tf" in caplog.text


@pytest.mark.parametrize("ros1", [True, False], ids=["ros1", "ros2"])
def test_bag_tilt_from_tf_static_and_tf(tmp_path, ros1) -> None:
    """REP 103 pitch +0.2 rad (looking down) is the workbench's tilt −0.2 rad."""
    static = _path(tmp_path, ros1)
    write_bag(static, ros1=ros1, tf="static", pitch=0.2)
    got = ScanBlock.concat(list(read_recording(static)))
    np.testing.assert_allclose(got.tilt, -0.2, atol=1e-9)
    dynamic = tmp_path / ("dyn.bag" if ros1 else "dyn_bag")
    write_bag(dynamic, ros1=ros1, tf="dynamic", pitch=0.1)
    got = ScanBlock.concat(list(read_recording(dynamic)))
    np.testing.assert_allclose(got.tilt, -0.1 * (1 + np.arange(N_SCANS) / (N_SCANS - 1)), atol=1e-9)


@pytest.mark.parametrize("ros1", [True, False], ids=["ros1", "ros2"])
def test_bag_fixed_tilt_by_url_and_map_input_bag(tmp_path, ros1) -> None:
    path = _path(tmp_path, ros1)
    write_bag(path, ros1=ros1)
    with open_source(f"replay://{path}?tilt_deg=-10") as blocks:
        got = ScanBlock.concat(list(blocks))
    np.testing.assert_allclose(got.tilt, math.radians(-10), atol=1e-12)
    with pytest.raises(RecordingError, match=r"unknown option pan \(known: tilt_deg\)"):
        with open_source(f"replay://{path}?pan=1") as blocks:
            pass
    for source in (str(path), f"replay://{path}?tilt_deg=-20"):
        run = tmp_path / f"run-{len(source)}"
        assert main(["map", "--input", source, "--out", str(run), "-f", "none"]) == 0
        assert (run / "map.npz").stat().st_size > 0
    assert main(["replay", str(path)]) == 0
