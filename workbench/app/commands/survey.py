"""`workbench survey`: a stationary turret survey (planned tilt sweeps) → range log, cloud, truth;
at several stations, one run directory per station (then `workbench register`)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any

from workbench.app.commands._acquisition import add_common_arguments


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "survey",
        help="survey a scene with the turret: range log, 3D cloud, ground truth",
        description="Plan tilt sweeps at pan stops that cover the plan's field of view within "
        "the turret's limits and speed caps (the plan is printed), run them against the "
        "simulated scene through the virtual LMS291 (or a real LMS with --port), and write "
        "DIR/scans.npz (range log with labels and poses), DIR/cloud.ply (one point per reading), "
        "DIR/ground_truth.npz and DIR/manifest.json. With stations (--station, repeatable, or "
        "[[stations]] x, y, heading_deg tables in the plan) the survey runs at each station "
        "into DIR/station-NN/ and writes DIR/stations.json: the pose each run records is the "
        "planned station (a survey's initial guess), the simulated robot really stands within "
        "--station-error of it (station 1 is the datum, exact); `workbench register "
        "DIR/station-* --out REG` recovers the true poses and merges the stations.",
    )
    p.add_argument(
        "--plan",
        type=Path,
        default=None,
        help="survey plan TOML (default configs/plans/full.toml: 360 deg, tilt -50 ... 15)",
    )
    p.add_argument(
        "--station",
        action="append",
        default=[],
        metavar="X,Y,HEADING_DEG",
        help="a survey station in the scene (m, m, deg; repeatable): one run per station",
    )
    p.add_argument(
        "--station-error",
        default="0.05,1.0",
        metavar="M,DEG",
        help="simulator, several stations: standard deviations of where the robot really stands "
        "(x, y in m; heading in deg) against the planned station, seeded by --seed; station 1 "
        "is exact (default 0.05,1.0)",
    )
    add_common_arguments(p)
    p.set_defaults(run=run)


class _PlannedStation:
    """A stationary robot that believes it stands at the planned station: the true pose is the
    wrapped robot's, `odometry_pose` (what the range log records) the plan's."""

    def __init__(self, robot: Any, planned: tuple[float, float, float]) -> None:
        self._robot = robot
        self._planned = planned

    def __getattr__(self, name: str) -> Any:
        return getattr(self._robot, name)

    def odometry_pose(self, t):
        import numpy as np

        true = self._robot.true_pose(t)
        out = np.array(true, dtype=np.float64, copy=True)
        out[..., 0], out[..., 1], out[..., 3] = self._planned
        return out


def _parse_triple(text: str, what: str) -> tuple[float, ...]:
    from workbench.app.commands import CommandError

    try:
        values = tuple(float(v) for v in text.split(","))
    except ValueError as err:
        msg = f"{what} {text!r}: expected numbers separated by commas"
        raise CommandError(msg) from err
    if not all(math.isfinite(v) for v in values):
        msg = f"{what} {text!r}: numbers must be finite"
        raise CommandError(msg)
    return values


def _plan_and_stations(path: Path) -> tuple[Any, list[tuple[float, float, float]]]:
    """The plan of `path` and its [[stations]] tables (x, y, heading_deg)."""
    from drivers.acquire import SurveyPlanConfig
    from workbench.schema import ConfigError, from_mapping, read_toml

    data = dict(read_toml(path))
    raw = data.pop("stations", [])
    if not isinstance(raw, list):
        raise ConfigError(str(path), "stations", "must be an array of tables [[stations]]")
    stations = []
    for k, table in enumerate(raw):
        key = f"stations[{k}]"
        if not isinstance(table, dict):
            raise ConfigError(str(path), key, "must be a table with x, y, heading_deg")
        unknown = sorted(set(table) - {"x", "y", "heading_deg"})
        if unknown:
            raise ConfigError(str(path), f"{key}.{unknown[0]}", "unknown key (x, y, heading_deg)")
        try:
            x, y = float(table["x"]), float(table["y"])
        except KeyError as err:
            raise ConfigError(str(path), f"{key}.{err.args[0]}", "missing key (required)") from err
        stations.append((x, y, float(table.get("heading_deg", 0.0))))
    return from_mapping(data, SurveyPlanConfig, source=str(path)), stations


def run(args: argparse.Namespace) -> int:
    from drivers.acquire import Acquisition
    from workbench.app.commands._acquisition import (
        acquire_and_write,
        default_scene,
        lidar_overrides,
        print_summary,
    )
    from workbench.app.config import load_robot
    from workbench.resources import CONFIG_DIR

    scene_path = args.scene or default_scene()
    plan_path = args.plan or CONFIG_DIR / "plans" / "full.toml"
    plan, stations = _plan_and_stations(plan_path)
    for text in args.station:
        triple = _parse_triple(text, "--station")
        if len(triple) != 3:
            from workbench.app.commands import CommandError

            msg = f"--station {text!r}: expected X,Y,HEADING_DEG"
            raise CommandError(msg)
        stations.append(triple)  # type: ignore[arg-type]
    robot = load_robot(args.robot)
    via = args.port or args.via
    if not stations:
        acq = Acquisition.survey(
            scene_path, plan, robot=robot, seed=args.seed, model=lidar_overrides(args.lidar)
        )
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
    return _run_stations(args, scene_path, plan, plan_path, stations, robot, via)


def _run_stations(args, scene_path, plan, plan_path, stations, robot, via) -> int:
    import json

    import numpy as np

    from drivers.acquire import Acquisition
    from drivers.sim.scene import scene_from_mapping
    from workbench.app.commands._acquisition import (
        acquire_and_write,
        lidar_overrides,
        print_summary,
    )
    from workbench.io.manifest import Manifest
    from workbench.schema import read_toml

    error = _parse_triple(args.station_error, "--station-error")
    if len(error) != 2 or min(error) < 0:
        from workbench.app.commands import CommandError

        msg = f"--station-error {args.station_error!r}: expected M,DEG (>= 0)"
        raise CommandError(msg)
    sim = args.port is None
    gen = np.random.default_rng([args.seed, 13])
    scene_data = read_toml(scene_path)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    records = []
    manifest = Manifest(
        out,
        "survey",
        inputs={"scene": str(scene_path), "plan": str(plan_path), "via": via},
        config={"stations": [list(s) for s in stations], "station_error": list(error)},
        seeds={"simulator": args.seed, "stations": [args.seed, 13]},
    )
    for k, (x, y, heading_deg) in enumerate(stations):
        dx, dy, dh = (0.0, 0.0, 0.0)
        if sim and k > 0:
            dx, dy = gen.normal(0.0, error[0], 2)
            dh = float(gen.normal(0.0, error[1]))
        true = (x + float(dx), y + float(dy), heading_deg + dh)
        data = dict(scene_data)
        data["station"] = {"x": true[0], "y": true[1], "heading_deg": true[2]}
        scene = scene_from_mapping(
            data, source=str(scene_path), base_dir=Path(scene_path).resolve().parent
        )
        acq = Acquisition.survey(
            scene, plan, robot=robot, seed=args.seed + k, model=lidar_overrides(args.lidar)
        )
        acq.robot = _PlannedStation(acq.robot, (x, y, math.radians(heading_deg)))
        run_dir = out / f"station-{k + 1:02d}"
        if k == 0:
            print(acq.describe())
        print(
            f"station {k + 1}: planned ({x:.3f}, {y:.3f}) m, {heading_deg:.2f} deg"
            + (f"; really at ({true[0]:.3f}, {true[1]:.3f}) m, {true[2]:.2f} deg" if sim else "")
        )
        results = acquire_and_write(
            acq,
            run_dir,
            force=args.force,
            command="survey",
            via=via,
            inputs={
                "scene": str(scene_path),
                "plan": str(plan_path),
                "via": via,
                "station": json.dumps([x, y, heading_deg]),
            },
        )
        print_summary(run_dir, results)
        records.append(
            {
                "station": k + 1,
                "run": run_dir.name,
                "planned": {"x": x, "y": y, "heading_deg": heading_deg},
                "true": ({"x": true[0], "y": true[1], "heading_deg": true[2]} if sim else None),
                "scans": results["scans"],
                "points": results["points"],
            }
        )
    from workbench.atomic import atomic_path

    path = out / "stations.json"
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps({"stations": records}, indent=2) + "\n")
    manifest.add_output(path, "stations (planned and true poses)")
    manifest.results["survey"] = {"stations": len(records)}
    manifest.write()
    print(f"{path}: {len(records)} stations; merge them with")
    print(f"  workbench register {out}/station-* --out {out}/registered")
    return 0
