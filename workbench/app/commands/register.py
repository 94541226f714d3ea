"""`workbench register`: several stations' runs → one registered cloud and map, each station's
pose and fitness (Open3D ICP; FPFH + RANSAC without a guess)."""

from __future__ import annotations

import argparse
import math
from pathlib import Path
from typing import Any


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "register",
        help="register survey stations (runs, range logs or clouds) into one cloud and map",
        description="Register the clouds of several survey stations to the first (the datum) "
        "with Open3D ICP (point-to-plane, or generalised ICP), coarse to fine, starting from "
        "each station's recorded pose (the initial guess: a planned station, odometry, a 3DTK "
        ".pose), or from FPFH features + RANSAC with --no-guess. Each RUN is a run directory "
        "(cloud.ply, else scans.npz through its own mount), a range log .npz or a point cloud. "
        "Writes DIR/stations.json (each station's pose, correction, ICP fitness and inlier "
        "RMSE, overlap and RMSE against the other stations before and after; the error against "
        "the simulator's true pose when the run has ground_truth.npz), DIR/cloud.ply (all "
        "stations, a `station` field), DIR/map.npz + DIR/obstacles.json (the survey map of the "
        "merged cloud) and DIR/manifest.json.",
    )
    p.add_argument("runs", nargs="+", type=Path, metavar="RUN", help="stations, datum first")
    p.add_argument("--out", "-o", type=Path, required=True, help="directory to write")
    from workbench.io.rundirs import add_force_argument

    add_force_argument(p, what="the run directory of an earlier register")
    p.add_argument(
        "--method",
        choices=("point-to-plane", "generalized"),
        default="point-to-plane",
        help="ICP variant (default point-to-plane)",
    )
    p.add_argument("--voxel", type=float, default=0.03, help="registration voxel in m (0.03)")
    p.add_argument(
        "--no-guess",
        action="store_true",
        help="no initial guess: ignore the recorded poses (every station starts at the datum's) "
        "and start from FPFH features + RANSAC",
    )
    p.add_argument(
        "--max-distance",
        type=float,
        default=None,
        help="first ICP correspondence distance in m (default 6 voxels; 3 with --no-guess)",
    )
    p.add_argument(
        "--overlap-distance",
        type=float,
        default=None,
        help="distance for the overlap RMSE before/after in m (default 2 voxels)",
    )
    p.add_argument(
        "--min-range",
        type=float,
        default=0.0,
        help="drop points closer than this to their scanner (m; the robot's own body)",
    )
    p.add_argument("--robot", type=Path, help="robot TOML for range logs (overrides their mount)")
    p.add_argument("--cell", type=float, default=None, help="cell of the merged map in m")
    p.add_argument(
        "--threshold", type=float, default=None, help="eq. (12) threshold of the merged map in m"
    )
    p.set_defaults(run=run)


def _station(path: Path, robot: Path | None, min_range: float) -> dict[str, Any]:
    """points (n, 3) in the guessed frame, the guess (4, 4), the true pose when known."""
    import numpy as np

    from workbench.app.commands import CommandError
    from workbench.io.cloud_readers import is_cloud_path, read_cloud
    from workbench.survey.registration import guess_matrix

    block = None
    truth = None
    fields = None
    if path.is_dir():
        from workbench.io.runs import find_run

        run = find_run(path)
        block = run.load_block()
        if run.cloud is not None and robot is None:
            fields = run.load_cloud()
        if run.ground_truth is not None:
            with np.load(run.ground_truth, allow_pickle=False) as gt:
                if "true_pose" in gt.files:
                    truth = np.asarray(gt["true_pose"])[0]
        if block is None and fields is None:
            msg = f"{path}: the run has neither cloud.ply nor a range log"
            raise CommandError(msg)
    elif path.suffix.lower() == ".npz":
        from workbench.rangelog import load_range_log

        block = load_range_log(path)
    elif is_cloud_path(path):
        fields = read_cloud(path)
    else:
        msg = f"{path}: not a run directory, range log (.npz) or point cloud"
        raise CommandError(msg)
    if fields is None:
        from workbench.app.rig import resolve_rig
        from workbench.cloud import block_to_cloud

        rig = resolve_rig(block.meta, robot, source=str(path))
        fields = block_to_cloud(block, rig.mount)
    pts = np.column_stack([np.asarray(fields[a], np.float64) for a in "xyz"])
    keep = np.isfinite(pts).all(axis=1)
    if "keep" in fields:
        keep &= np.asarray(fields["keep"]) != 0
    if min_range > 0 and "range" in fields:
        keep &= np.asarray(fields["range"]) >= min_range
    pose = None
    if block is not None and block.pose is not None:
        pose = block.pose[0]
        if not np.allclose(block.pose, pose[None, :]):
            import logging

            logging.getLogger(__name__).warning(
                "%s: the pose changes during the scan; its first pose is the station's guess",
                path,
            )
    return {
        "name": path.stem if path.is_file() else path.name,
        "points": pts[keep],
        "fields": {k: np.asarray(v)[keep] for k, v in fields.items() if np.ndim(v) == 1},
        "guess": guess_matrix(pose),
        "truth": truth,
    }


def run(args: argparse.Namespace) -> int:
    import json
    import time

    import numpy as np

    from workbench.app.cloudmap import map_config_with, map_point_cloud
    from workbench.app.commands import CommandError
    from workbench.atomic import atomic_path
    from workbench.geometry import pose_matrix
    from workbench.io.manifest import Manifest
    from workbench.io.mapfile import save_map
    from workbench.io.obstacles import write_obstacles_json
    from workbench.io.ply import write_ply
    from workbench.maps import load_map_config
    from workbench.survey.registration import (
        RegistrationError,
        pose_from_matrix,
        register_clouds,
        transform_points,
    )

    if len(args.runs) < 2:
        msg = "register needs at least two stations"
        raise CommandError(msg)
    if not (args.voxel > 0):
        msg = f"--voxel must be > 0 m, got {args.voxel}"
        raise CommandError(msg)
    for path in args.runs:
        if not path.exists():
            msg = f"{path}: no such run, range log or cloud"
            raise CommandError(msg)
    from workbench.io.rundirs import StagedDir

    # refused now if --out exists (without --force); written beside it, renamed in at the end
    stage = StagedDir(args.out, command="register", force=args.force)
    started = time.perf_counter()
    stations = [_station(p, args.robot, args.min_range) for p in args.runs]
    if len({s["name"] for s in stations}) < len(stations):  # DIR/scans.npz, DIR2/scans.npz
        for s, p in zip(stations, args.runs, strict=True):
            s["name"] = f"{p.parent.name}/{p.name}" if p.is_file() else str(p)
    if args.no_guess:
        # no initial guess: every station as if it stood where the datum stands
        datum = stations[0]["guess"]
        for s in stations[1:]:
            s["points"] = transform_points(s["points"], datum @ np.linalg.inv(s["guess"]))
            s["guess"] = datum
    try:
        fits = register_clouds(
            [s["points"] for s in stations],
            [s["guess"] for s in stations],
            names=[s["name"] for s in stations],
            voxel=args.voxel,
            method=args.method,
            global_init=args.no_guess,
            max_correspondence=args.max_distance,
            overlap_distance=args.overlap_distance,
        )
    except RegistrationError as err:
        raise CommandError(str(err)) from err
    elapsed = time.perf_counter() - started
    out = stage.path
    records = []
    for s, fit in zip(stations, fits, strict=True):
        rec = fit.as_dict()
        if s["truth"] is not None:
            true_m = pose_matrix(s["truth"])
            err = np.linalg.inv(true_m) @ fit.matrix
            guess_err = np.linalg.inv(true_m) @ fit.guess
            rec["truth"] = {
                "pose": [float(v) for v in s["truth"]],
                "error_m": float(np.linalg.norm(fit.matrix[:3, 3] - true_m[:3, 3])),
                "error_deg": _angle_deg(err),
                "guess_error_m": float(np.linalg.norm(fit.guess[:3, 3] - true_m[:3, 3])),
                "guess_error_deg": _angle_deg(guess_err),
            }
        records.append(rec)
    # the merged cloud and its survey map
    merged: dict[str, np.ndarray] = {}
    names = set.intersection(*(set(s["fields"]) for s in stations)) - {"x", "y", "z"}
    parts_xyz = [
        transform_points(s["points"], fit.correction) for s, fit in zip(stations, fits, strict=True)
    ]
    xyz = np.concatenate(parts_xyz)
    merged["x"], merged["y"], merged["z"] = xyz[:, 0], xyz[:, 1], xyz[:, 2]
    for name in sorted(names):
        arrays = [np.asarray(s["fields"][name]) for s in stations]
        if all(a.dtype.kind in "fiu" and a.dtype == arrays[0].dtype for a in arrays):
            merged[name] = np.concatenate(arrays)
    merged["station"] = np.concatenate(
        [np.full(len(p), k + 1, np.int32) for k, p in enumerate(parts_xyz)]
    )
    cloud_path = write_ply(out / "cloud.ply", merged, comments=("workbench register",))
    config = map_config_with(load_map_config(None), cell=args.cell, threshold=args.threshold)
    layers = map_point_cloud(merged, config, source=out / "cloud.ply", use_times=False)
    map_path = save_map(out / "map.npz", layers)
    obstacles_path = write_obstacles_json(out / "obstacles.json", layers)
    stations_path = out / "stations.json"
    summary = {
        "method": args.method,
        "voxel_m": args.voxel,
        "global_init": args.no_guess,
        "seconds": elapsed,
        "stations": records,
    }
    with atomic_path(stations_path) as tmp:
        tmp.write_text(json.dumps(summary, indent=2, default=float) + "\n")
    manifest = Manifest(
        out,
        "register",
        inputs={"runs": [str(p) for p in args.runs]},
        config={
            "method": args.method,
            "voxel": args.voxel,
            "no_guess": args.no_guess,
            "max_distance": args.max_distance,
            "min_range": args.min_range,
            "map": config.to_dict(),
        },
    )
    manifest.add_output(stations_path, "station poses and fitness")
    manifest.add_output(cloud_path, "cloud", points=int(xyz.shape[0]))
    manifest.add_output(map_path, "height map (workbench-map/1 .npz)")
    manifest.add_output(obstacles_path, "obstacle list (JSON)")
    manifest.results["register"] = {
        "stations": [
            {
                k: r[k]
                for k in (
                    "name",
                    "fitness",
                    "rmse_before_m",
                    "rmse_after_m",
                    "plane_rmse_before_m",
                    "plane_rmse_after_m",
                )
            }
            | (
                {"error_m": r["truth"]["error_m"], "error_deg": r["truth"]["error_deg"]}
                if "truth" in r
                else {}
            )
            for r in records
        ],
        "seconds": elapsed,
    }
    manifest.write()  # last, then the directory is renamed into place
    stage.commit()
    for rec, fit in zip(records, fits, strict=True):
        p = pose_from_matrix(fit.matrix)
        line = (
            f"{rec['name']}: pose ({p[0]:.3f}, {p[1]:.3f}, {p[2]:.3f}) m, heading "
            f"{math.degrees(p[3]):.2f} deg; fitness {rec['fitness']:.3f}, overlap RMSE "
            f"{_mm(rec['rmse_before_m'])} -> {_mm(rec['rmse_after_m'])} mm (point-to-plane "
            f"{_mm(rec['plane_rmse_before_m'])} -> {_mm(rec['plane_rmse_after_m'])} mm)"
        )
        if "truth" in rec:
            t = rec["truth"]
            line += (
                f"; vs truth {100 * t['error_m']:.2f} cm / {t['error_deg']:.3f} deg "
                f"(guess {100 * t['guess_error_m']:.1f} cm / {t['guess_error_deg']:.2f} deg)"
            )
        print(line)
    final = stage.final_of
    print(
        f"{final(stations_path)}\n{final(cloud_path)}: {xyz.shape[0]} points\n"
        f"{final(map_path)}\n{final(obstacles_path)}"
    )
    return 0


def _mm(v: float) -> str:
    return "n/a" if v is None or not math.isfinite(v) else f"{1000 * v:.1f}"


def _angle_deg(m) -> float:
    import numpy as np

    c = (float(np.trace(np.asarray(m)[:3, :3])) - 1.0) / 2.0
    return math.degrees(math.acos(max(-1.0, min(1.0, c))))
