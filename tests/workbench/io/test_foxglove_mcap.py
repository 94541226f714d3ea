"""A run as MCAP for Foxglove and ROS 2: `workbench export RUN --out run.mcap` and `workbench
record --map`, read back channel by channel with the mcap library's ROS 2 (CDR) decoder."""

from __future__ import annotations

import json
from collections import defaultdict
from pathlib import Path

import numpy as np
import pytest

from drivers.recording import read_recording
from workbench.app.cli import main
from workbench.io.mapfile import load_map
from workbench.io.obstacles import obstacle_records
from workbench.io.ply import read_ply
from workbench.rangelog import load_range_log

DRIVE = ["drive", "--seconds", "1.0", "--speed", "0.3", "--via", "inprocess", "--seed", "4"]
ROS_TOPICS = {
    "/lms/scan": "sensor_msgs/msg/LaserScan",
    "/turret/joint_states": "sensor_msgs/msg/JointState",
    "/robot/pose": "geometry_msgs/msg/PoseStamped",
    "/tf": "tf2_msgs/msg/TFMessage",
    "/tf_static": "tf2_msgs/msg/TFMessage",
    "/robot_description": "std_msgs/msg/String",
}
MAP_TOPICS = {
    "/map/cloud": "sensor_msgs/msg/PointCloud2",
    "/map/height": "sensor_msgs/msg/PointCloud2",
    "/map/obstacle_memory": "nav_msgs/msg/OccupancyGrid",
    "/map/obstacles": "visualization_msgs/msg/MarkerArray",
}


def read_channels(path: Path) -> dict[str, list[tuple[str, int, object]]]:
    """{topic: [(schema name, log time, decoded message)]}, every message of the file."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory as Ros2Decoders

    out: dict[str, list[tuple[str, int, object]]] = defaultdict(list)
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[Ros2Decoders()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            out[channel.topic].append((schema.name, message.log_time, decoded))
    return dict(out)


def points(cloud: object) -> dict[str, np.ndarray]:
    """A decoded sensor_msgs/PointCloud2 → {field: (n,) values}, by its PointFields."""
    kinds = {2: "u1", 6: "<u4", 7: "<f4", 8: "<f8"}
    dtype = np.dtype(
        {
            "names": [f.name for f in cloud.fields],
            "formats": [kinds[f.datatype] for f in cloud.fields],
            "offsets": [f.offset for f in cloud.fields],
            "itemsize": cloud.point_step,
        }
    )
    assert not cloud.is_bigendian and cloud.height == 1
    packed = np.frombuffer(bytes(cloud.data), dtype)
    assert len(packed) == cloud.width
    return {name: packed[name].astype(np.float64) for name in dtype.names}


def height_grid(cloud: object, layers: object) -> np.ndarray:
    """The /map/height cell centres back on the grid of `layers` (NaN where no point)."""
    p = points(cloud)
    m = np.floor((p["x"] - layers.origin[0]) / layers.cell).astype(int)
    n = np.floor((p["y"] - layers.origin[1]) / layers.cell).astype(int)
    out = np.full(layers.shape, np.nan)
    out[m, n] = p["z"]
    return out


@pytest.fixture(scope="module")
def drive_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    run = tmp_path_factory.mktemp("fox") / "drive"
    assert main([*DRIVE, "--out", str(run)]) == 0
    return run


def test_export_run_mcap_has_every_channel(drive_run: Path, tmp_path: Path) -> None:
    out = tmp_path / "run.mcap"
    assert main(["export", str(drive_run), "--out", str(out)]) == 0
    channels = read_channels(out)
    assert {t: msgs[0][0] for t, msgs in channels.items()} == {**ROS_TOPICS, **MAP_TOPICS}

    block = load_range_log(drive_run / "scans.npz")
    manifest = json.loads((drive_run / "manifest.json").read_text())
    scans = [m for _, _, m in channels["/lms/scan"]]
    assert len(scans) == block.n_scans == len(channels["/tf"])
    np.testing.assert_allclose([s.time_increment for s in scans], 1 / 54000, rtol=1e-6)
    np.testing.assert_allclose([s.scan_time for s in scans], 2 / 75, rtol=1e-6)
    ns = np.array([s.header.stamp.sec * 10**9 + s.header.stamp.nanosec for s in scans])
    assert abs(ns[0] * 1e-9 - manifest["started"]) < 1e-6  # the run's start, not 1970
    np.testing.assert_allclose((ns - ns[0]) * 1e-9, block.t - block.t[0], atol=1e-9)

    layers = load_map(drive_run / "map.npz")
    ((_, _, height),) = channels["/map/height"]
    ((_, _, memory),) = channels["/map/obstacle_memory"]
    assert height.header.frame_id == "map" == memory.header.frame_id
    want = layers.layers["height"].astype(np.float32).astype(np.float64)
    np.testing.assert_array_equal(height_grid(height, layers), want)
    info = memory.info
    assert (info.width, info.height) == layers.shape
    assert (info.origin.position.x, info.origin.position.y) == tuple(layers.origin)
    assert info.resolution == pytest.approx(layers.cell)
    occupancy = np.asarray(memory.data, np.int8).reshape(info.height, info.width).T
    mem = layers.layers["memory"]
    np.testing.assert_array_equal(occupancy < 0, mem < 0)
    np.testing.assert_array_equal(occupancy > 0, mem > 0)  # Nav2: occupied where memory >= 1

    ((_, _, scene),) = channels["/map/obstacles"]
    records = obstacle_records(layers)
    assert len(records) >= 1
    delete_all, *cubes = scene.markers
    assert delete_all.action == 3
    assert [m.id for m in cubes] == [r["id"] for r in records]
    for cube, rec in zip(cubes, records, strict=True):
        assert cube.type == 1 and cube.header.frame_id == "map"
        x0, y0, x1, y1 = rec["bbox"]
        assert cube.pose.position.x == pytest.approx((x0 + x1) / 2)
        assert cube.scale.y == pytest.approx(y1 - y0)
        assert cube.pose.position.z + cube.scale.z / 2 == pytest.approx(rec["max_height"])

    ((_, _, cloud),) = channels["/map/cloud"]
    ply = read_ply(drive_run / "cloud.ply")
    finite = np.isfinite(ply["x"])
    got = points(cloud)
    assert cloud.width == int(finite.sum()) > 1000
    np.testing.assert_allclose(got["x"], ply["x"][finite], atol=1e-4)
    np.testing.assert_array_equal(got["scan"], ply["scan"][finite])

    # and the file is a recording: it replays into the run's scans
    back = list(read_recording(out))
    np.testing.assert_allclose(np.concatenate([b.t for b in back]), block.t, atol=1e-9)
    np.testing.assert_array_equal(
        np.concatenate([b.ranges for b in back]),
        block.ranges.astype(np.float32).astype(np.float64),
    )
    np.testing.assert_allclose(np.concatenate([b.tilt for b in back]), block.tilt, atol=1e-15)


def test_record_with_map_writes_the_map_channels(tmp_path: Path) -> None:
    out = tmp_path / "rec.mcap"
    url = "sim://configs/scenes/yard.toml?seconds=2&seed=3"
    assert main(["record", "--port", url, "--count", "60", "--map", "--out", str(out)]) == 0
    channels = read_channels(out)
    assert {t: msgs[0][0] for t, msgs in channels.items()} == {**ROS_TOPICS, **MAP_TOPICS}
    assert len(channels["/lms/scan"]) == 60
    heights = [m for _, _, m in channels["/map/height"]]
    assert len(heights) >= 2  # updated while recording (every second of data) and at the end
    stamps = [t for _, t, _ in channels["/map/height"]]
    assert stamps == sorted(stamps)
    scan_log = [t for _, t, _ in channels["/lms/scan"]]
    assert scan_log[0] <= stamps[0] <= stamps[-1] <= scan_log[-1]  # the scans' own clock
    assert len(list(read_recording(out))) == 60
