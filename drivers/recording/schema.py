"""What a recording holds: its topics, the ROS 2 message definitions (ros2msg) of each, the
format and metadata names, `Encoded` (one message with its channel) and `RecordingError`.
"""

from __future__ import annotations

from drivers import ros_frames as RF
from workbench.errors import WorkbenchError
from workbench.messages import Encoded

__all__ = [
    "CLOCK_METADATA",
    "FORMAT",
    "FORMAT_V1",
    "LATCHED_TOPICS",
    "MSGDEFS",
    "TOPIC_JOINTS",
    "TOPIC_POSE",
    "TOPIC_ROBOT_DESCRIPTION",
    "TOPIC_SCAN",
    "TOPIC_TELEGRAM",
    "TOPIC_TF",
    "TOPIC_TF_STATIC",
    "Encoded",
    "RecordingError",
    "offered_qos_profiles",
]

TOPIC_SCAN = "/lms/scan"
TOPIC_TELEGRAM = "/lms/telegram"
TOPIC_JOINTS = "/turret/joint_states"
TOPIC_POSE = "/robot/pose"
TOPIC_TF = "/tf"
TOPIC_TF_STATIC = "/tf_static"
TOPIC_ROBOT_DESCRIPTION = "/robot_description"
#: /2: epoch stamps, JointState tilt in the REP 103 sign, /tf; /1 (earlier versions): stamps = device
#: time, tilt in the workbench's sign, LaserScan time_increment 57x too small
FORMAT = "workbench-recording/2"
FORMAT_V1 = "workbench-recording/1"
#: the metadata record of the clock: origin_ns = epoch ns of device time 0
CLOCK_METADATA = "workbench.clock"
#: metadata record announcing a channel outside the chunks (a damaged chunk loses its channels)
_CHANNEL_METADATA = "workbench.channel"

_SEP = "=" * 80 + "\n"
_TIME = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
_HEADER = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
MSGDEFS = {
    "sensor_msgs/msg/LaserScan": (
        "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\nfloat32 angle_increment\n"
        "float32 time_increment\nfloat32 scan_time\nfloat32 range_min\nfloat32 range_max\n"
        "float32[] ranges\nfloat32[] intensities\n" + _SEP + _HEADER + _SEP + _TIME
    ),
    "sensor_msgs/msg/JointState": (
        "std_msgs/Header header\nstring[] name\nfloat64[] position\nfloat64[] velocity\nfloat64[] effort\n"
        + _SEP
        + _HEADER
        + _SEP
        + _TIME
    ),
    "geometry_msgs/msg/PoseStamped": (
        "std_msgs/Header header\ngeometry_msgs/Pose pose\n"
        + _SEP
        + _HEADER
        + _SEP
        + _TIME
        + _SEP
        + "MSG: geometry_msgs/Pose\ngeometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n"
        + _SEP
        + "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n"
        + _SEP
        + "MSG: geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w\n"
    ),
    # our own: the exact bytes of one LMS telegram and what decoding it needs
    "lms2xx_msgs/msg/Telegram": (
        "# one LMS2xx telegram exactly as received, STX through CRC\n"
        "builtin_interfaces/Time stamp  # host receive time\n"
        "uint8[] data\n"
        "uint8 measuring_mode  # config byte D: the distance mask\n"
        "int64 scan_index  # the client's unwrapped real-time scan index (-1 unknown)\n"
        "float64 t  # the scan time the client gave the scan, s\n" + _SEP + _TIME
    ),
    **RF.MSGDEFS,
}
_TOPIC_TYPES = {
    TOPIC_SCAN: "sensor_msgs/msg/LaserScan",
    TOPIC_TELEGRAM: "lms2xx_msgs/msg/Telegram",
    TOPIC_JOINTS: "sensor_msgs/msg/JointState",
    TOPIC_POSE: "geometry_msgs/msg/PoseStamped",
    TOPIC_TF: "tf2_msgs/msg/TFMessage",
    TOPIC_TF_STATIC: "tf2_msgs/msg/TFMessage",
    TOPIC_ROBOT_DESCRIPTION: "std_msgs/msg/String",
}


#: topics published once and kept for late subscribers (transient local), as tf2's static
#: broadcaster and robot_state_publisher offer them
LATCHED_TOPICS = frozenset({TOPIC_TF_STATIC, TOPIC_ROBOT_DESCRIPTION})

#: rosbag2's "infinite" duration (deadline, lifespan, lease)
_INFINITE = "    sec: 2147483647\n    nsec: 4294967295\n"


def offered_qos_profiles(topic: str) -> str:
    """The ``offered_qos_profiles`` channel metadata of `topic` as rosbag2 writes it (YAML, the
    integer enums of rmw: reliability 1 reliable; durability 1 transient local, 2 volatile;
    history 1 keep last): latched topics (`LATCHED_TOPICS`) depth 1 transient local, the rest
    depth 10 volatile, all reliable. ``ros2 bag play`` republishes with it, so a late joiner
    still gets /tf_static and the URDF."""
    latched = topic in LATCHED_TOPICS
    return (
        f"- history: 1\n  depth: {1 if latched else 10}\n  reliability: 1\n"
        f"  durability: {1 if latched else 2}\n"
        f"  deadline:\n{_INFINITE}  lifespan:\n{_INFINITE}  liveliness: 1\n"
        f"  liveliness_lease_duration:\n{_INFINITE}  avoid_ros_namespace_conventions: false\n"
    )


class RecordingError(WorkbenchError, ValueError):
    """A recording or bag that cannot be read or written; the message names the file."""
