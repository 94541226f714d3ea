"""The turret as ROS sees it: frames, transforms, the URDF and the REP 103 joint sign.

Frames (REP 105): ``map`` → ``odom`` → ``base_link`` (the robot frame Or, from the pose of eq. 5)
→ ``turret_pan`` (O1 at height d0, turned by the pan γh about +z) → ``turret_tilt`` (turned by
the tilt joint about +y) → ``laser`` (O2, offset d2 along x1 and d1 along z1): the chain of
eq. (2), so a point (ρ cos λ, ρ sin λ, 0) in ``laser`` lands where `workbench.geometry` puts it.

The workbench's tilt is negative looking down (DESIGN.md §2); a joint turning right-handed about
+y (REP 103, URDF axis ``0 1 0``) is positive looking down. `rep103_tilt` is the one conversion,
used on write (JointState, /tf, URDF limits) and on read.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from workbench.geometry import Mount, pose_matrix

__all__ = [
    "FRAME_BASE",
    "FRAME_LASER",
    "FRAME_MAP",
    "FRAME_ODOM",
    "FRAME_PAN",
    "FRAME_TILT",
    "JOINT_PAN",
    "JOINT_TILT",
    "MSGDEFS",
    "Transform",
    "matrix_from_quaternion",
    "odom_transform",
    "quaternion_from_matrix",
    "rep103_tilt",
    "static_transforms",
    "tf_message",
    "transform_matrix",
    "turret_transforms",
    "turret_urdf",
]

FRAME_MAP = "map"
FRAME_ODOM = "odom"
FRAME_BASE = "base_link"
FRAME_PAN = "turret_pan"
FRAME_TILT = "turret_tilt"
FRAME_LASER = "laser"
JOINT_PAN = "turret_pan_joint"
JOINT_TILT = "turret_tilt_joint"


def rep103_tilt(tilt: float | np.ndarray) -> float | np.ndarray:
    """The workbench tilt ↔ the REP 103 tilt joint position (radians); its own inverse.

    The workbench's tilt is negative looking down (DESIGN.md §2, the paper's γp = −tilt); a
    revolute joint about +y with the right-hand rule (REP 103, URDF ``axis xyz="0 1 0"``,
    ``sensor_msgs/JointState``) is positive looking down. So the joint position is −tilt, and
    −position is the tilt: the same function converts either way, on write and on read.
    """
    return -tilt


@dataclass(frozen=True)
class Transform:
    """`child` in `parent`: translation (m) and unit quaternion (x, y, z, w)."""

    parent: str
    child: str
    translation: tuple[float, float, float]
    rotation: tuple[float, float, float, float]


def quaternion_from_matrix(r: np.ndarray) -> tuple[float, float, float, float]:
    """A 3×3 rotation matrix → unit quaternion (x, y, z, w), Shepperd's method (the largest
    diagonal term first, so it is stable for every rotation)."""
    r = np.asarray(r, dtype=np.float64)
    tr = float(np.trace(r))
    if tr > 0:
        s = math.sqrt(tr + 1.0) * 2
        w, x, y, z = (
            0.25 * s,
            (r[2, 1] - r[1, 2]) / s,
            (r[0, 2] - r[2, 0]) / s,
            (r[1, 0] - r[0, 1]) / s,
        )
    elif r[0, 0] > r[1, 1] and r[0, 0] > r[2, 2]:
        s = math.sqrt(1.0 + r[0, 0] - r[1, 1] - r[2, 2]) * 2
        w, x, y, z = (
            (r[2, 1] - r[1, 2]) / s,
            0.25 * s,
            (r[0, 1] + r[1, 0]) / s,
            (r[0, 2] + r[2, 0]) / s,
        )
    elif r[1, 1] > r[2, 2]:
        s = math.sqrt(1.0 + r[1, 1] - r[0, 0] - r[2, 2]) * 2
        w, x, y, z = (
            (r[0, 2] - r[2, 0]) / s,
            (r[0, 1] + r[1, 0]) / s,
            0.25 * s,
            (r[1, 2] + r[2, 1]) / s,
        )
    else:
        s = math.sqrt(1.0 + r[2, 2] - r[0, 0] - r[1, 1]) * 2
        w, x, y, z = (
            (r[1, 0] - r[0, 1]) / s,
            (r[0, 2] + r[2, 0]) / s,
            (r[1, 2] + r[2, 1]) / s,
            0.25 * s,
        )
    return float(x), float(y), float(z), float(w)


def matrix_from_quaternion(q: Sequence[float]) -> np.ndarray:
    """Unit quaternion (x, y, z, w) → 3×3 rotation matrix."""
    x, y, z, w = (float(v) for v in q)
    return np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
            [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
            [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
        ]
    )


def transform_matrix(tf: Transform) -> np.ndarray:
    """The 4×4 homogeneous matrix of `tf` (child coordinates → parent coordinates)."""
    m = np.eye(4)
    m[:3, :3] = matrix_from_quaternion(tf.rotation)
    m[:3, 3] = tf.translation
    return m


def _axis_quaternion(axis: int, angle: float) -> tuple[float, float, float, float]:
    q = [0.0, 0.0, 0.0, math.cos(angle / 2)]
    q[axis] = math.sin(angle / 2)
    return q[0], q[1], q[2], q[3]


def turret_transforms(pan: float, tilt: float, mount: Mount) -> list[Transform]:
    """The moving part of eq. (2): ``base_link`` → ``turret_pan`` → ``turret_tilt``.

    pan, tilt : radians, the workbench's convention (tilt < 0 looks down).
    """
    return [
        Transform(FRAME_BASE, FRAME_PAN, (0.0, 0.0, float(mount.d0)), _axis_quaternion(2, pan)),
        Transform(
            FRAME_PAN, FRAME_TILT, (0.0, 0.0, 0.0), _axis_quaternion(1, float(rep103_tilt(tilt)))
        ),
    ]


def static_transforms(mount: Mount) -> list[Transform]:
    """The fixed frames: ``map`` → ``odom`` (the same: the workbench maps in its odometry frame)
    and ``turret_tilt`` → ``laser`` (O2 at d2 along x1, d1 along z1)."""
    return [
        Transform(FRAME_MAP, FRAME_ODOM, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0)),
        Transform(
            FRAME_TILT, FRAME_LASER, (float(mount.d2), 0.0, float(mount.d1)), (0.0, 0.0, 0.0, 1.0)
        ),
    ]


def odom_transform(pose: np.ndarray | None) -> Transform:
    """``odom`` → ``base_link`` from a robot pose (x, y, z, heading, pitch, roll) of eq. (5);
    None: the robot at the origin."""
    if pose is None:
        return Transform(FRAME_ODOM, FRAME_BASE, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0, 1.0))
    m = pose_matrix(np.asarray(pose, dtype=np.float64))
    t = m[:3, 3]
    return Transform(
        FRAME_ODOM,
        FRAME_BASE,
        (float(t[0]), float(t[1]), float(t[2])),
        quaternion_from_matrix(m[:3, :3]),
    )


def tf_message(transforms: Sequence[Transform], stamp: dict[str, int]) -> dict[str, object]:
    """A ``tf2_msgs/msg/TFMessage`` (as a dict for the CDR encoder), every transform at `stamp`."""
    return {
        "transforms": [
            {
                "header": {"stamp": stamp, "frame_id": tf.parent},
                "child_frame_id": tf.child,
                "transform": {
                    "translation": dict(zip("xyz", tf.translation, strict=True)),
                    "rotation": dict(zip("xyzw", tf.rotation, strict=True)),
                },
            }
            for tf in transforms
        ]
    }


def turret_urdf(
    mount: Mount,
    *,
    name: str = "turret",
    pan_limits: tuple[float, float] = (math.radians(-150.0), math.radians(150.0)),
    tilt_limits: tuple[float, float] = (math.radians(-50.0), math.radians(15.0)),
) -> str:
    """The turret as a URDF (``robot_description``): links base_link, turret_pan, turret_tilt,
    laser; revolute joints `JOINT_PAN` (axis +z) and `JOINT_TILT` (axis +y, REP 103 sign).

    mount : the offsets d0, d1, d2 (m) of the robot config.
    pan_limits, tilt_limits : (min, max) radians in the workbench's convention (tilt < 0 looks
        down); the tilt joint's limits are converted by `rep103_tilt`.
    """
    t_lo, t_hi = sorted((float(rep103_tilt(tilt_limits[0])), float(rep103_tilt(tilt_limits[1]))))
    safe = "".join(c if c.isalnum() or c in "_-" else "_" for c in name) or "turret"

    def link(frame: str, geometry: str = "") -> str:
        if not geometry:
            return f'  <link name="{frame}"/>'
        return (
            f'  <link name="{frame}">\n    <visual>\n      {geometry}\n'
            f'      <material name="grey"><color rgba="0.6 0.6 0.6 1"/></material>\n'
            f"    </visual>\n  </link>"
        )

    mast = f'<origin xyz="0 0 {mount.d0 / 2:.6g}"/><geometry><cylinder radius="0.02" length="{mount.d0:.6g}"/></geometry>'
    head = '<geometry><box size="0.1 0.12 0.06"/></geometry>'
    lms = '<origin xyz="0 0 -0.05"/><geometry><box size="0.155 0.156 0.21"/></geometry>'
    return "\n".join(
        [
            '<?xml version="1.0"?>',
            f"<!-- the turret of {name}: generated by turret-workbench from the mount d0={mount.d0!r},"
            f" d1={mount.d1!r}, d2={mount.d2!r} m; tilt joint in the REP 103 sign (positive looks down) -->",
            f'<robot name="{safe}">',
            link(FRAME_BASE, mast),
            link(FRAME_PAN),
            link(FRAME_TILT, head),
            link(FRAME_LASER, lms),
            f'  <joint name="{JOINT_PAN}" type="revolute">',
            f'    <parent link="{FRAME_BASE}"/>\n    <child link="{FRAME_PAN}"/>',
            f'    <origin xyz="0 0 {mount.d0!r}" rpy="0 0 0"/>\n    <axis xyz="0 0 1"/>',
            f'    <limit lower="{pan_limits[0]!r}" upper="{pan_limits[1]!r}" effort="10" velocity="0.5"/>',
            "  </joint>",
            f'  <joint name="{JOINT_TILT}" type="revolute">',
            f'    <parent link="{FRAME_PAN}"/>\n    <child link="{FRAME_TILT}"/>',
            '    <origin xyz="0 0 0" rpy="0 0 0"/>\n    <axis xyz="0 1 0"/>',
            f'    <limit lower="{t_lo!r}" upper="{t_hi!r}" effort="10" velocity="0.5"/>',
            "  </joint>",
            '  <joint name="laser_joint" type="fixed">',
            f'    <parent link="{FRAME_TILT}"/>\n    <child link="{FRAME_LASER}"/>',
            f'    <origin xyz="{mount.d2!r} 0 {mount.d1!r}" rpy="0 0 0"/>',
            "  </joint>",
            "</robot>",
            "",
        ]
    )


# -- message definitions (ros2msg, for MCAP schemas) ----------------------------------------

_SEP = "=" * 80 + "\n"
_TIME = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
_HEADER = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
MSGDEFS = {
    "tf2_msgs/msg/TFMessage": (
        "geometry_msgs/TransformStamped[] transforms\n"
        + _SEP
        + "MSG: geometry_msgs/TransformStamped\nstd_msgs/Header header\nstring child_frame_id\n"
        "geometry_msgs/Transform transform\n"
        + _SEP
        + _HEADER
        + _SEP
        + _TIME
        + _SEP
        + "MSG: geometry_msgs/Transform\ngeometry_msgs/Vector3 translation\n"
        "geometry_msgs/Quaternion rotation\n"
        + _SEP
        + "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n"
        + _SEP
        + "MSG: geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w\n"
    ),
    "std_msgs/msg/String": "string data\n",
}
