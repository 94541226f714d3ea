"""rosbags (the ROS 2 Python reader; ``ros2 bag`` reads the same way) opens every MCAP the
workbench writes: a run's export, a map-only export, `record` with and without --map. Every
message decodes from the file's own definitions, each channel offers rosbag2 QoS (/tf_static and
/robot_description transient local), the tf tree is one tree from ``map`` to ``laser``, and one
file converts to a ROS 1 bag that rosbags reads back."""

from __future__ import annotations

from collections import Counter
from pathlib import Path
from typing import Any, NamedTuple

import pytest
from rosbags.highlevel import AnyReader
from rosbags.interfaces import QosDurability

LATCHED = {"/tf_static", "/robot_description"}


class Read(NamedTuple):
    connections: list[Any]
    message_count: int
    counts: Counter[str]
    tf: list[Any]


def read_all(path: Path) -> Read:
    """Every message of `path` deserialized by rosbags: its connections, the message count of
    its summary, messages per topic and the /tf and /tf_static messages."""
    counts: Counter[str] = Counter()
    tf: list[Any] = []
    with AnyReader([path]) as reader:
        for connection, _, raw in reader.messages():
            msg = reader.deserialize(raw, connection.msgtype)
            counts[connection.topic] += 1
            if connection.topic in ("/tf", "/tf_static"):
                tf.append(msg)
        return Read(list(reader.connections), reader.message_count, counts, tf)


@pytest.mark.parametrize("name", ["export", "map-only", "record-map", "record"])
def test_rosbags_reads_every_message(mcaps: dict[str, Path], name: str) -> None:
    read = read_all(mcaps[name])
    counts = read.counts
    assert sum(counts.values()) == read.message_count > 0
    for connection in read.connections:
        assert connection.msgtype.count("/msg/") == 1, connection.msgtype
        assert connection.ext.serialization_format == "cdr"
    if name != "map-only":
        assert counts["/lms/scan"] >= 38
    if name != "record":
        for topic in ("/map/cloud", "/map/height", "/map/obstacle_memory", "/map/obstacles"):
            assert counts[topic] >= 1, topic


@pytest.mark.parametrize("name", ["export", "map-only", "record-map", "record"])
def test_rosbags_sees_rosbag2_qos(mcaps: dict[str, Path], name: str) -> None:
    connections = read_all(mcaps[name]).connections
    for connection in connections:
        (qos,) = connection.ext.offered_qos_profiles
        want = (
            QosDurability.TRANSIENT_LOCAL if connection.topic in LATCHED else QosDurability.VOLATILE
        )
        assert qos.durability == want, connection.topic
    assert LATCHED <= {c.topic for c in connections}


@pytest.mark.parametrize("name", ["export", "map-only", "record-map", "record"])
def test_tf_tree_is_connected_from_map_to_laser(mcaps: dict[str, Path], name: str) -> None:
    parent = {}
    for msg in read_all(mcaps[name]).tf:
        for t in msg.transforms:
            parent[t.child_frame_id] = t.header.frame_id
    chain, frame = ["laser"], "laser"
    while frame in parent:
        frame = parent[frame]
        chain.append(frame)
    assert chain[::-1] == ["map", "odom", "base_link", "turret_pan", "turret_tilt", "laser"]


def test_rosbags_converts_a_recording_to_a_ros1_bag(mcaps: dict[str, Path], tmp_path: Path) -> None:
    from rosbags.rosbag1 import Writer as Ros1Writer
    from rosbags.typesys import Stores, get_typestore

    out = tmp_path / "export.bag"
    with AnyReader([mcaps["export"]]) as reader:
        store = get_typestore(Stores.EMPTY)
        store.register(reader.typestore.fielddefs)
        with Ros1Writer(out) as writer:
            conns = {}
            for connection, stamp, raw in reader.messages():
                if connection.id not in conns:
                    conns[connection.id] = writer.add_connection(
                        connection.topic, connection.msgtype, typestore=store
                    )
                msg = reader.deserialize(raw, connection.msgtype)
                data = store.serialize_ros1(msg, connection.msgtype)
                writer.write(conns[connection.id], stamp, data)
    counts = read_all(mcaps["export"]).counts
    with AnyReader([out]) as back:
        got = Counter(c.topic for c, _, _ in back.messages())
        for connection, _, raw in back.messages():
            back.deserialize(raw, connection.msgtype)
    assert got == counts
