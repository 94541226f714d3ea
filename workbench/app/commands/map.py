"""`workbench map`: a range log or a live source → filters → height map, terrain, obstacle memory;
or a point cloud from anywhere → the survey form of the same map."""

from __future__ import annotations

import argparse
from pathlib import Path

from workbench.errors import MissingFileError
from workbench.io.rundirs import add_force_argument

#: compile times at least this long are reported (a load from numba's cache takes ~0.2 s)
KERNEL_NOTE_S = 1.0


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "map",
        help="build the height map, terrain gradient, obstacle memory and obstacle list",
        description="Run a source (a range log .npz, a recording .mcap, or a URL: npz://, "
        "sim://SCENE.toml, replay://RUN.mcap, lms:///dev/ttyUSB0) through a filter chain, the "
        "per-beam geometry (the mount the recording carries, or --robot) and the maps of eq. (7), "
        "(11)-(13), scan by scan as the robot would. Or map a point cloud (.pcd ascii/binary/"
        "binary_compressed, .ply, .las/.laz, .e57, .xyz/.txt/.csv) in its survey form: height "
        "map, eq. (11) filling, eq. (12) terrain, one observation per cell (forgetting only when "
        "the points have times) and segmentation; the cloud is copied to DIR/cloud.ply. "
        "Writes DIR/map.npz (layers height, height_smoothed, gradient, memory, hits, last_hit, "
        "unknown), DIR/obstacles.json and DIR/manifest.json, and prints a summary. --live "
        "shows the scans and the map in Foxglove as they are made.",
    )
    p.add_argument(
        "--input",
        "-i",
        required=True,
        action="append",
        help="range log, recording, source URL or point cloud; point clouds may be given "
        "several times, as a directory or as a glob ('tiles/*.laz'): they are mapped as one cloud",
    )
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
    p.add_argument(
        "--cell", type=float, default=None, help="grid cell in metres (overrides the config)"
    )
    p.add_argument(
        "--threshold",
        type=float,
        default=None,
        help="eq. (12) obstacle threshold in metres (overrides the config)",
    )
    p.add_argument(
        "--robot",
        type=Path,
        help="robot TOML for the mount: overrides the recording's own (a recording without one "
        "gets morcs1 with a notice)",
    )
    p.add_argument(
        "--window",
        type=float,
        metavar="M",
        help="map only points within M metres of the robot (horizontally); the others are "
        "dropped and counted (config [grid] window; default: no window)",
    )
    p.add_argument(
        "--range-max",
        type=float,
        metavar="M",
        help="drop (and count) readings farther than M metres; 0 = no limit (config [grid] "
        "range_max; default 80, the LMS291's range)",
    )
    p.add_argument(
        "--max-obstacles", type=int, default=20, help="obstacles listed in the summary (20)"
    )
    p.add_argument(
        "--max-memory",
        type=float,
        metavar="GIB",
        help="point clouds: the memory the map may take, GiB (default: 80 %% of the memory "
        "available); a map that needs more is refused with the cell that fits",
    )
    from workbench.app.commands._foxglove import add_live_argument

    add_live_argument(p)
    add_force_argument(p, what="the run directory")
    p.set_defaults(run=run)


def _source(text: str) -> tuple[str, int | None]:
    """The URL to open and, for a range log, its number of scans (for the progress bar)."""
    import zipfile

    import numpy as np

    from drivers.urlhandler import split_url

    scheme, target, _ = split_url(text)
    total = None
    if scheme == "npz":
        path = Path(target)
        if not path.exists():
            msg = f"{text}: no such range log"
            raise MissingFileError(msg)
        try:
            with np.load(path, allow_pickle=False) as npz:
                total = int(npz["t"].shape[0]) if "t" in npz.files else None
        except (OSError, ValueError, EOFError, zipfile.BadZipFile):
            total = None  # the source says what is wrong with the file
        return (text if "://" in text else f"npz://{text}"), total
    return text, total


def _live_view(args: argparse.Namespace, mount: object, pipe: object) -> tuple[object, object]:
    """With --live: the server and the publisher of the scans and the map as they come (the
    URDF from the input's mount and the robot config's turret limits)."""
    if args.live is None:
        return None, None
    import math

    from drivers.recording import RosEncoder
    from drivers.ros_frames import turret_urdf
    from workbench.app.commands._foxglove import RunPublisher, open_live
    from workbench.app.config import load_robot

    robot = load_robot(args.robot)
    t = robot.turret
    urdf = turret_urdf(
        mount,
        name=robot.name,
        pan_limits=(math.radians(t.pan_min_deg), math.radians(t.pan_max_deg)),
        tilt_limits=(math.radians(t.tilt_min_deg), math.radians(t.tilt_max_deg)),
    )
    encoder = RosEncoder(mount=mount, robot_description=urdf)
    live = open_live(args.live, encoder=encoder, maps=True, wait=args.live_wait)
    return live, RunPublisher(encoder, [live.publish_all], pipeline=pipe)


def _first_and_rest(blocks):
    """The first block of a stream and an iterator over all of it (the first again first)."""
    import itertools

    it = iter(blocks)
    first = next(it, None)
    if first is None:
        return None, iter(())
    return first, itertools.chain([first], it)


def run(args: argparse.Namespace) -> int:
    import glob
    import time

    from workbench.app.cloudmap import map_config_with
    from workbench.app.commands import CommandError
    from workbench.app.rig import resolve_rig
    from workbench.io import progress
    from workbench.io.cloud_readers import is_cloud_path
    from workbench.io.rundirs import StagedDir
    from workbench.maps import DROP_COUNTS, MapPipeline, load_map_config

    config = load_map_config(args.config)
    grid = {
        key: value
        for key, value in (("window", args.window), ("range_max", args.range_max))
        if value is not None
    }
    if grid:
        import dataclasses
        import math

        for key, value in grid.items():
            if not (math.isfinite(value) and value >= 0):
                msg = f"--{key.replace('_', '-')}: must be a number of metres >= 0, got {value!r}"
                raise CommandError(msg)
        config = dataclasses.replace(config, grid=dataclasses.replace(config.grid, **grid))
    inputs = list(args.input)
    if len(inputs) > 1 or any(
        is_cloud_path(v)
        or (Path(v).is_dir() and not (Path(v) / "metadata.yaml").is_file())  # (a ROS 2 bag)
        or ("://" not in v and glob.has_magic(v) and not Path(v).exists())
        for v in inputs
    ):
        stage = StagedDir(args.out, command="map", force=args.force)
        return _run_cloud(args, config, stage)  # the cell and threshold fit to the cloud
    args.input = inputs[0]
    try:
        config = map_config_with(config, cell=args.cell, threshold=args.threshold)
    except ValueError as err:
        raise CommandError(str(err)) from err
    # refused now if --out exists (without --force); written beside it, renamed in at the end
    stage = StagedDir(args.out, command="map", force=args.force)
    from workbench.filters.chainfiles import chosen_chain

    chain = chosen_chain(args.filter, args.filters)
    url, total = _source(args.input)

    from drivers.url import open_source
    from workbench.app.kernels import prepare

    kernel_seconds = prepare()  # compiled on first use, then cached: not part of the scans/s
    started = time.perf_counter()
    live = publisher = None
    try:
        with (
            open_source(url) as blocks,
            progress.bar(total=total, desc="map", unit="scan", leave=False) as bar,
        ):
            first, stream = _first_and_rest(blocks)
            if first is None:
                msg = f"{args.input}: the source yielded no scans"
                raise CommandError(msg)
            rig = resolve_rig(first.meta, args.robot, source=str(args.input))
            try:
                pipe = MapPipeline(rig.mount, config, chain)
            except ValueError as err:
                raise CommandError(str(err)) from err
            live, publisher = _live_view(args, rig.mount, pipe)
            for block in stream:
                pipe.push(block)
                if publisher is not None:
                    publisher.push(block)
                bar.update(block.n_scans)
        layers = pipe.finish()
        if publisher is not None and pipe.stats.scans_mapped:
            publisher.finish(layers)
    finally:
        if live is not None:
            live.close()
    elapsed = time.perf_counter() - started
    if pipe.stats.scans_mapped == 0:
        msg = f"{args.input}: the source yielded no scans"
        raise CommandError(msg)
    layers.meta.update({"input": str(args.input), "robot": rig.name, "rig": rig.as_dict()})
    results = {
        "scans": pipe.stats.scans_mapped,
        "points": pipe.stats.points,
        "ticks": pipe.stats.ticks,
        "dropped": {name: getattr(pipe.stats, name) for name in DROP_COUNTS},
        "seconds": elapsed,
        "scans_per_s": pipe.stats.scans_mapped / elapsed if elapsed > 0 else None,
        "kernel_seconds": kernel_seconds,
    }
    inputs = {"source": str(args.input), "robot": str(args.robot or rig.origin)}
    _write_run(args, stage, config, layers, results, inputs)
    filters = " + ".join(f["method"] for f in layers.meta.get("filters", [])) or "none"
    print(
        f"  {pipe.stats.scans_mapped} scans, {pipe.stats.points} points through {filters}, "
        f"mode {config.mode}, {pipe.stats.ticks} updates, {elapsed:.2f} s "
        f"({pipe.stats.scans_mapped / max(elapsed, 1e-9):.0f} scans/s); mount d0 "
        f"{rig.mount.d0:g} d1 {rig.mount.d1:g} d2 {rig.mount.d2:g} m ({rig.origin})"
    )
    if kernel_seconds is not None and kernel_seconds >= KERNEL_NOTE_S:
        print(
            f"  compiled kernels: {kernel_seconds:.1f} s before the map (first use after an "
            "install or an update; cached for later runs)"
        )
    _print_obstacles(args, layers)
    return 0


def _run_cloud(args: argparse.Namespace, config, stage) -> int:
    """`map --input CLOUD [--input CLOUD …]`: the survey form of the map of every cloud as one
    (`workbench.app.cloudfiles`, `workbench.app.cloudmap`)."""
    import time

    import numpy as np

    from workbench.app.cloudfiles import expand_inputs, read_clouds
    from workbench.app.cloudmap import cloud_defaults, map_point_cloud
    from workbench.app.commands import CommandError
    from workbench.io.cloud_readers import check_points, is_cloud_path
    from workbench.io.georef import Georef
    from workbench.io.ply import write_ply

    if args.filter not in (None, "none") or args.filters is not None:
        msg = "a point cloud is mapped as it is: --filter/--filters work on range readings (drop them)"
        raise CommandError(msg)
    if args.robot is not None:
        msg = "a point cloud is already in world coordinates: --robot does not apply"
        raise CommandError(msg)
    paths = expand_inputs(list(args.input))
    others = [str(p) for p in paths if not is_cloud_path(p)]
    if others:
        msg = f"--input {others[0]}: not a point cloud; several --input are point clouds only"
        raise CommandError(msg)
    if args.max_memory is not None and not args.max_memory > 0:
        msg = f"--max-memory: must be a number of GiB > 0, got {args.max_memory!r}"
        raise CommandError(msg)
    started = time.perf_counter()
    cloud = read_clouds(paths)
    fields = cloud.fields
    source = str(paths[0]) if len(paths) == 1 else f"{len(paths)} clouds ({paths[0].name} …)"
    for note in cloud.notes:
        print(f"  {note}")
    xyz = check_points(fields, source)
    cell = args.cell
    if cell is None and args.config is not None:
        cell = config.grid.cell  # the config's cell, as it says
    config, chosen = cloud_defaults(
        xyz[np.isfinite(xyz).all(axis=1)], config, cell=cell, threshold=args.threshold
    )
    _print_defaults(chosen)
    max_bytes = None if args.max_memory is None else int(args.max_memory * (1 << 30))
    layers = map_point_cloud(fields, config, source=source, max_bytes=max_bytes)
    if cloud.crs is not None:
        georef = Georef(crs=cloud.crs)
        layers.meta["georef"] = georef.to_meta()
        layers.meta["crs"] = cloud.crs
    layers.meta["inputs"] = [str(p) for p in paths]
    elapsed = time.perf_counter() - started
    # the cloud beside the map (export/render/report take the run directory)
    keep = {
        k: v
        for k, v in fields.items()
        if np.asarray(v).ndim == 1 and np.asarray(v).dtype.kind in "fiub"
    }
    for k, v in list(keep.items()):
        if v.dtype == np.bool_ or v.dtype.str.lstrip("<>|=") not in _PLY_OK:
            keep[k] = v.astype(np.float64 if v.dtype.kind == "f" else np.int32)
    names = " ".join(p.name for p in paths[:4]) + (" …" if len(paths) > 4 else "")
    cloud_path = write_ply(
        stage.path / "cloud.ply", keep, comments=(f"workbench map --input {names}",)
    )
    results = {
        "points": layers.meta.get("points"),
        "points_in": layers.meta.get("points_in"),
        "points_not_finite": layers.meta.get("points_not_finite"),
        "points_per_file": dict(zip((str(p) for p in paths), cloud.points_per_file, strict=True)),
        "fields": sorted(fields),
        "memory": layers.meta.get("memory"),
        "memory_estimate_bytes": layers.meta.get("memory_estimate_bytes"),
        "crs": cloud.crs,
        "cell_from": chosen["cell_from"],
        "threshold_from": chosen["threshold_from"],
        "seconds": elapsed,
    }
    inputs = {"cloud": str(paths[0])} if len(paths) == 1 else {"clouds": [str(p) for p in paths]}
    args.input = source
    _write_run(
        args, stage, config, layers, results, inputs, extra=[(cloud_path, "cloud", "cloud (PLY)")]
    )
    print(
        f"  {layers.meta.get('points')} of {layers.meta.get('points_in')} points mapped "
        f"(survey form, mode {config.mode}, threshold {config.terrain.threshold:g} m), "
        f"{elapsed:.2f} s; {stage.final_of(cloud_path)}"
    )
    _print_obstacles(args, layers)
    return 0


def _print_defaults(chosen: dict) -> None:
    """The cell and the threshold a cloud is mapped at, and where they come from."""
    import math

    spacing = chosen.get("spacing")
    known = spacing is not None and math.isfinite(spacing)
    cell_from = {
        "spacing": f"from the point spacing {spacing or 0:.3g} m (median nearest neighbour)",
        "--cell": "--cell",
        "config": "the config's" + (f" (point spacing {spacing:.3g} m)" if known else ""),
    }[chosen["cell_from"]]
    threshold_from = {
        "scaled": "a 26.6° slope over the cell",
        "--threshold": "--threshold",
        "config": "the config's",
    }[chosen["threshold_from"]]
    print(
        f"  cell {chosen['cell']:g} m ({cell_from}; --cell to change), threshold "
        f"{chosen['threshold']:g} m ({threshold_from}; --threshold to change)"
    )


_PLY_OK = ("f4", "f8", "i1", "u1", "i2", "u2", "i4", "u4")


def _write_run(args, stage, config, layers, results, inputs, extra=()) -> None:
    from workbench.io.manifest import Manifest
    from workbench.io.mapfile import save_map
    from workbench.io.obstacles import write_obstacles_json
    from workbench.maps import map_counts

    out = stage.path
    layers.meta.setdefault("input", str(args.input))
    map_path = save_map(out / "map.npz", layers)
    obstacles_path = write_obstacles_json(out / "obstacles.json", layers)
    counts = map_counts(layers, config.obstacles.min_memory)
    known = counts["cells_known"]
    manifest = Manifest(
        out,
        "map",
        inputs=inputs,
        config={"map": config.to_dict(), "filters": layers.meta.get("filters")},
    )
    manifest.add_output(map_path, "height map (workbench-map/1 .npz)")
    manifest.add_output(obstacles_path, "obstacle list (JSON)")
    for path, kind, _ in extra:
        manifest.add_output(path, kind)
    manifest.results["map"] = {
        **results,
        **counts,
    }
    manifest.write()  # last, then the whole directory appears at once
    stage.commit()
    map_path, obstacles_path = stage.final_of(map_path), stage.final_of(obstacles_path)
    n_x, n_y = layers.shape
    x0, x1, y0, y1 = layers.extent()
    print(
        f"{map_path}: {n_x} x {n_y} cells of {100 * layers.cell:g} cm over x {x0:.2f} … {x1:.2f} m, "
        f"y {y0:.2f} … {y1:.2f} m; {known} known ({100 * known / max(n_x * n_y, 1):.1f} %)"
    )
    if layers.regions:
        print(
            f"  a sparse map: {counts['regions']} regions, {counts['cells_total']} cells held "
            f"(the main one above; the others in the same map.npz)"
        )
    dropped = results.get("dropped") or {}
    if any(dropped.values()):
        print(
            f"  dropped: {dropped['dropped_range']} readings beyond {config.grid.range_max:g} m, "
            f"{dropped['dropped_window']} points outside the {config.grid.window:g} m window, "
            f"{dropped['dropped_reach']} beyond the grid's reach"
        )
    print(f"{obstacles_path}: {counts['obstacles']} obstacles")


def _print_obstacles(args, layers) -> None:
    import numpy as np

    obstacles = [ob for r in layers.all_regions() for ob in r.obstacles]
    ranked = sorted(
        obstacles,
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
