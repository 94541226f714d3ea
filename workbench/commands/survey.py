"""`workbench survey`: a stationary turret survey (planned tilt sweeps) → range log, cloud, truth."""

from __future__ import annotations

import argparse
from pathlib import Path

from workbench.commands._acquisition import add_common_arguments


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "survey",
        help="survey a scene with the turret: range log, 3D cloud, ground truth",
        description="Plan tilt sweeps at pan stops that cover the plan's field of view within "
        "the turret's limits and speed caps (the plan is printed), run them against the "
        "simulated scene through the virtual LMS291 (or a real LMS with --port), and write "
        "DIR/scans.npz (range log with labels and poses), DIR/cloud.ply (one point per reading), "
        "DIR/ground_truth.npz and DIR/manifest.json.",
    )
    p.add_argument(
        "--plan",
        type=Path,
        default=None,
        help="survey plan TOML (default configs/plans/full.toml: 360 deg, tilt -50 ... 15)",
    )
    add_common_arguments(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from drivers.acquire import Acquisition, load_plan
    from workbench.commands._acquisition import (
        acquire_and_write,
        default_scene,
        lidar_overrides,
        print_summary,
    )
    from workbench.config import CONFIG_DIR, load_robot

    scene_path = args.scene or default_scene()
    plan_path = args.plan or CONFIG_DIR / "plans" / "full.toml"
    robot = load_robot(args.robot)
    acq = Acquisition.survey(
        scene_path,
        load_plan(plan_path),
        robot=robot,
        seed=args.seed,
        model=lidar_overrides(args.lidar),
    )
    via = args.port or args.via
    print(acq.describe())
    results = acquire_and_write(
        acq,
        args.out,
        force=args.force,
        command="survey",
        via=via,
        inputs={"scene": str(scene_path), "plan": str(plan_path), "via": via},
    )
    print_summary(args.out, results)
    return 0
