"""`workbench export`: a range log, cloud, map or run directory in any format of DESIGN §8."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Any, NamedTuple

from workbench.io.rundirs import add_force_argument


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "export",
        help="write clouds, maps, obstacle maps and meshes for other tools",
        description="Export INPUT (a range log .npz, a cloud .ply/.pcd/.las, a map .npz or a run "
        "directory) as FMT: clouds ply pcd las; range log rangelog; maps map geotiff asc png16 "
        "height-png obstacles-png nav2 nav2-raw nav2-scale obstacles-json geojson (WGS 84: needs "
        "--crs) gpkg; meshes mesh-ply obj stl (Z up) glb (+Y up, as glTF) (terrain mesh from a "
        "map, surface mesh from a cloud); a run directory also mcap (--out run.mcap, ROS 2 "
        "messages for rosbags, ros2 bag and Foxglove: its scans, /tf, URDF, cloud, height map, "
        "obstacle memory and obstacles). The format defaults to the suffix of --out (.las or "
        ".laz for LAS). '--format all' writes the whole bundle (run.mcap included; GeoJSON only "
        "with --crs) into the folder --out. "
        "manifest.json beside the output lists every file with its hash.",
    )
    p.add_argument("input", type=Path, nargs="?", help="range log, cloud, map or run directory")
    p.add_argument(
        "--out",
        "-o",
        type=Path,
        help="output file (a folder for --format all; a .mcap for the run in Foxglove)",
    )
    p.add_argument("--format", "-f", dest="fmt", default=None, help="format name, or 'all'")
    p.add_argument("--list", action="store_true", help="list the formats and exit")
    p.add_argument(
        "--layer",
        default=None,
        help="map layer for asc/png16/height-png (default height); for nav2*: avoidance "
        "(default, the segmentation for avoidance) or memory (the raw eq. 13 memory)",
    )
    p.add_argument("--layers", default=None, help="comma-separated GeoTIFF bands (default height)")
    p.add_argument("--voxel", type=float, default=None, help="down-sample clouds to this voxel (m)")
    p.add_argument("--normals", type=float, default=None, help="add normals, search radius (m)")
    p.add_argument("--ascii", action="store_true", help="PCD with DATA ascii")
    p.add_argument("--organized", action="store_true", help="PCD in the range image's layout")
    p.add_argument(
        "--pcd-compression",
        choices=("none", "lzf"),
        default="none",
        help="PCD DATA binary_compressed (LZF, PCL's default for large clouds) with 'lzf'",
    )
    p.add_argument(
        "--method",
        choices=("poisson", "ball-pivoting"),
        default=None,
        help="surface mesh from the cloud instead of the terrain mesh from the map",
    )
    p.add_argument("--depth", type=int, default=None, help="Poisson octree depth (default 8)")
    p.add_argument(
        "--timeout",
        type=float,
        default=None,
        metavar="S",
        help="seconds a Poisson or ball-pivoting run may take before it is stopped with an error "
        "(default 300; 0: no limit)",
    )
    p.add_argument("--robot", type=Path, default=None, help="robot config TOML (mount offsets)")
    p.add_argument(
        "--crs",
        default=None,
        metavar="EPSG:N",
        help="georeference the GIS outputs (GeoTIFF, ASCII grid, LAS, GeoJSON in WGS 84, "
        "GeoPackage) in this projected CRS; default: one local engineering frame for all",
    )
    p.add_argument(
        "--origin",
        default=None,
        metavar="E,N[,HEADING]",
        help="with --crs: where the map frame's (0, 0) lies (metres of the CRS) and the map's +x "
        "axis, degrees counter-clockwise from grid east (default 0,0,0)",
    )
    add_force_argument(p, what="the output file (or the bundle folder of --format all)")
    p.set_defaults(run=run)


def _georef(args: argparse.Namespace) -> Any:
    from workbench.app.commands import CommandError
    from workbench.io.georef import Georef, GeorefError, parse_origin

    if args.crs is None and args.origin is None:
        return None
    if args.crs is None:
        msg = f"--origin {args.origin} needs --crs (the CRS its metres are in, e.g. EPSG:32633)"
        raise CommandError(msg)
    try:
        e, n, heading = parse_origin(args.origin) if args.origin else (0.0, 0.0, 0.0)
        return Georef(crs=args.crs, easting=e, northing=n, heading=heading)
    except GeorefError as err:
        raise CommandError(str(err)) from err


def _run_georef(path: Path) -> Any:
    """The CRS a run's map carries (a cloud that came with one: `map --input` of a LAS with a
    CRS), so every export of the run (the cloud's LAS too) is in it without --crs; or None."""
    from workbench.errors import WorkbenchError
    from workbench.io.georef import georef_of
    from workbench.io.runs import find_run

    try:
        layers = find_run(path).load_map()
    except WorkbenchError:
        return None  # the export itself says what is wrong with the run
    if layers is None:
        return None
    georef = georef_of(layers)
    return None if georef.is_local else georef


MCAP_DESCRIPTION = (
    "a run as one MCAP of ROS 2 messages (rosbags, ros2 bag, Foxglove): scans, /tf, URDF, "
    "cloud, height map, memory, obstacles"
)


class Exported(NamedTuple):
    """An output that is not in the format registry (the MCAP of a run): the fields of
    `workbench.io.Exported` that the manifest needs."""

    format: str
    paths: tuple[Path, ...]
    info: dict[str, Any]


def _options(args: argparse.Namespace, fmt: Any) -> dict[str, Any]:
    opts: dict[str, Any] = {}
    if args.layer and "layer" in fmt.options:
        opts["layer"] = args.layer
    if args.layers and "layer_names" in fmt.options:
        opts["layer_names"] = tuple(s.strip() for s in args.layers.split(",") if s.strip())
    if fmt.kind == "cloud":
        opts["voxel"] = args.voxel
        opts["normals"] = args.normals
    if fmt.name == "pcd":
        if args.ascii and args.pcd_compression != "none":
            from workbench.app.commands import CommandError

            msg = "--ascii and --pcd-compression lzf exclude each other"
            raise CommandError(msg)
        opts["data"] = (
            "ascii"
            if args.ascii
            else "binary_compressed"
            if args.pcd_compression == "lzf"
            else "binary"
        )
        opts["organized"] = args.organized
    if fmt.kind == "mesh" or args.method is not None:  # a method always means a mesh
        opts["method"] = args.method
        opts["depth"] = args.depth
        opts["timeout"] = args.timeout
        opts["voxel"] = args.voxel
    return opts


def run(args: argparse.Namespace) -> int:
    from workbench.app.commands import CommandError
    from workbench.io import progress
    from workbench.io.manifest import Manifest
    from workbench.io.registry import export, format_for, formats, load
    from workbench.io.rundirs import StagedDir, check_file
    from workbench.io.runs import export_bundle, find_run

    if args.list:
        for f in formats().values():
            print(f"{f.name:15s} {' '.join(f.suffixes):12s} {f.kind:6s} {f.description}")
        print(f"{'mcap':15s} {'.mcap':12s} {'run':6s} {MCAP_DESCRIPTION}")
        return 0
    if args.input is None or args.out is None:
        msg = "export needs INPUT and --out (or --list)"
        raise CommandError(msg)
    if not args.input.exists():
        msg = f"{args.input}: no such file or directory"
        raise CommandError(msg)
    from workbench.app.rig import default_mount, robot_mount

    mount = robot_mount(args.robot)
    out = args.out
    georef = _georef(args)
    if georef is None and args.input.is_dir():
        georef = _run_georef(args.input)
    stage = None
    wants_mcap = args.fmt == "mcap" or (args.fmt is None and out.suffix.lower() == ".mcap")

    def run_mcap(target: Path) -> Exported:
        from workbench.app.commands._foxglove import export_run_mcap
        from workbench.app.config import load_robot

        if not args.input.is_dir():
            msg = f"{args.input}: the MCAP export takes a run directory"
            raise CommandError(msg)
        target.parent.mkdir(parents=True, exist_ok=True)
        try:
            path, info = export_run_mcap(args.input, target, robot=load_robot(args.robot))
        except FileNotFoundError as err:
            raise CommandError(str(err)) from err
        return Exported("mcap", (path,), info)

    if wants_mcap:
        check_file(out, force=args.force)
        results = [run_mcap(out)]
    elif args.fmt == "all":
        if not args.input.is_dir():
            msg = "--format all needs a run directory as INPUT"
            raise CommandError(msg)
        stage = StagedDir(out, command="export", force=args.force)  # renamed into place at the end
        with progress.step(f"export: every format of {args.input} -> {out}"):
            results = export_bundle(
                args.input,
                stage.path,
                mount=mount,
                default_mount=default_mount,
                georef=georef,
            )
        if not results:
            msg = f"{args.input}: nothing to export (no range log, cloud or map found)"
            raise CommandError(msg)
        results.append(run_mcap(stage.path / "run.mcap"))
    else:
        check_file(out, force=args.force)
        if args.input.is_dir():
            run_dir = find_run(args.input)
            fmt = format_for(out, "mesh" if args.method else None, args.fmt)
            if fmt.kind == "mesh" and args.method is None:
                obj = run_dir.load_map()
            elif fmt.kind == "block":
                obj = run_dir.load_block()
            elif fmt.kind == "map":
                obj = run_dir.load_map()
            else:
                obj = run_dir.load_cloud(mount, default_mount)
            if obj is None:
                msg = f"{args.input}: the run has no input for format {fmt.name} (a {fmt.kind})"
                raise CommandError(msg)
            run_time_origin = run_dir.time_origin() if fmt.name == "las" else None
        else:
            obj = load(args.input)
            fmt = format_for(out, "mesh" if args.method else _kind(obj, args), args.fmt)
            run_time_origin = None
        if fmt.kind == "mesh" and args.method is not None and hasattr(obj, "layers"):
            msg = "--method builds a surface mesh from a cloud; INPUT is a map (drop --method for the terrain mesh)"
            raise CommandError(msg)
        opts = _options(args, fmt)
        opts["default_mount"] = default_mount
        if mount is not None:
            opts["mount"] = mount
        if run_time_origin is not None:  # the bundle's time base: adjusted standard GPS time
            opts["time_origin"] = run_time_origin
        if georef is not None:
            from workbench.io.georef import georeference

            if hasattr(obj, "layers"):
                obj = georeference(obj, georef)
            if fmt.name == "las":
                opts["georef"] = georef
        with progress.step(f"export: {fmt.name} -> {out}"):
            results = [export(obj, out, fmt.name, **opts)]
    run_dir_path = _manifest_dir(args.input, out, args.fmt == "all")
    if stage is not None and run_dir_path != out.resolve():
        stage.commit()  # a bundle inside the run: the folder first, then the run's manifest
    manifest = Manifest(
        stage.path if stage is not None and not stage.committed else run_dir_path,
        "export",
        inputs={"input": str(args.input)},
        config={"format": args.fmt, "out": str(out)},
    )
    for res in results:
        for k, path in enumerate(res.paths):
            info = dict(res.info) if k == 0 else {}
            if stage is not None and stage.committed:
                path = stage.final_of(path)
            manifest.add_output(path, "export", format=res.format, **_jsonable(info))
            print(
                f"{stage.final_of(path) if stage and not stage.committed else path}  ({res.format})"
            )
    manifest.write()
    if stage is not None:
        stage.commit()
    return 0


def _kind(obj: Any, args: argparse.Namespace) -> str:
    from workbench.io.registry import kind_of

    return kind_of(obj)


def _manifest_dir(input_path: Path, out: Path, bundle: bool) -> Path:
    """The run directory whose manifest records the export: INPUT when it is a run directory
    holding the output, else the output's folder."""
    target = (out if bundle else out.parent).resolve()
    if input_path.is_dir():
        root = input_path.resolve()
        if target == root or root in target.parents:
            return root
    return target


def _jsonable(info: dict[str, Any]) -> dict[str, Any]:
    import numpy as np

    out = {}
    for k, v in info.items():
        if isinstance(v, np.generic):
            v = v.item()
        elif isinstance(v, tuple):
            v = list(v)
        out[k] = v
    return out
