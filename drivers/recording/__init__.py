"""Recordings: MCAP files with ROS 2 message encoding, their replay, and ROS 1 / ROS 2 bag import.

A recording holds, per scan, the exact LMS telegram with its host receive time (replayed through
the same parser and decoder), a `sensor_msgs/msg/LaserScan`, a `sensor_msgs/msg/JointState` for
the turret (REP 103 sign: `drivers.ros_frames.rep103_tilt`) and a `geometry_msgs/msg/PoseStamped`
for the robot when known (DESIGN.md §3), with `/tf`, `/tf_static` and the turret's URDF on
`/robot_description`, so Foxglove's 3D panel places every scan. Stamps are epoch times: the
recording's start plus the scan's device time (the origin is the file's 'workbench.clock'
metadata; a telegram keeps its device time in its `t` field). Writes are append-only and flushed
at least every second: a file cut by ``kill -9`` replays up to its last complete chunk.
The ``replay://`` source scheme opens it (`drivers.urlhandler.replay`).

One job per module: `schema` the topics, message definitions and `Encoded` (the core's
`workbench.messages.Encoded`); `encoder` scans → messages (`RosEncoder`); `writer` the MCAP file
(`Recorder`, `stream_journal`); `records` an MCAP file's records surviving damage; `groups` its
message groups, incomplete ones dropped; `decoder` messages → scan data; `reader` scans from a
recording (`read_recording`); `bags` ROS bags (`import_bag`).
"""

from __future__ import annotations

from drivers.recording.bags import import_bag
from drivers.recording.decoder import _msg_to_pose as _msg_to_pose
from drivers.recording.encoder import RosEncoder
from drivers.recording.encoder import _pose_to_msg as _pose_to_msg
from drivers.recording.encoder import laserscan_timing as laserscan_timing
from drivers.recording.reader import read_recording
from drivers.recording.schema import CLOCK_METADATA as CLOCK_METADATA
from drivers.recording.schema import FORMAT as FORMAT
from drivers.recording.schema import FORMAT_V1 as FORMAT_V1
from drivers.recording.schema import MSGDEFS as MSGDEFS
from drivers.recording.schema import (
    TOPIC_JOINTS,
    TOPIC_POSE,
    TOPIC_ROBOT_DESCRIPTION,
    TOPIC_SCAN,
    TOPIC_TELEGRAM,
    TOPIC_TF,
    TOPIC_TF_STATIC,
    Encoded,
    RecordingError,
)
from drivers.recording.writer import Recorder, stream_journal

#: the public names; those imported ``as`` themselves above are importable from here too (the
#: format and metadata names, the message definitions, the tests' helpers)
__all__ = [
    "TOPIC_JOINTS",
    "TOPIC_POSE",
    "TOPIC_ROBOT_DESCRIPTION",
    "TOPIC_SCAN",
    "TOPIC_TELEGRAM",
    "TOPIC_TF",
    "TOPIC_TF_STATIC",
    "Encoded",
    "Recorder",
    "RecordingError",
    "RosEncoder",
    "import_bag",
    "read_recording",
    "stream_journal",
]
