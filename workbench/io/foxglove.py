"""The products of a run as ROS 2 messages (CDR, ``ros2msg`` schemas), all in the ``map``
frame: the accumulated cloud and the height map's cell centres (`sensor_msgs/msg/PointCloud2`),
the obstacle memory (eq. 13; `nav_msgs/msg/OccupancyGrid`) and the segmented obstacles
(`visualization_msgs/msg/MarkerArray`). ROS 2 tools (rosbags, ``ros2 bag``, RViz) and Foxglove
(3D panel: point clouds, occupancy grid, markers) read them natively, so an MCAP with the
``ros2`` profile holds nothing else.

Each function returns `workbench.messages.Encoded` messages (`FoxgloveMessage` is its old name
here), which a recording (`Recorder.put`), an MCAP export or the live view (`workbench.app.live`)
write unchanged.
"""

from __future__ import annotations

from functools import cache
from typing import Any

import numpy as np

from workbench.messages import Encoded

__all__ = [
    "FRAME",
    "MSGDEFS",
    "TOPIC_CLOUD",
    "TOPIC_HEIGHT",
    "TOPIC_MEMORY",
    "TOPIC_OBSTACLES",
    "TOPIC_TYPES",
    "FoxgloveMessage",
    "channels",
    "cloud_message",
    "height_message",
    "map_messages",
    "memory_message",
    "obstacles_message",
]

FRAME = "map"
TOPIC_CLOUD = "/map/cloud"
TOPIC_HEIGHT = "/map/height"
TOPIC_MEMORY = "/map/obstacle_memory"
TOPIC_OBSTACLES = "/map/obstacles"

#: the one encoded-message type (`workbench.messages.Encoded`) under its old name here
FoxgloveMessage = Encoded

#: coordinates beyond this many metres from the origin are written as float64 (float32 keeps
#: 1 mm up to 10 km); below it float32, what PCL and RViz expect of x, y, z
FLOAT32_LIMIT = 10_000.0

# -- message definitions (ROS 2 Humble, ros2msg with their dependencies) -----------------------

_SEP = "=" * 80 + "\n"
_TIME = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec\n"
_DURATION = "MSG: builtin_interfaces/Duration\nint32 sec\nuint32 nanosec\n"
_HEADER = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id\n"
_POSE = (
    "MSG: geometry_msgs/Pose\ngeometry_msgs/Point position\ngeometry_msgs/Quaternion orientation\n"
)
_POINT = "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z\n"
_QUATERNION = "MSG: geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w\n"
_VECTOR3 = "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z\n"
_COLOR = "MSG: std_msgs/ColorRGBA\nfloat32 r\nfloat32 g\nfloat32 b\nfloat32 a\n"
_FIELD = (
    "MSG: sensor_msgs/PointField\nuint8 INT8=1\nuint8 UINT8=2\nuint8 INT16=3\nuint8 UINT16=4\n"
    "uint8 INT32=5\nuint8 UINT32=6\nuint8 FLOAT32=7\nuint8 FLOAT64=8\n"
    "string name\nuint32 offset\nuint8 datatype\nuint32 count\n"
)
_MARKER = (
    "MSG: visualization_msgs/Marker\n"
    "int32 ARROW=0\nint32 CUBE=1\nint32 SPHERE=2\nint32 CYLINDER=3\nint32 LINE_STRIP=4\n"
    "int32 LINE_LIST=5\nint32 CUBE_LIST=6\nint32 SPHERE_LIST=7\nint32 POINTS=8\n"
    "int32 TEXT_VIEW_FACING=9\nint32 MESH_RESOURCE=10\nint32 TRIANGLE_LIST=11\n"
    "int32 ADD=0\nint32 MODIFY=0\nint32 DELETE=2\nint32 DELETEALL=3\n"
    "std_msgs/Header header\nstring ns\nint32 id\nint32 type\nint32 action\n"
    "geometry_msgs/Pose pose\ngeometry_msgs/Vector3 scale\nstd_msgs/ColorRGBA color\n"
    "builtin_interfaces/Duration lifetime\nbool frame_locked\ngeometry_msgs/Point[] points\n"
    "std_msgs/ColorRGBA[] colors\nstring text\nstring mesh_resource\n"
    "bool mesh_use_embedded_materials\n"
)


def _defs(main: str, *deps: str) -> str:
    return main + "".join(_SEP + d for d in deps)


MSGDEFS = {
    "sensor_msgs/msg/PointCloud2": _defs(
        "std_msgs/Header header\nuint32 height\nuint32 width\nsensor_msgs/PointField[] fields\n"
        "bool is_bigendian\nuint32 point_step\nuint32 row_step\nuint8[] data\nbool is_dense\n",
        _HEADER,
        _TIME,
        _FIELD,
    ),
    "nav_msgs/msg/OccupancyGrid": _defs(
        "std_msgs/Header header\nnav_msgs/MapMetaData info\nint8[] data\n",
        _HEADER,
        _TIME,
        "MSG: nav_msgs/MapMetaData\nbuiltin_interfaces/Time map_load_time\nfloat32 resolution\n"
        "uint32 width\nuint32 height\ngeometry_msgs/Pose origin\n",
        _POSE,
        _POINT,
        _QUATERNION,
    ),
    "visualization_msgs/msg/MarkerArray": _defs(
        "visualization_msgs/Marker[] markers\n",
        _MARKER,
        _HEADER,
        _TIME,
        _POSE,
        _POINT,
        _QUATERNION,
        _VECTOR3,
        _COLOR,
        _DURATION,
    ),
}
TOPIC_TYPES = {
    TOPIC_CLOUD: "sensor_msgs/msg/PointCloud2",
    TOPIC_HEIGHT: "sensor_msgs/msg/PointCloud2",
    TOPIC_MEMORY: "nav_msgs/msg/OccupancyGrid",
    TOPIC_OBSTACLES: "visualization_msgs/msg/MarkerArray",
}


@cache
def _serializer(datatype: str) -> Any:
    from mcap_ros2._dynamic import serialize_dynamic

    return serialize_dynamic(datatype, MSGDEFS[datatype])[datatype]


def _message(topic: str, msg: dict[str, Any], log_ns: int) -> Encoded:
    datatype = TOPIC_TYPES[topic]
    text = MSGDEFS[datatype].encode()
    return Encoded(topic, datatype, "ros2msg", text, "cdr", _serializer(datatype)(msg), log_ns)


def _header(ns: int, frame: str) -> dict[str, Any]:
    return {
        "stamp": {"sec": int(ns // 1_000_000_000), "nanosec": int(ns % 1_000_000_000)},
        "frame_id": frame,
    }


def _pose(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> dict[str, Any]:
    return {
        "position": {"x": float(x), "y": float(y), "z": float(z)},
        "orientation": {"x": 0.0, "y": 0.0, "z": 0.0, "w": 1.0},
    }


#: per-point fields of a cloud and their PointField datatypes
_CLOUD_FIELDS = (
    ("range", 7, np.float32),
    ("beam", 6, np.uint32),
    ("scan", 6, np.uint32),
    ("label", 2, np.uint8),
    ("keep", 2, np.uint8),
    ("class", 2, np.uint8),
)


def _pointcloud2(
    xyz: np.ndarray, extra: dict[str, np.ndarray], log_ns: int, frame: str
) -> dict[str, Any]:
    """A PointCloud2 (one row, little-endian, dense) of `xyz` (n, 3) float64 metres and the
    per-point `extra` fields (names of `_CLOUD_FIELDS`)."""
    big = xyz.size and float(np.abs(xyz).max()) > FLOAT32_LIMIT
    xyz_type, xyz_code = (np.float64, 8) if big else (np.float32, 7)
    names = [(axis, xyz_code, xyz_type) for axis in "xyz"]
    names += [f for f in _CLOUD_FIELDS if f[0] in extra]
    dtype = np.dtype([(name, np.dtype(kind).newbyteorder("<")) for name, _, kind in names])
    packed = np.zeros(len(xyz), dtype)
    for axis, name in enumerate("xyz"):
        packed[name] = xyz[:, axis]
    for name, _, kind in names[3:]:
        packed[name] = np.asarray(extra[name]).astype(kind)
    return {
        "header": _header(log_ns, frame),
        "height": 1,
        "width": len(xyz),
        "fields": [
            {"name": name, "offset": dtype.fields[name][1], "datatype": code, "count": 1}
            for name, code, _ in names
        ],
        "is_bigendian": False,
        "point_step": dtype.itemsize,
        "row_step": dtype.itemsize * len(xyz),
        "data": packed.tobytes(),
        "is_dense": True,
    }


def cloud_message(
    cloud: dict[str, np.ndarray], log_ns: int, *, topic: str = TOPIC_CLOUD, frame: str = FRAME
) -> Encoded:
    """A `sensor_msgs/msg/PointCloud2` of `cloud` ({x, y, z (m), optional range, beam, scan,
    label, keep, class}: the fields of `workbench.cloud.block_to_cloud`); NaN points are left
    out. x, y, z are float32 (float64 beyond `FLOAT32_LIMIT` m from the frame's origin)."""
    xyz = np.column_stack([cloud["x"], cloud["y"], cloud["z"]]).astype(np.float64)
    ok = np.isfinite(xyz).all(axis=1)
    extra = {name: np.asarray(cloud[name])[ok] for name, _, _ in _CLOUD_FIELDS if name in cloud}
    return _message(topic, _pointcloud2(xyz[ok], extra, log_ns, frame), log_ns)


def height_message(
    layers: Any, log_ns: int, *, topic: str = TOPIC_HEIGHT, frame: str = FRAME
) -> Encoded:
    """The height map (eq. 7) as a `sensor_msgs/msg/PointCloud2` of its known cells' centres:
    x, y the centre of cell [m, n] (axis 0 = x, as `MapLayers`), z its height; unknown (NaN)
    cells are left out, cells in row-major (m, n) order."""
    height = np.asarray(layers.layers["height"], np.float64)
    m, n = np.nonzero(np.isfinite(height))
    xyz = np.column_stack(
        [
            layers.origin[0] + (m + 0.5) * layers.cell,
            layers.origin[1] + (n + 0.5) * layers.cell,
            height[m, n],
        ]
    )
    return _message(topic, _pointcloud2(xyz, {}, log_ns, frame), log_ns)


def memory_message(
    layers: Any, log_ns: int, *, topic: str = TOPIC_MEMORY, frame: str = FRAME, memory_cap: int = 9
) -> Encoded:
    """The obstacle memory (eq. 13) as a `nav_msgs/msg/OccupancyGrid`: −1 unknown, 0 free,
    round(100 · memory / memory_cap) otherwise (as the Nav2 raw export); the origin is the
    corner of cell [0, 0], data row-major with x fastest (row = y)."""
    from workbench.io.nav2 import memory_occupancy

    occupancy = memory_occupancy(np.asarray(layers.layers["memory"]), memory_cap=memory_cap)
    n_x, n_y = occupancy.shape
    msg = {
        "header": _header(log_ns, frame),
        "info": {
            "map_load_time": _header(log_ns, frame)["stamp"],
            "resolution": float(layers.cell),
            "width": n_x,
            "height": n_y,
            "origin": _pose(layers.origin[0], layers.origin[1], 0.0),
        },
        "data": np.ascontiguousarray(occupancy.T).ravel().tolist(),
    }
    return _message(topic, msg, log_ns)


def _marker(
    log_ns: int, frame: str, *, ident: int = 0, action: int = 0, **fields: Any
) -> dict[str, Any]:
    zero = {"x": 0.0, "y": 0.0, "z": 0.0}
    marker = {
        "header": _header(log_ns, frame),
        "ns": "obstacle",
        "id": ident,
        "type": 1,  # CUBE
        "action": action,
        "pose": _pose(),
        "scale": zero,
        "color": {"r": 0.0, "g": 0.0, "b": 0.0, "a": 0.0},
        "lifetime": {"sec": 0, "nanosec": 0},
        "frame_locked": False,
        "points": [],
        "colors": [],
        "text": "",
        "mesh_resource": "",
        "mesh_use_embedded_materials": False,
    }
    marker.update(fields)
    return marker


def obstacles_message(
    layers: Any, log_ns: int, *, topic: str = TOPIC_OBSTACLES, frame: str = FRAME
) -> Encoded:
    """A `visualization_msgs/msg/MarkerArray`: a DELETEALL marker (the previous obstacles go),
    then every obstacle (eq. 13 memory ≥ 1, segmented) as a red CUBE over its bounding box, from
    the lowest known height in the box and a two-cell ring around it to its max height; the
    marker id is the obstacle's id, its text the obstacle's record (``key=value`` lines)."""
    from workbench.io.obstacles import obstacle_records

    height = np.asarray(layers.layers["height"], np.float64)
    markers = [_marker(log_ns, frame, action=3)]  # DELETEALL
    for rec in obstacle_records(layers):
        if "bbox" not in rec:
            continue
        x0, y0, x1, y1 = rec["bbox"]
        m0, n0 = np.floor((np.array([x0, y0]) - layers.origin) / layers.cell + 0.5).astype(int)
        m1, n1 = np.floor((np.array([x1, y1]) - layers.origin) / layers.cell + 0.5).astype(int)
        box = height[max(m0 - 2, 0) : m1 + 2, max(n0 - 2, 0) : n1 + 2]
        top = rec.get("max_height")
        bottom = float(np.nanmin(box)) if np.isfinite(box).any() else 0.0
        top = bottom + layers.quantum if top is None else max(float(top), bottom + layers.quantum)
        text = "\n".join(f"{k}={v}" for k, v in rec.items() if k != "id")
        markers.append(
            _marker(
                log_ns,
                frame,
                ident=int(rec["id"]),
                pose=_pose((x0 + x1) / 2, (y0 + y1) / 2, (bottom + top) / 2),
                scale={"x": float(x1 - x0), "y": float(y1 - y0), "z": float(top - bottom)},
                color={"r": 0.9, "g": 0.15, "b": 0.1, "a": 0.6},
                text=text,
            )
        )
    return _message(topic, {"markers": markers}, log_ns)


def map_messages(layers: Any, log_ns: int, *, frame: str = FRAME) -> list[Encoded]:
    """The map channels at one time: /map/height, /map/obstacle_memory (when the map has a
    memory layer) and /map/obstacles."""
    out = [height_message(layers, log_ns, frame=frame)]
    if "memory" in layers.layers:
        out.append(memory_message(layers, log_ns, frame=frame))
    out.append(obstacles_message(layers, log_ns, frame=frame))
    return out


def channels() -> list[Encoded]:
    """The four map channels as messages without data (to advertise them before a run)."""
    return [
        Encoded(topic, datatype, "ros2msg", MSGDEFS[datatype].encode(), "cdr", b"", 0)
        for topic, datatype in TOPIC_TYPES.items()
    ]
