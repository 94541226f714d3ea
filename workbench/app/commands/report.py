"""`workbench report`: RUN_DIR/report.html, one self-contained page of the run."""

from __future__ import annotations

import argparse
from pathlib import Path

from workbench.io.rundirs import add_force_argument


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "report",
        help="write RUN_DIR/report.html (figures embedded, links to every output)",
        description="Write one self-contained HTML report of a run directory: configuration, "
        "renders and plots (embedded as data URIs), metrics tables and a link to every output "
        "listed in the manifests of the run and its step folders. Prints the report's path.",
    )
    p.add_argument("run_dir", type=Path)
    p.add_argument("--out", "-o", type=Path, default=None, help="default RUN_DIR/report.html")
    add_force_argument(p, what="the report")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from workbench.app.commands import CommandError
    from workbench.io.rundirs import check_file
    from workbench.report import write_report

    if not args.run_dir.is_dir():
        msg = f"{args.run_dir}: not a run directory"
        raise CommandError(msg)
    check_file(args.out or args.run_dir / "report.html", force=args.force)
    from workbench.app.rig import default_mount

    print(write_report(args.run_dir, out=args.out, default_mount=default_mount))
    return 0
