"""`workbench render`: an offscreen picture of a cloud, range log, map, mesh or run directory."""

from __future__ import annotations

import argparse
from pathlib import Path

from workbench.io.rundirs import add_force_argument


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "render",
        help="offscreen PNG of a cloud, map or mesh (Open3D, matplotlib fallback)",
        description="Render INPUT (a range log .npz, a cloud .ply/.pcd/.las, a map .npz, a mesh "
        ".obj/.stl/.glb or a run directory) to a PNG with Open3D's offscreen renderer (software "
        "Vulkan); without a working renderer a matplotlib projection is drawn, with a warning. "
        "WORKBENCH_RENDERER=open3d|matplotlib forces one. The same input gives the same bytes.",
    )
    p.add_argument("input", type=Path)
    p.add_argument("--out", "-o", type=Path, required=True, help="output .png")
    p.add_argument(
        "--color",
        choices=("height", "keep", "label", "class"),
        default="height",
        help="cloud colouring: height, filter decision, ground truth, obstacle-map class",
    )
    p.add_argument(
        "--view",
        choices=("iso", "front", "side", "oblique", "top"),
        default=None,
        help="camera preset (default iso for clouds and meshes, top for maps)",
    )
    p.add_argument("--size", default="1024x768", help="WIDTHxHEIGHT in pixels")
    p.add_argument("--map", type=Path, default=None, help="map .npz for --color class")
    p.add_argument("--title", default=None)
    p.add_argument("--robot", type=Path, default=None, help="robot config TOML (mount offsets)")
    add_force_argument(p)
    p.set_defaults(run=run)


def _size(text: str) -> tuple[int, int]:
    from workbench.app.commands import CommandError

    try:
        w, h = (int(v) for v in text.lower().split("x"))
    except ValueError as err:
        msg = f"--size must be WIDTHxHEIGHT, got {text!r}"
        raise CommandError(msg) from err
    if not (16 <= w <= 8192 and 16 <= h <= 8192):
        msg = f"--size {text}: width and height must be 16 … 8192"
        raise CommandError(msg)
    return w, h


def run(args: argparse.Namespace) -> int:
    from workbench.app.commands import CommandError
    from workbench.io import progress
    from workbench.io.manifest import Manifest
    from workbench.io.registry import convert, kind_of, load
    from workbench.io.rundirs import check_file
    from workbench.io.runs import find_run
    from workbench.viz.renders import render_cloud, render_map, render_mesh

    size = _size(args.size)
    check_file(args.out, force=args.force)
    if not args.input.exists():
        msg = f"{args.input}: no such file or directory"
        raise CommandError(msg)
    from workbench.app.rig import default_mount, robot_mount

    mount = robot_mount(args.robot)
    layers = load(args.map) if args.map is not None else None
    if args.input.is_dir():
        run_dir = find_run(args.input)
        obj = run_dir.load_cloud(mount, default_mount)
        if obj is None:
            obj = run_dir.load_map()
        if obj is None:
            msg = f"{args.input}: the run has no cloud, range log or map to render"
            raise CommandError(msg)
        layers = layers or run_dir.load_map()
    else:
        obj = load(args.input)
    kind = kind_of(obj)
    if kind == "block":
        obj = convert(obj, "cloud", mount=mount, default_mount=default_mount)
        kind = "cloud"
    with progress.step(f"render: the {kind} of {args.input} -> {args.out}"):
        if kind == "cloud":
            path = render_cloud(
                obj,
                args.out,
                color=args.color,
                view=args.view or "iso",
                size=size,
                layers=layers,
                title=args.title,
            )
        elif kind == "map":
            path = render_map(obj, args.out, view=args.view or "top", size=size, title=args.title)
        else:
            path = render_mesh(obj, args.out, view=args.view or "iso", size=size, title=args.title)
    manifest = Manifest(
        args.out.resolve().parent,
        "render",
        inputs={"input": str(args.input)},
        config={"color": args.color, "view": args.view, "size": list(size)},
    )
    manifest.add_output(path, "render", color=args.color, view=args.view)
    manifest.write()
    print(path)
    return 0
