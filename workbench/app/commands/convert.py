"""`workbench convert`: range log ⇄ PLY cloud (through the geometry of eq. 1–6)."""

from __future__ import annotations

import argparse
from pathlib import Path

from workbench.io.rundirs import add_force_argument


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "convert",
        help="range log (.npz) <-> point cloud (.ply)",
        description="Convert a range log to a PLY cloud of world points (one per finite reading, "
        "with time, range, beam, scan, label, keep fields), or such a PLY back to a range log.",
    )
    p.add_argument("input", type=Path, help="a range log (.npz) or a workbench PLY")
    p.add_argument("--out", "-o", type=Path, required=True, help="output .ply or .npz")
    p.add_argument(
        "--robot",
        type=Path,
        default=None,
        help="robot config TOML (mount offsets); overrides the range log's meta mount (without "
        "either: configs/robot/morcs1.toml, with a notice)",
    )
    add_force_argument(p)
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from workbench.app.commands import CommandError
    from workbench.app.rig import resolve_rig
    from workbench.cloud import block_to_cloud, cloud_to_block
    from workbench.io import read_ply, write_ply
    from workbench.io.rundirs import check_file
    from workbench.rangelog import load_range_log, save_range_log

    check_file(args.out, force=args.force)
    src, dst = args.input.suffix.lower(), args.out.suffix.lower()
    if src == ".npz" and dst == ".ply":
        block = load_range_log(args.input)
        rig = resolve_rig(block.meta, args.robot, source=str(args.input))
        fields = block_to_cloud(block, rig.mount)
        write_ply(
            args.out,
            fields,
            comments=(
                f"workbench convert from {args.input.name}",
                f"mount d0 {rig.mount.d0:g} d1 {rig.mount.d1:g} d2 {rig.mount.d2:g} m ({rig.origin})",
            ),
        )
        print(
            f"{args.out}: {fields['x'].size} points from {block.n_scans} scans x {block.n_beams} beams"
        )
        return 0
    if src == ".ply" and dst == ".npz":
        block = cloud_to_block(read_ply(args.input), source=str(args.input))
        save_range_log(args.out, block)
        print(f"{args.out}: {block.n_scans} scans x {block.n_beams} beams")
        return 0
    msg = f"cannot convert {args.input} ({src or 'no suffix'}) to {args.out} ({dst or 'no suffix'}): use .npz -> .ply or .ply -> .npz"
    raise CommandError(msg)
