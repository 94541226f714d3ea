"""`workbench map`: a range log or a live source → filters → height map, terrain, obstacle memory."""

from __future__ import annotations

import argparse
from pathlib import Path

from workbench.outputs import add_force_argument


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "map",
        help="build the height map, terrain gradient, obstacle memory and obstacle list",
        description="Run a source (a range log .npz, a recording .mcap, or a URL: npz://, "
        "sim://SCENE.toml, replay://RUN.mcap, lms:///dev/ttyUSB0) through a filter chain, the "
        "per-beam geometry and the maps of eq. (7), (11)-(13), scan by scan as the robot would. "
        "Writes DIR/map.npz (layers height, height_smoothed, gradient, memory, hits, last_hit, "
        "unknown), DIR/obstacles.json and DIR/manifest.json, and prints a summary.",
    )
    p.add_argument("--input", "-i", required=True, help="range log, recording or source URL")
    p.add_argument("--out", "-o", type=Path, required=True, help="run directory to write")
    group = p.add_mutually_exclusive_group()
    group.add_argument(
        "--filter",
        "-f",
        default=None,
        metavar="NAME",
        help="one filter with its default parameters; 'none' maps every reading (default: the "
        "DAF in motion, configs/filters/daf-pose-sigma-table.toml)",
    )
    group.add_argument(
        "--filters", type=Path, metavar="TOML", help="a filter chain: [[filters]] tables"
    )
    p.add_argument(
        "--config",
        "-c",
        type=Path,
        help="map config TOML (default configs/maps/default.toml; configs/maps/paper.toml is "
        "the paper as printed)",
    )
    p.add_argument("--robot", type=Path, help="robot TOML for the mount (default: morcs1)")
    p.add_argument(
        "--max-obstacles", type=int, default=20, help="obstacles listed in the summary (20)"
    )
    add_force_argument(p, what="the run directory")
    p.set_defaults(run=run)


def _source(text: str) -> tuple[str, int | None]:
    """The URL to open and, for a range log, its number of scans (for the progress bar)."""
    import zipfile

    import numpy as np

    from drivers.sources import split_url

    scheme, target, _ = split_url(text)
    total = None
    if scheme == "npz":
        path = Path(target)
        if not path.exists():
            msg = f"{text}: no such range log"
            raise FileNotFoundError(msg)
        try:
            with np.load(path, allow_pickle=False) as npz:
                total = int(npz["t"].shape[0]) if "t" in npz.files else None
        except (OSError, ValueError, EOFError, zipfile.BadZipFile):
            total = None  # the source says what is wrong with the file
        return (text if "://" in text else f"npz://{text}"), total
    return text, total


def run(args: argparse.Namespace) -> int:
    import time

    import numpy as np

    from workbench import progress
    from workbench.cli import CommandError
    from workbench.config import load_robot
    from workbench.io.mapfile import save_map
    from workbench.io.obstacles import write_obstacles_json
    from workbench.manifest import Manifest
    from workbench.outputs import StagedDir
    from workbench.pipeline import MapPipeline, load_map_config

    # refused now if --out exists (without --force); written beside it, renamed in at the end
    stage = StagedDir(args.out, command="map", force=args.force)
    robot = load_robot(args.robot)
    config = load_map_config(args.config)
    if args.filters is not None:
        from workbench.filters import load_chain

        chain = load_chain(args.filters)
    else:
        from workbench.filters import default_motion_chain

        chain = [{"method": args.filter}] if args.filter else default_motion_chain()
    try:
        pipe = MapPipeline(robot, config, chain)
    except ValueError as err:
        raise CommandError(str(err)) from err
    url, total = _source(args.input)

    from drivers.sources import open_source

    started = time.perf_counter()
    with (
        open_source(url) as blocks,
        progress.bar(total=total, desc="map", unit="scan", leave=False) as bar,
    ):
        for block in blocks:
            pipe.push(block)
            bar.update(block.n_scans)
    layers = pipe.finish()
    elapsed = time.perf_counter() - started
    if pipe.stats.scans_mapped == 0:
        msg = f"{args.input}: the source yielded no scans"
        raise CommandError(msg)

    out = stage.path
    layers.meta.update({"input": str(args.input), "robot": robot.name})
    map_path = save_map(out / "map.npz", layers)
    obstacles_path = write_obstacles_json(out / "obstacles.json", layers)
    known = int((~layers.layers["unknown"]).sum())
    manifest = Manifest(
        out,
        "map",
        inputs={"source": str(args.input), "robot": str(args.robot or "morcs1")},
        config={"map": config.to_dict(), "filters": layers.meta.get("filters")},
    )
    manifest.add_output(map_path, "height map (workbench-map/1 .npz)")
    manifest.add_output(obstacles_path, "obstacle list (JSON)")
    manifest.results["map"] = {
        "scans": pipe.stats.scans_mapped,
        "points": pipe.stats.points,
        "ticks": pipe.stats.ticks,
        "cells": list(layers.shape),
        "cells_known": known,
        "obstacle_cells": int((layers.layers["memory"] >= config.obstacles.min_memory).sum()),
        "obstacles": len(layers.obstacles),
        "seconds": elapsed,
        "scans_per_s": pipe.stats.scans_mapped / elapsed if elapsed > 0 else None,
    }
    manifest.write()  # last, then the whole directory appears at once
    stage.commit()
    map_path, obstacles_path = stage.final_of(map_path), stage.final_of(obstacles_path)

    n_x, n_y = layers.shape
    x0, x1, y0, y1 = layers.extent()
    filters = " + ".join(f["method"] for f in layers.meta.get("filters", [])) or "none"
    print(
        f"{map_path}: {n_x} x {n_y} cells of {100 * layers.cell:g} cm over x {x0:.2f} … {x1:.2f} m, "
        f"y {y0:.2f} … {y1:.2f} m; {known} known ({100 * known / max(n_x * n_y, 1):.1f} %)"
    )
    print(
        f"  {pipe.stats.scans_mapped} scans, {pipe.stats.points} points through {filters}, "
        f"mode {config.mode}, {pipe.stats.ticks} updates, {elapsed:.2f} s "
        f"({pipe.stats.scans_mapped / max(elapsed, 1e-9):.0f} scans/s)"
    )
    print(f"{obstacles_path}: {len(layers.obstacles)} obstacles")
    ranked = sorted(
        layers.obstacles,
        key=lambda o: -(o["max_height"] if o["max_height"] is not None else -np.inf),
    )
    for ob in ranked[: args.max_obstacles]:
        cx, cy = ob["centroid"]
        height = "unknown" if ob["max_height"] is None else f"{ob['max_height']:.3f} m"
        print(
            f"  #{ob['id']:<4d} at ({cx:7.2f}, {cy:7.2f}) m  max height {height}  "
            f"{ob['cells']} cells ({ob['area_m2']:.3f} m²)  memory {ob['memory']}"
        )
    if len(ranked) > args.max_obstacles:
        print(f"  … and {len(ranked) - args.max_obstacles} more")
    return 0
