"""Recordings as ROS tools read them: LaserScan timing, epoch stamps, /tf and the URDF agree with
the workbench's geometry, JointState in the REP 103 sign; old (format /1) files still replay."""

from __future__ import annotations

import time
import xml.etree.ElementTree as ET
from pathlib import Path

import numpy as np
import pytest

from drivers import ros_frames as RF
from drivers.lms2xx.timing import beam_layout
from drivers.recording import Recorder, read_recording
from drivers.url import open_source
from tests.conftest import REPO
from workbench.geometry import Mount, robot_to_world, scan_to_robot
from workbench.scan import ScanBlock

LAYOUT = beam_layout(180, 0.5)
DATA = Path(__file__).resolve().parents[2] / "data"
MOUNT = Mount(d0=0.7, d1=0.03, d2=0.08)


def layout_block(n: int = 4, seed: int = 2) -> ScanBlock:
    gen = np.random.default_rng(seed)
    return ScanBlock(
        t=np.arange(n) * LAYOUT.scan_period,
        ranges=gen.uniform(0.5, 10.0, (n, LAYOUT.n_beams)),
        angles=LAYOUT.angles,
        pan=np.deg2rad(np.linspace(-30, 40, n)),
        tilt=np.deg2rad(np.linspace(-45, 10, n)),
        beam_time=LAYOUT.beam_time,
        pose=np.column_stack(
            [
                gen.uniform(-5, 5, (n, 3)),
                gen.uniform(-np.pi, np.pi, n),
                gen.uniform(-0.2, 0.2, (n, 2)),
            ]
        ),
    )


def read_all(path: Path) -> dict[str, list[tuple[object, object, object]]]:
    """Every message of every channel, decoded by the mcap readers: {topic: [(schema, channel,
    decoded)]}."""
    from mcap.reader import make_reader
    from mcap_ros2.decoder import DecoderFactory

    out: dict[str, list[tuple[object, object, object]]] = {}
    with open(path, "rb") as fh:
        reader = make_reader(fh, decoder_factories=[DecoderFactory()])
        for schema, channel, message, decoded in reader.iter_decoded_messages():
            out.setdefault(channel.topic, []).append((schema, message, decoded))
    return out


@pytest.fixture(scope="module")
def recorded(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, ScanBlock, float]:
    path = tmp_path_factory.mktemp("ros") / "run.mcap"
    block = layout_block()
    started = time.time()
    with Recorder(path, mount=MOUNT) as rec:
        rec.write(block)
    return path, block, started


def test_laserscan_timing_and_epoch_stamps(recorded: tuple[Path, ScanBlock, float]) -> None:
    path, block, started = recorded
    topics = read_all(path)
    assert set(topics) == {
        "/lms/scan",
        "/turret/joint_states",
        "/robot/pose",
        "/tf",
        "/tf_static",
        "/robot_description",
    }
    scans = [d for _, _, d in topics["/lms/scan"]]
    assert len(scans) == 4
    for scan in scans:
        # 0.5° = π/360 rad per beam, one 75 Hz turn per 2π: 1/54000 s; two turns per scan
        assert scan.time_increment == pytest.approx(1 / 54000, rel=1e-6)
        assert scan.scan_time == pytest.approx(2 / 75, rel=1e-6)
        assert scan.header.frame_id == "laser"
    ns = np.array([s.header.stamp.sec * 10**9 + s.header.stamp.nanosec for s in scans])
    assert started - 1 <= ns[0] * 1e-9 <= time.time() + 1  # the recording's start, not 1970
    np.testing.assert_allclose(np.diff(ns) * 1e-9, np.diff(block.t), atol=2e-9)
    poses = [d for _, _, d in topics["/robot/pose"]]
    assert {p.header.frame_id for p in poses} == {"odom"}
    # log times follow the stamps, so Foxglove plays the scans at their own pace
    log = np.array([m.log_time for _, m, _ in topics["/lms/scan"]])
    np.testing.assert_array_equal(log, ns)


def test_joint_states_are_rep103(recorded: tuple[Path, ScanBlock, float]) -> None:
    path, block, _ = recorded
    joints = [d for _, _, d in read_all(path)["/turret/joint_states"]]
    assert [list(j.name) for j in joints] == [["turret_pan_joint", "turret_tilt_joint"]] * 4
    positions = np.array([j.position for j in joints])
    np.testing.assert_array_equal(positions[:, 0], block.pan)
    np.testing.assert_array_equal(positions[:, 1], -block.tilt)  # positive looks down
    assert RF.rep103_tilt(RF.rep103_tilt(-0.7)) == -0.7
    back = ScanBlock.concat(list(read_recording(path)))
    np.testing.assert_array_equal(back.tilt, block.tilt)  # converted back on read
    np.testing.assert_array_equal(back.pan, block.pan)


def _tf_tree(topics: dict) -> list[dict[str, np.ndarray]]:
    static = {}
    for _, _, msg in topics["/tf_static"]:
        for tf in msg.transforms:
            static[tf.child_frame_id] = (tf.header.frame_id, _matrix(tf.transform))
    trees = []
    for _, _, msg in topics["/tf"]:
        tree = dict(static)
        for tf in msg.transforms:
            tree[tf.child_frame_id] = (tf.header.frame_id, _matrix(tf.transform))
        trees.append(tree)
    return trees


def _matrix(transform: object) -> np.ndarray:
    t, q = transform.translation, transform.rotation
    m = np.eye(4)
    m[:3, :3] = RF.matrix_from_quaternion((q.x, q.y, q.z, q.w))
    m[:3, 3] = (t.x, t.y, t.z)
    return m


def _chain(tree: dict, child: str, root: str = "map") -> np.ndarray:
    m = np.eye(4)
    names = []
    while child != root:
        parent, tf = tree[child]
        m = tf @ m
        names.append(child)
        child = parent
    assert names == ["laser", "turret_tilt", "turret_pan", "base_link", "odom"]
    return m


def test_tf_places_the_scans_where_the_geometry_does(
    recorded: tuple[Path, ScanBlock, float],
) -> None:
    path, block, _ = recorded
    topics = read_all(path)
    assert {s.name for s, _, _ in topics["/tf"]} == {"tf2_msgs/msg/TFMessage"}
    trees = _tf_tree(topics)
    assert len(trees) == block.n_scans
    want = robot_to_world(
        scan_to_robot(block.ranges, block.angles, block.pan, block.tilt, MOUNT), block.pose
    )
    for k, tree in enumerate(trees):
        m = _chain(tree, "laser")
        rho = block.ranges[k]
        laser = np.column_stack(
            [rho * np.cos(block.angles), rho * np.sin(block.angles), np.zeros_like(rho)]
        )
        got = laser @ m[:3, :3].T + m[:3, 3]
        np.testing.assert_allclose(got, want[k], atol=1e-9)


def test_urdf_matches_the_mount_and_the_joint_sign(
    recorded: tuple[Path, ScanBlock, float],
) -> None:
    path, block, _ = recorded
    topics = read_all(path)
    (text,) = [d.data for _, _, d in topics["/robot_description"]]
    robot = ET.fromstring(text)
    joints = {j.get("name"): j for j in robot.findall("joint")}
    assert set(joints) == {"turret_pan_joint", "turret_tilt_joint", "laser_joint"}
    assert {link.get("name") for link in robot.findall("link")} == {
        "base_link",
        "turret_pan",
        "turret_tilt",
        "laser",
    }
    tilt_limit = joints["turret_tilt_joint"].find("limit")
    assert float(tilt_limit.get("lower")) == pytest.approx(np.deg2rad(-15))
    assert float(tilt_limit.get("upper")) == pytest.approx(np.deg2rad(50))

    def joint_matrix(name: str, position: float = 0.0) -> np.ndarray:
        j = joints[name]
        xyz = [float(v) for v in j.find("origin").get("xyz").split()]
        m = np.eye(4)
        m[:3, 3] = xyz
        if j.get("type") == "revolute":
            axis = np.array([float(v) for v in j.find("axis").get("xyz").split()])
            from scipy.spatial.transform import Rotation

            m[:3, :3] = Rotation.from_rotvec(axis * position).as_matrix()
        return m

    joint_states = [d for _, _, d in topics["/turret/joint_states"]]
    for k, js in enumerate(joint_states):
        pos = dict(zip(js.name, js.position, strict=True))
        robot_m = (
            joint_matrix("turret_pan_joint", pos["turret_pan_joint"])
            @ joint_matrix("turret_tilt_joint", pos["turret_tilt_joint"])
            @ joint_matrix("laser_joint")
        )
        rho = block.ranges[k]
        laser = np.column_stack([rho * np.cos(block.angles), rho * np.sin(block.angles), 0 * rho])
        got = laser @ robot_m[:3, :3].T + robot_m[:3, 3]
        want = scan_to_robot(
            block.ranges[k : k + 1], block.angles, block.pan[k], block.tilt[k], MOUNT
        )[0]
        np.testing.assert_allclose(got, want, atol=1e-9)


def test_a_sim_recording_replays_its_beam_times(tmp_path: Path) -> None:
    live = []
    path = tmp_path / "sim.mcap"
    with open_source(f"sim://{REPO / 'configs/scenes/yard.toml'}") as scans, Recorder(path) as rec:
        for block in scans:
            rec.write(block)
            live.append(block)
            if len(live) == 5:
                break
    want = ScanBlock.concat(live)
    got = ScanBlock.concat(list(read_recording(path)))
    np.testing.assert_array_equal(want.beam_time, LAYOUT.beam_time)
    np.testing.assert_allclose(got.beam_time, want.beam_time, atol=1e-12)
    assert np.ptp(got.beam_time) == pytest.approx(0.02, abs=1e-4)  # two turns, not 0.1 ms
    np.testing.assert_allclose(got.t, want.t, atol=1e-9)
    np.testing.assert_allclose(got.tilt, want.tilt, atol=1e-15)
    np.testing.assert_allclose(got.pose, want.pose, atol=1e-9)


def test_a_format_1_recording_made_by_the_old_code_still_replays() -> None:
    """tests/data/recording_v1.mcap was written by main at 85b98dc (make_old_recording.py):
    stamps = device time, tilt in the workbench's sign, time_increment 57x too small."""
    want = np.load(DATA / "recording_v1.npz")
    back = list(read_recording(DATA / "recording_v1.mcap"))
    assert len(back) == 10

    def field(name: str) -> np.ndarray:
        return np.concatenate([getattr(b, name) for b in back])

    np.testing.assert_allclose(field("t"), want["t"], rtol=0, atol=1e-9)  # to the ns
    np.testing.assert_array_equal(field("ranges"), want["ranges"])
    np.testing.assert_array_equal(field("pan"), want["pan"])
    np.testing.assert_array_equal(field("tilt"), want["tilt"])  # the old sign, as it was written
    assert field("tilt").min() < -0.7  # the simulator's -45°: looking down
    poses = np.concatenate([b.poses() for b in back])
    np.testing.assert_allclose(poses, want["pose"], atol=1e-12)
    assert [b.codes is not None for b in back] == want["has_codes"].tolist()
    for b in back:  # telegrams and LaserScans alike: the LMS's interlaced beam times
        np.testing.assert_allclose(b.beam_time, LAYOUT.beam_time, atol=1e-12)
