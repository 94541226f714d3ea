"""`workbench record`: an LMS2xx (or any scan source) to an MCAP recording, flushed every second."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any

from workbench.app.pump import Stage

#: pyserial URL schemes and our LMS schemes: these ports are an LMS, everything else a source
_LMS_SCHEMES = ("socket", "rfc2217", "loop", "lms", "lms+socket", "spy", "alt", "hwgrep")


def _is_lms_port(url: str) -> bool:
    if "://" not in url:
        return not url.endswith((".npz", ".mcap", ".bag"))
    return url.split("://", 1)[0] in _LMS_SCHEMES


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "record",
        help="record an LMS2xx (or a scan source) to MCAP",
        description="Record scans to an MCAP file with ROS 2 message encoding (opens in Foxglove "
        "and ros2 bag): LaserScan on /lms/scan, the exact LMS telegrams with their host receive "
        "time on /lms/telegram, JointState on /turret/joint_states and PoseStamped on /robot/pose "
        "when the source knows them, /tf and /tf_static (map → odom → base_link → turret_pan → "
        "turret_tilt → laser) and the turret's URDF on /robot_description; --map adds the live "
        "map. The file is flushed every second; a recording cut by a "
        "crash or kill -9 replays up to its last chunk. Stops after --count scans, --duration "
        "seconds or Ctrl-C.",
    )
    p.add_argument(
        "--port",
        required=True,
        metavar="URL",
        help="an LMS: /dev/ttyUSB0, socket://host:port, lms://...; or a source: sim://scene.toml, npz://log.npz, replay://old.mcap",
    )
    p.add_argument(
        "--out",
        "-o",
        type=Path,
        required=True,
        help="the new recording (.mcap; an existing one is replaced only with --force)",
    )
    p.add_argument("--force", action="store_true", help="replace --out if it exists")
    stop = p.add_mutually_exclusive_group()
    stop.add_argument("--count", type=int, default=None, help="stop after N scans")
    stop.add_argument("--duration", type=float, default=None, help="stop after S seconds")
    from workbench.app.commands._ports import add_baud_option

    add_baud_option(p, switch=True)
    p.add_argument(
        "--clock",
        choices=("device", "host"),
        default="device",
        help="LMS scan times: device scan index (default) or host receive time",
    )
    p.add_argument(
        "--map",
        action="store_true",
        help="map while recording and write the map channels too (ROS 2 messages: /map/cloud "
        "and /map/height PointCloud2, /map/obstacle_memory OccupancyGrid, /map/obstacles "
        "MarkerArray), updated every --map-every s of data and at the end",
    )
    p.add_argument(
        "--map-every", type=float, default=1.0, help="seconds of data between map updates (1)"
    )
    p.add_argument("--map-config", type=Path, default=None, help="map config TOML (--map)")
    p.add_argument("--filter", default=None, help="filter of the map (--map; default the DAF)")
    from workbench.app.commands._foxglove import add_live_argument

    add_live_argument(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import contextlib
    import signal
    import sys
    import time

    from drivers.recording import Recorder
    from workbench.app.commands import CommandError
    from workbench.app.commands._foxglove import RunPublisher, open_live, robot_description
    from workbench.app.commands._ports import terminate
    from workbench.app.config import load_robot
    from workbench.io import progress

    if args.count is not None and args.count < 1:
        msg = f"--count {args.count}: at least 1 scan"
        raise CommandError(msg)
    if args.duration is not None and args.duration <= 0:
        msg = f"--duration {args.duration}: must be > 0 seconds"
        raise CommandError(msg)
    from workbench.io.rundirs import check_file

    if check_file(args.out, force=args.force).exists():  # --force: the old recording goes
        args.out.unlink()
    for sig in (signal.SIGTERM, signal.SIGINT):  # end the recording cleanly, also in the background
        signal.signal(sig, terminate)
    deadline = None if args.duration is None else time.monotonic() + args.duration
    written = 0
    robot = load_robot(args.robot)
    ros = {"mount": robot.mount.to_mount(), "robot_description": robot_description(robot)}
    from workbench.app.kernels import prepare

    # compiled (or loaded from the cache) before the port opens: no scan waits for a compile
    prepare(maps=args.map, filters=args.map, lms2xx=_is_lms_port(args.port))
    live_map = None
    if args.map:
        from workbench.app.commands._acquisition import LiveMap

        live_map = LiveMap(robot, args.map_config, filter_name=args.filter)
    with contextlib.ExitStack() as stack:
        lms = None
        if _is_lms_port(args.port):
            from drivers.lms2xx.client import LMS2xx
            from workbench.app.commands._ports import wanted_baud

            lms = stack.enter_context(LMS2xx(args.port, baud=wanted_baud(args)))
            info = lms.info()
            meta = {
                "device": info.as_dict(),
                "port": args.port,
                "clock": args.clock,
                "command": " ".join(sys.argv),
            }
            rec = stack.enter_context(Recorder(args.out, metadata=meta, joint_states=False, **ros))
            scans = lms.stream(args.count, clock=args.clock)
        else:
            from drivers.url import open_source

            scans = stack.enter_context(open_source(args.port))
            rec = stack.enter_context(
                Recorder(
                    args.out, metadata={"source": args.port, "command": " ".join(sys.argv)}, **ros
                )
            )
        mode = lms.measuring_mode if lms is not None else 0

        def write(item: tuple[Any, Any]) -> None:
            block, telegram = item
            rec.write(block, telegram=telegram, measuring_mode=mode)

        live = open_live(args.live, encoder=rec.encoder, maps=args.map, wait=args.live_wait)
        if live is not None:  # the live view shows what is recorded
            stack.callback(live.close)
            rec.listeners.append(live.publish)
        publisher = RunPublisher(
            rec.encoder,
            [rec.put],
            pipeline=None if live_map is None else live_map.pipe,
            map_every=args.map_every,
        )
        # this thread reads the port and nothing else: the recorder and the map run behind
        # bounded queues (a device's scan that finds one full is dropped there and counted; a
        # file or the simulator waits for room: it loses nothing by waiting)
        writer = Stage("record-writer", write, capacity=WRITE_QUEUE, wait=lms is None)
        mapper = None
        if live_map is not None:

            def map_block(block: Any) -> None:
                live_map.push(block)
                publisher.push(block, scans=False)

            mapper = Stage("record-map", map_block, capacity=MAP_QUEUE, wait=lms is None)
        bar = stack.enter_context(progress.bar(total=args.count, unit="scan"))
        # an LMS's first scans wait until the clock origin is fixed on the least-delayed of them
        held: list[tuple[Any, Any]] | None = (
            [] if lms is not None and args.clock == "device" else None
        )

        def release() -> None:
            nonlocal held
            if held is None:
                return
            items, held = held, None
            rec.encoder.set_origin_least_delayed([(float(b.t[0]), tel[1]) for b, tel in items])
            for item in items:
                writer.offer(item)

        try:
            try:
                for block in scans:
                    telegram = lms.last_telegram if lms is not None else None
                    if held is None:
                        writer.offer((block, telegram))
                    else:
                        held.append((block, telegram))
                        if telegram[1] - held[0][1][1] >= ORIGIN_WINDOW_S:
                            release()
                    if mapper is not None:
                        mapper.offer(block)
                    written += block.n_scans
                    bar.update(block.n_scans)
                    if args.count is not None and written >= args.count:
                        break
                    if deadline is not None and time.monotonic() >= deadline:
                        break
            except KeyboardInterrupt:
                print("workbench record: interrupted, closing the recording", file=sys.stderr)
        finally:
            try:
                release()
                writer.close()
            finally:
                if mapper is not None:
                    mapper.close()
        if live_map is not None and mapper is not None and mapper.done:
            publisher.finish()
        counters = None if lms is None else lms.counters
    print(summary(args.out, written, writer.dropped, counters, mapper))
    return 0


#: host seconds of an LMS's first scans among which the least-delayed fixes the clock origin
ORIGIN_WINDOW_S = 0.25
#: scans that may wait for the recorder (~30 s of an LMS291 at 75 Hz, ~6 kB each)
WRITE_QUEUE = 2048
#: scans that may wait for the live map
MAP_QUEUE = 1024


def summary(out: Path, read: int, dropped: int, counters: Any, mapper: Any) -> str:
    """The closing line: scans recorded and scans lost = skipped by the device + lost on the
    link (CRC failures, bytes the port dropped) + dropped behind the recorder; the map's own
    drops apart (those scans are in the recording, not in the map)."""
    recorded = read - dropped
    text = f"{out}: {recorded} scans"
    if counters is not None:
        c = counters
        lost = c.skipped_by_device + c.lost + dropped
        text += (
            f"; {lost} lost ({c.skipped_by_device} skipped by the device, {c.lost} lost on the "
            f"link with {c.crc_failures} CRC failures, {dropped} dropped behind the recorder); "
            f"telegrams: {c.good} good"
        )
    elif dropped:
        text += f"; {dropped} dropped behind the recorder"
    if mapper is not None:
        text += f"; map: {mapper.done} scans mapped, {mapper.dropped} dropped behind the map"
    return text
