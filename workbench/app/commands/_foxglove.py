"""Wiring for Foxglove: a run exported to MCAP, and the publisher behind `record --map` and
`--live` (scans → the recording's ROS channels; a live map → the ROS 2 map channels).

The ROS messages come from `drivers.recording.RosEncoder`, the map products from
`workbench.io.foxglove`; a sink is any callable taking a list of encoded messages
(`Recorder.put`, `LiveServer.publish_all`).
"""

from __future__ import annotations

import argparse
import math
import os
from collections.abc import Callable
from pathlib import Path
from typing import Any

from workbench.errors import MissingFileError

__all__ = [
    "RunPublisher",
    "add_live_argument",
    "export_run_mcap",
    "open_live",
    "robot_description",
]

Sink = Callable[[list[Any]], None]


def robot_description(robot: Any) -> str:
    """The URDF of a `RobotConfig`'s turret: its mount and joint limits."""
    from drivers.ros_frames import turret_urdf

    t = robot.turret
    return turret_urdf(
        robot.mount.to_mount(),
        name=robot.name,
        pan_limits=(math.radians(t.pan_min_deg), math.radians(t.pan_max_deg)),
        tilt_limits=(math.radians(t.tilt_min_deg), math.radians(t.tilt_max_deg)),
    )


def add_live_argument(p: argparse.ArgumentParser, *, wait: bool = True) -> None:
    p.add_argument(
        "--live",
        metavar="[HOST:]PORT",
        default=None,
        help="serve a Foxglove WebSocket live view (scans, /tf, URDF, map) on PORT, bound to "
        "HOST (default 127.0.0.1; PORT 0 = any free port); open ws://HOST:PORT in the Foxglove "
        "app (Open connection → Foxglove WebSocket)",
    )
    if wait:
        p.add_argument(
            "--live-wait",
            action="store_true",
            help="with --live: start the run once a Foxglove client has subscribed",
        )


def open_live(
    text: str | None, *, encoder: Any = None, maps: bool = False, wait: bool = False
) -> Any:
    """A started `workbench.app.live.LiveServer` for a --live value, or None; prints its URL.

    With `encoder`, its static messages (/tf_static, the URDF) are published and its channels
    (and with `maps` the map channels) advertised; `wait` blocks until a client subscribes."""
    if text is None:
        return None
    import sys

    from workbench.app.commands import CommandError
    from workbench.app.live import LiveServer, LiveServerError, parse_live

    try:
        host, port = parse_live(text)
        server = LiveServer(host, port)
    except LiveServerError as err:
        raise CommandError(str(err)) from err
    print(
        f"live view: {server.url} (Foxglove: Open connection → Foxglove WebSocket)",
        file=sys.stderr,
        flush=True,
    )
    if encoder is not None:
        server.advertise(encoder.channels())
        server.publish_all(encoder.static())
    if maps:
        from workbench.io.foxglove import channels

        server.advertise(channels())
    if wait:
        print("live view: waiting for a client to subscribe", file=sys.stderr, flush=True)
        server.wait_for_client()
    return server


class RunPublisher:
    """Scans and map updates to sinks, as they arrive.

    Parameters
    ----------
    encoder : drivers.recording.RosEncoder — the recording's (so stamps share its clock).
    sinks : callables taking a list of encoded messages.
    pipeline : a `workbench.app.root.MapPipeline` the caller feeds, or None (scans only).
    mount : Mount — for the accumulated cloud.
    map_every : seconds of data time between two map updates (height, memory, obstacles and the
        cloud points since the previous update on /map/cloud: their union is the cloud).
    """

    def __init__(
        self,
        encoder: Any,
        sinks: list[Sink],
        *,
        pipeline: Any = None,
        mount: Any = None,
        map_every: float = 1.0,
    ) -> None:
        self.encoder = encoder
        self.sinks = list(sinks)
        self.pipeline = pipeline
        self.mount = mount if mount is not None else encoder.mount
        self.map_every = map_every
        self.updates = 0
        self._cloud: list[dict[str, Any]] = []
        self._scans = 0
        self._last_map_t = -math.inf
        self._t = -math.inf

    def _send(self, messages: list[Any]) -> None:
        for sink in self.sinks:
            sink(messages)

    def stamp_ns(self, t: float) -> int:
        return int(self.encoder.origin_ns or 0) + round(t * 1e9)

    def push(
        self,
        block: Any,
        *,
        telegram: tuple[bytes, float] | None = None,
        measuring_mode: int = 0,
        scans: bool = True,
    ) -> None:
        """Publish the scans of `block` (unless `scans` is False: a recorder wrote them) and,
        every `map_every` s of data, the map as the pipeline has it now."""
        if scans:
            self._send(self.encoder.scans(block, telegram=telegram, measuring_mode=measuring_mode))
        else:
            self.encoder.set_origin(block, None if telegram is None else telegram[1])
        if self.pipeline is None:
            return
        from workbench.cloud import block_to_cloud

        cloud = block_to_cloud(block, self.mount)
        cloud["scan"] = cloud["scan"] + self._scans  # the global scan index, as exports carry
        self._scans += block.n_scans
        self._cloud.append(cloud)
        self._t = float(block.t[-1])
        if self._t - self._last_map_t >= self.map_every:
            self.publish_map(self.pipeline.layers())

    def publish_map(self, layers: Any) -> None:
        """The map channels for `layers` and the cloud points gathered since the last update."""
        import numpy as np

        from workbench.io.foxglove import cloud_message, map_messages

        log_ns = self.stamp_ns(self._t if math.isfinite(self._t) else 0.0)
        messages = []
        if self._cloud:
            cloud = {
                k: np.concatenate([c[k] for c in self._cloud])
                for k in self._cloud[0]
                if all(k in c for c in self._cloud)
            }
            messages.append(cloud_message(cloud, log_ns))
            self._cloud = []
        if layers.layers["height"].size:
            messages.extend(map_messages(layers, log_ns))
        # stamped with the data time, logged no earlier than the last scan (its receive time):
        # log times in a recording never go back
        floor = int(getattr(self.encoder, "last_log_ns", 0))
        self._send([m._replace(log_ns=max(m.log_ns, floor)) for m in messages])
        self._last_map_t = self._t
        self.updates += 1

    def finish(self, layers: Any = None) -> None:
        """The final map (the finished pipeline's, or `layers`) and the last cloud points."""
        if layers is None and self.pipeline is not None:
            layers = self.pipeline.finish()
        if layers is not None:
            self.publish_map(layers)


def export_run_mcap(run_dir: Path, out: Path, *, robot: Any = None) -> tuple[Path, dict[str, Any]]:
    """A run directory as one MCAP: its scans as a recording (LaserScan, JointState, pose, /tf,
    /tf_static, the URDF; stamps = the run's start + scan time) and its products on the ROS 2
    map channels of `workbench.io.foxglove` (the cloud, height map, obstacle memory and obstacles at
    the last scan's time). Written beside `out` and renamed into place (atomic)."""
    import time

    import numpy as np

    from drivers.recording import Recorder
    from workbench.app.config import load_robot
    from workbench.io.foxglove import cloud_message, map_messages
    from workbench.io.runs import find_run

    robot = robot if robot is not None else load_robot()
    mount = robot.mount.to_mount()
    run = find_run(run_dir)
    block = run.load_block()
    layers = run.load_map()
    cloud = run.load_cloud(mount)
    if block is None and layers is None and cloud is None:
        msg = f"{run_dir}: nothing to export to MCAP (no range log, cloud or map)"
        raise MissingFileError(msg)
    started = float(run.manifest.get("started") or os.path.getmtime(run.run_dir))
    t_first = float(block.t[0]) if block is not None and block.n_scans else 0.0
    t_last = float(block.t[-1]) if block is not None and block.n_scans else 0.0
    origin_ns = round(started * 1e9) - round(t_first * 1e9)
    out = Path(out)
    tmp = out.with_name(f".{out.stem}.{os.getpid()}.{time.monotonic_ns()}.tmp.mcap")
    info: dict[str, Any] = {"scans": 0, "topics": []}
    try:
        with Recorder(
            tmp,
            metadata={"source": str(run_dir), "command": "export", "robot": robot.name},
            mount=mount,
            robot_description=robot_description(robot),
            origin_ns=origin_ns,
            joint_states=True,
        ) as rec:
            if block is not None:
                for k in range(block.n_scans):
                    rec.write(block.scans(slice(k, k + 1)))
            log_ns = origin_ns + round(t_last * 1e9)
            products = (
                [] if block is not None and block.n_scans else [rec.encoder.tf_at_rest(log_ns)]
            )
            if cloud is not None:
                finite = np.isfinite(np.asarray(cloud["x"], np.float64))
                if finite.any():
                    products.append(cloud_message(cloud, log_ns))
            if layers is not None:
                products.extend(map_messages(layers, log_ns))
            rec.put(products)
            info["scans"] = rec.scans
            info["topics"] = rec.topics
        os.replace(tmp, out)
    finally:
        tmp.unlink(missing_ok=True)
    return out, info
