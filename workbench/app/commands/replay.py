"""`workbench replay`: a recording (MCAP, ROS 1/2 bag) back into scans, optionally a range log."""

from __future__ import annotations

import argparse
from pathlib import Path

from workbench.io.rundirs import add_force_argument


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "replay",
        help="replay a recording (.mcap, ROS bag) and summarise or convert it",
        description="Read a recording: our MCAP files are replayed by feeding the recorded LMS "
        "telegrams through the same parser and decoder again (a file cut by a crash replays up "
        "to its last complete chunk); ROS 1 .bag files and ROS 2 bags give their LaserScan "
        "(+ JointState for pan/tilt). Prints a summary; --out writes a range log.",
    )
    p.add_argument("recording", type=Path, help=".mcap, .bag, a ROS 2 bag directory, .db3")
    p.add_argument(
        "--out", "-o", type=Path, default=None, help="write the scans as a range log (.npz)"
    )
    p.add_argument("--max-scans", type=int, default=None, help="read at most N scans")
    add_force_argument(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import sys

    import numpy as np

    from drivers.recording import read_recording
    from workbench.app.commands import CommandError
    from workbench.io import progress
    from workbench.io.rundirs import check_file
    from workbench.rangelog import save_range_log
    from workbench.scan import ScanBlock

    if args.out is not None and args.out.suffix.lower() != ".npz":
        msg = f"--out {args.out}: a range log must end in .npz"
        raise CommandError(msg)
    check_file(args.out, force=args.force)
    blocks = []
    for block in progress.bar(read_recording(args.recording), unit="scan"):
        blocks.append(block)
        if args.max_scans is not None and len(blocks) >= args.max_scans:
            break
    if not blocks:
        msg = f"{args.recording}: no scans in the recording"
        raise CommandError(msg)
    layouts = {b.n_beams for b in blocks}
    if len(layouts) > 1:
        msg = f"{args.recording}: scans of {sorted(layouts)} beams (the variant changed); --out needs one layout"
        if args.out is not None:
            raise CommandError(msg)
        print(f"note: {msg}", file=sys.stderr)
    block = ScanBlock.concat(blocks) if len(layouts) == 1 else blocks[0]
    valid = float(np.isfinite(block.ranges).mean())
    print(
        f"{args.recording}: {len(blocks)} scans x {blocks[0].n_beams} beams, t {blocks[0].t[0]:.4f} ... "
        f"{blocks[-1].t[0]:.4f} s, {100 * valid:.1f} % returns"
    )
    if args.out is not None:
        meta = {
            k: v for k, v in block.meta.items() if k not in ("scan_index", "host_time", "status")
        }
        save_range_log(args.out, block.replace(meta=meta))
        print(f"{args.out}: {block.n_scans} scans")
    return 0
