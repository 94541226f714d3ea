"""`workbench view`: an Open3D window on a cloud, map or run (when there is a display)."""

from __future__ import annotations

import argparse
from pathlib import Path


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "view",
        help="interactive Open3D viewer (needs a display; else use render)",
        description="Open INPUT (cloud, range log, map, mesh or run directory) in an Open3D "
        "window. Keys: K kept/removed/all, C colour (height, keep, label, class), M map layer "
        "(off, height, memory), H help. Without DISPLAY or WAYLAND_DISPLAY it says so and points "
        "to `workbench render`.",
    )
    p.add_argument("input", type=Path)
    p.add_argument("--robot", type=Path, default=None, help="robot config TOML (mount offsets)")
    p.add_argument(
        "--screenshot",
        type=Path,
        default=None,
        metavar="PNG",
        help="draw the window once, write it to PNG and exit (needs a display, e.g. Xvfb)",
    )
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from workbench.app.commands import CommandError
    from workbench.viz.viewer import display_available, view

    if not args.input.exists():
        msg = f"{args.input}: no such file or directory"
        raise CommandError(msg)
    if not display_available():
        print(
            "workbench view: no display (DISPLAY and WAYLAND_DISPLAY are unset), so no window can open.\n"
            f"Render a picture instead:  workbench render {args.input} --out view.png "
            "[--color height|keep|label|class] [--view iso|top|front|side]"
        )
        return 1
    from workbench.app.rig import default_mount, robot_mount

    mount = robot_mount(args.robot)
    view(args.input, mount=mount, default_mount=default_mount, screenshot=args.screenshot)
    if args.screenshot is not None:
        print(args.screenshot)
    return 0
