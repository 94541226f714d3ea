"""`workbench drive`: the robot drives a path with the laser at -45 deg → range log, cloud, truth."""

from __future__ import annotations

import argparse
from pathlib import Path

from workbench.app.commands._acquisition import add_common_arguments, add_map_arguments


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "drive",
        help="drive through a scene with the laser tilted down: range log, cloud, ground truth",
        description="Drive the robot along a path (waypoints; default configs/paths/<scene>.toml) "
        "at the paper's 0.20-0.35 m/s with the turret at tilt -45 deg, scanning the ground ahead "
        "through the virtual LMS291 (or a real LMS with --port); write DIR/scans.npz (range log "
        "with labels and odometry poses), DIR/cloud.ply (the accumulated world cloud), "
        "DIR/ground_truth.npz and DIR/manifest.json. Unless --no-map, every block is mapped live "
        "as it arrives (filter chain, per-beam geometry, height map, terrain, obstacle memory; the "
        "progress bar shows the obstacles so far): DIR/map.npz and DIR/obstacles.json, the same "
        "as `workbench map --input DIR/scans.npz` with the same filter and map config. --live "
        "shows the scans and the map in Foxglove while the robot drives.",
    )
    p.add_argument("--path", type=Path, default=None, help="path TOML (default: the scene's)")
    p.add_argument(
        "--speed", type=float, default=None, help="m/s (default the path's; paper 0.20-0.35)"
    )
    p.add_argument(
        "--seconds", type=float, default=None, help="stop after this long (default: path end)"
    )
    p.add_argument(
        "--tilt-deg", type=float, default=None, help="turret tilt (default the path's, -45)"
    )
    add_common_arguments(p)
    add_map_arguments(p)
    from workbench.app.commands._foxglove import add_live_argument

    add_live_argument(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from drivers.acquire import Acquisition, default_path, load_path
    from drivers.sim.scene import load_scene
    from workbench.app.commands._acquisition import (
        LiveMap,
        acquire_and_write,
        default_scene,
        lidar_overrides,
        print_map_summary,
        print_summary,
    )
    from workbench.app.config import load_robot

    scene = load_scene(args.scene or default_scene())
    path = load_path(args.path) if args.path else default_path(scene)
    robot = load_robot(args.robot)
    acq = Acquisition.drive(
        scene,
        path,
        speed=args.speed,
        seconds=args.seconds,
        tilt_deg=args.tilt_deg,
        robot=robot,
        seed=args.seed,
        model=lidar_overrides(args.lidar),
    )
    via = args.port or args.via
    live_map = None
    if not getattr(args, "no_map", True):
        live_map = LiveMap(
            robot,
            args.map_config,
            filter_name=args.filter,
            filters_path=args.filters,
        )
    print(acq.describe())
    live = publisher = None
    if args.live is not None:
        from drivers.recording import RosEncoder
        from workbench.app.commands._foxglove import RunPublisher, open_live, robot_description

        encoder = RosEncoder(mount=acq.mount, robot_description=robot_description(robot))
        live = open_live(args.live, encoder=encoder, maps=live_map is not None, wait=args.live_wait)
        publisher = RunPublisher(
            encoder, [live.publish_all], pipeline=None if live_map is None else live_map.pipe
        )
    try:
        results = acquire_and_write(
            acq,
            args.out,
            force=args.force,
            command="drive",
            via=via,
            inputs={
                "scene": scene.source,
                "path": str(args.path) if args.path else f"default for {scene.name}",
                "via": via,
            },
            live_map=live_map,
            publisher=publisher,
        )
    finally:
        if live is not None:
            live.close()
    print_summary(args.out, results)
    if live_map is not None:
        print_map_summary(live_map)
    return 0
