"""The products of a run as Foxglove messages (foxglove-sdk schemas, protobuf): the accumulated
cloud (`foxglove.PointCloud`), the height map and the obstacle memory (eq. 7, 13; `foxglove.Grid`)
and the segmented obstacles (`foxglove.SceneUpdate`), all in the ``map`` frame.

Each function returns `workbench.messages.Encoded` messages (`FoxgloveMessage` is its old name
here), which a recording (`Recorder.put`), an MCAP export or the live view (`workbench.app.live`)
write unchanged.
"""

from __future__ import annotations

from typing import Any

import numpy as np

from workbench.messages import Encoded

__all__ = [
    "FRAME",
    "TOPIC_CLOUD",
    "TOPIC_HEIGHT",
    "TOPIC_MEMORY",
    "TOPIC_OBSTACLES",
    "FoxgloveMessage",
    "channels",
    "cloud_message",
    "grid_message",
    "map_messages",
    "obstacles_message",
]

FRAME = "map"
TOPIC_CLOUD = "/map/cloud"
TOPIC_HEIGHT = "/map/height"
TOPIC_MEMORY = "/map/obstacle_memory"
TOPIC_OBSTACLES = "/map/obstacles"


#: the one encoded-message type (`workbench.messages.Encoded`) under its old name here
FoxgloveMessage = Encoded


def _message(topic: str, msg: Any, log_ns: int) -> Encoded:
    schema = type(msg).get_schema()
    return Encoded(
        topic, schema.name, schema.encoding, bytes(schema.data), "protobuf", msg.encode(), log_ns
    )


def _timestamp(ns: int) -> Any:
    from foxglove.messages import Timestamp

    return Timestamp(int(ns // 1_000_000_000), int(ns % 1_000_000_000))


def _pose(x: float = 0.0, y: float = 0.0, z: float = 0.0) -> Any:
    from foxglove.messages import Pose, Quaternion, Vector3

    return Pose(
        position=Vector3(x=float(x), y=float(y), z=float(z)),
        orientation=Quaternion(x=0.0, y=0.0, z=0.0, w=1.0),
    )


#: per-point fields of a cloud and their PackedElementField numeric type names
_CLOUD_FIELDS = (
    ("range", "Float32", np.float32),
    ("beam", "Uint32", np.uint32),
    ("scan", "Uint32", np.uint32),
    ("label", "Uint8", np.uint8),
    ("keep", "Uint8", np.uint8),
    ("class", "Uint8", np.uint8),
)


def cloud_message(
    cloud: dict[str, np.ndarray], log_ns: int, *, topic: str = TOPIC_CLOUD, frame: str = FRAME
) -> Encoded:
    """A `foxglove.PointCloud` of `cloud` ({x, y, z (m), optional range, beam, scan, label, keep,
    class}: the fields of `workbench.cloud.block_to_cloud`); NaN points are left out.

    x, y, z are float32 relative to the pose of the message, which is the cloud's floor metre
    (so the float32 keeps 0.1 mm even at kilometres from the origin).
    """
    from foxglove.messages import PackedElementField, PackedElementFieldNumericType, PointCloud

    xyz = np.column_stack([cloud["x"], cloud["y"], cloud["z"]]).astype(np.float64)
    ok = np.isfinite(xyz).all(axis=1)
    xyz = xyz[ok]
    origin = np.floor(xyz.min(axis=0)) if xyz.size else np.zeros(3)
    names = [("x", "Float32", np.float32), ("y", "Float32", np.float32)]
    names += [("z", "Float32", np.float32)]
    names += [f for f in _CLOUD_FIELDS if f[0] in cloud]
    dtype = np.dtype([(name, np.dtype(kind)) for name, _, kind in names])
    packed = np.zeros(int(ok.sum()), dtype)
    for axis, name in enumerate("xyz"):
        packed[name] = xyz[:, axis] - origin[axis]
    for name, _, kind in names[3:]:
        packed[name] = np.asarray(cloud[name])[ok].astype(kind)
    fields = [
        PackedElementField(
            name=name,
            offset=dtype.fields[name][1],
            type=getattr(PackedElementFieldNumericType, numeric),
        )
        for name, numeric, _ in names
    ]
    msg = PointCloud(
        timestamp=_timestamp(log_ns),
        frame_id=frame,
        pose=_pose(*origin),
        point_stride=dtype.itemsize,
        fields=fields,
        data=packed.tobytes(),
    )
    return _message(topic, msg, log_ns)


def grid_message(
    layers: Any,
    layer: str,
    log_ns: int,
    *,
    topic: str | None = None,
    frame: str = FRAME,
) -> Encoded:
    """A `foxglove.Grid` of one map layer: one float32 field named after it, NaN unknown (the
    memory's −1 too); the grid's pose is the corner of cell [0, 0], columns along +x, rows
    along +y, as `MapLayers` (axis 0 = x) is laid out."""
    from foxglove.messages import Grid, PackedElementField, PackedElementFieldNumericType, Vector2

    values = np.asarray(layers.layers[layer], np.float64)
    if layer == "memory":
        values = np.where(values < 0, np.nan, values)
    rows = np.ascontiguousarray(values.T, dtype="<f4")  # (n_y, n_x): row = y
    n_x = rows.shape[1]
    msg = Grid(
        timestamp=_timestamp(log_ns),
        frame_id=frame,
        pose=_pose(layers.origin[0], layers.origin[1], 0.0),
        column_count=n_x,
        cell_size=Vector2(x=float(layers.cell), y=float(layers.cell)),
        row_stride=4 * n_x,
        cell_stride=4,
        fields=[
            PackedElementField(name=layer, offset=0, type=PackedElementFieldNumericType.Float32)
        ],
        data=rows.tobytes(),
    )
    default = TOPIC_MEMORY if layer == "memory" else TOPIC_HEIGHT
    return _message(topic or default, msg, log_ns)


def obstacles_message(
    layers: Any, log_ns: int, *, topic: str = TOPIC_OBSTACLES, frame: str = FRAME
) -> Encoded:
    """A `foxglove.SceneUpdate`: every obstacle (eq. 13 memory ≥ 1, segmented) as a red box over
    its bounding box, from the lowest known height in the box to its max height, with its id as
    the entity id and its record as metadata; the previous obstacles are deleted first."""
    from foxglove.messages import (
        Color,
        CubePrimitive,
        KeyValuePair,
        SceneEntity,
        SceneEntityDeletion,
        SceneEntityDeletionType,
        SceneUpdate,
        Vector3,
    )

    from workbench.io.obstacles import obstacle_records

    stamp = _timestamp(log_ns)
    height = np.asarray(layers.layers["height"], np.float64)
    entities = []
    for rec in obstacle_records(layers):
        if "bbox" not in rec:
            continue
        x0, y0, x1, y1 = rec["bbox"]
        m0, n0 = np.floor((np.array([x0, y0]) - layers.origin) / layers.cell + 0.5).astype(int)
        m1, n1 = np.floor((np.array([x1, y1]) - layers.origin) / layers.cell + 0.5).astype(int)
        # the box and a two-cell ring around it: the ground the obstacle stands on
        box = height[max(m0 - 2, 0) : m1 + 2, max(n0 - 2, 0) : n1 + 2]
        top = rec.get("max_height")
        bottom = float(np.nanmin(box)) if np.isfinite(box).any() else 0.0
        top = bottom + layers.quantum if top is None else max(float(top), bottom + layers.quantum)
        cube = CubePrimitive(
            pose=_pose((x0 + x1) / 2, (y0 + y1) / 2, (bottom + top) / 2),
            size=Vector3(x=float(x1 - x0), y=float(y1 - y0), z=float(top - bottom)),
            color=Color(r=0.9, g=0.15, b=0.1, a=0.6),
        )
        meta = [KeyValuePair(key=k, value=str(v)) for k, v in rec.items() if k != "id"]
        entities.append(
            SceneEntity(
                timestamp=stamp,
                frame_id=frame,
                id=f"obstacle/{rec['id']}",
                metadata=meta,
                cubes=[cube],
            )
        )
    msg = SceneUpdate(
        deletions=[SceneEntityDeletion(timestamp=stamp, type=SceneEntityDeletionType.All)],
        entities=entities,
    )
    return _message(topic, msg, log_ns)


def map_messages(layers: Any, log_ns: int, *, frame: str = FRAME) -> list[Encoded]:
    """The map channels at one time: /map/height, /map/obstacle_memory (when the map has a
    memory layer) and /map/obstacles."""
    out = [grid_message(layers, "height", log_ns, frame=frame)]
    if "memory" in layers.layers:
        out.append(grid_message(layers, "memory", log_ns, frame=frame))
    out.append(obstacles_message(layers, log_ns, frame=frame))
    return out


def channels() -> list[Encoded]:
    """The four map channels as messages without data (to advertise them before a run)."""
    from foxglove.messages import Grid, PointCloud, SceneUpdate

    out = []
    for topic, cls in (
        (TOPIC_CLOUD, PointCloud),
        (TOPIC_HEIGHT, Grid),
        (TOPIC_MEMORY, Grid),
        (TOPIC_OBSTACLES, SceneUpdate),
    ):
        schema = cls.get_schema()
        out.append(
            Encoded(topic, schema.name, schema.encoding, bytes(schema.data), "protobuf", b"", 0)
        )
    return out
