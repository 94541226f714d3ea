"""`workbench import`: peers' laser recordings (3DTK uos scans, CARMEN logs) -> a range log."""

from __future__ import annotations

import argparse
from pathlib import Path

from workbench.io.rundirs import add_force_argument


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "import",
        help="3DTK uos scans or CARMEN logs -> range log (.npz)",
        description="Import foreign laser recordings into the range log interchange format. "
        "3dtk: one or more uos nodding scans (scanNNN.3d, x y z in cm; the tilt of each scan "
        "line and every beam's range and angle are recovered from the points; scanNNN.pose is "
        "read when present). carmen: a CARMEN log (.log or .log.gz) with FLASER lines "
        "(ranges, laser pose, time; beam angles from the beam count).",
    )
    p.add_argument(
        "inputs", nargs="+", type=Path, metavar="INPUT", help="files to import, in order"
    )
    p.add_argument("--format", "-f", required=True, choices=("3dtk", "carmen"))
    p.add_argument("--out", "-o", type=Path, required=True, help="output range log (.npz)")
    p.add_argument("--max-scans", type=int, default=None, help="carmen: read at most N scans")
    p.add_argument(
        "--message",
        choices=("FLASER", "RLASER", "ROBOTLASER1"),
        default="FLASER",
        help="carmen: which laser message (default FLASER)",
    )
    p.add_argument(
        "--resolution-deg",
        type=float,
        default=None,
        help="carmen: beam step in degrees (default from the beam count: 180/181 -> 1, 360/361 -> 0.5)",
    )
    p.add_argument(
        "--max-range",
        type=float,
        default=None,
        help="carmen: readings at or above this many metres are no return (default: detected)",
    )
    p.add_argument(
        "--beams-per-line",
        type=int,
        default=None,
        help="3dtk: points per scan line (default: found)",
    )
    add_force_argument(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import numpy as np

    from drivers.importers import load_3dtk_scan, load_carmen_log
    from workbench.app.commands import CommandError
    from workbench.io.rundirs import check_file
    from workbench.rangelog import save_range_log
    from workbench.scan import ScanBlock

    if args.out.suffix.lower() != ".npz":
        msg = f"--out {args.out}: a range log must end in .npz"
        raise CommandError(msg)
    check_file(args.out, force=args.force)
    blocks = []
    for path in args.inputs:
        if not path.is_file():
            msg = f"{path}: no such file"
            raise CommandError(msg)
        if args.format == "3dtk":
            block = load_3dtk_scan(path, beams_per_line=args.beams_per_line)
        else:
            block = load_carmen_log(
                path,
                args.max_scans,
                message=args.message,
                resolution_deg=args.resolution_deg,
                max_range=args.max_range,
            )
        if blocks:
            prev = blocks[-1]
            if block.n_beams != prev.n_beams:
                msg = f"{path}: {block.n_beams} beams, {args.inputs[0]} has {prev.n_beams}: cannot join"
                raise CommandError(msg)
            # one log: later files follow the earlier ones in time
            if block.t[0] <= prev.t[-1]:
                period = float(np.median(np.diff(prev.t))) if prev.n_scans > 1 else 1.0
                block = block.replace(t=block.t - block.t[0] + prev.t[-1] + period)
        blocks.append(block)
    block = ScanBlock.concat(blocks) if len(blocks) > 1 else blocks[0]
    block.meta["sources"] = [str(p) for p in args.inputs]
    block.meta["scans_per_source"] = [b.n_scans for b in blocks]
    save_range_log(args.out, block)
    n_valid = int(np.isfinite(block.ranges).sum())
    print(
        f"{args.out}: {block.n_scans} scans x {block.n_beams} beams from {len(blocks)} "
        f"{args.format} file(s); {n_valid} readings, {block.ranges.size - n_valid} no return"
    )
    return 0
