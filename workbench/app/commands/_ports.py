"""What `lms` and `record` share: the link-speed option and the SIGTERM handler."""

from __future__ import annotations

import argparse
from pathlib import Path

__all__ = ["BAUDS", "add_baud_option", "baud_arg", "terminate", "wanted_baud"]

#: the LMS2xx link speeds
BAUDS = (9600, 19200, 38400, 500000)


def baud_arg(text: str) -> int | str:
    """`--baud`: one of `BAUDS` or ``keep`` (stay at the speed found by probing)."""
    if text == "keep":
        return text
    try:
        value = int(text)
    except ValueError:
        value = None
    if value not in BAUDS:
        msg = f"invalid choice: {text!r} (choose from keep, {', '.join(map(str, BAUDS))})"
        raise argparse.ArgumentTypeError(msg)
    return value


def add_baud_option(p: argparse.ArgumentParser, *, switch: bool) -> None:
    """`--baud` for `lms info` (keeps the speed) and `lms stream` / `record` (switch to the
    robot config's speed, 500000 for MORCS-1, unless ``--baud keep``)."""
    if switch:
        p.add_argument(
            "--baud",
            type=baud_arg,
            default=None,
            metavar="{keep,9600,19200,38400,500000}",
            help="link speed to switch to (default: the robot config's [lms] baud, 500000 for "
            "MORCS-1 over RS-422; 'keep' stays at the speed found, 9600 after power-on)",
        )
        p.add_argument(
            "--robot",
            type=Path,
            default=None,
            help="robot TOML: the link speed, mount and URDF (morcs1)",
        )
    else:
        p.add_argument(
            "--baud",
            type=int,
            choices=BAUDS,
            default=None,
            help="link speed to switch to (default: keep the speed found by probing)",
        )


def wanted_baud(args: argparse.Namespace) -> int | None:
    """The speed to switch to: --baud, else the robot config's; None for ``keep``."""
    if args.baud == "keep":
        return None
    if args.baud is not None:
        return int(args.baud)
    from workbench.app.config import load_robot

    return int(load_robot(getattr(args, "robot", None)).lms.baud)


def terminate(signum: int, frame: object) -> None:
    """SIGTERM as Ctrl-C: the command stops and keeps what arrived."""
    raise KeyboardInterrupt
