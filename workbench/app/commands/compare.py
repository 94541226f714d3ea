"""`workbench compare`: the comparative filter study over a grid of simulated drives."""

from __future__ import annotations

import argparse
from pathlib import Path

from workbench.io.rundirs import add_force_argument


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "compare",
        help="grid of simulated drives x filters x parameters: scores, sweeps, report",
        description="Run the comparative filter study: simulate every drive of the grid (scenes "
        "x artifact levels x robot and pedestrian speeds), run every filter setting on each, "
        "score the readings against the simulator's labels and the maps against its ground "
        "truth, and write results.csv, summary.md, cells.md, figures/ (removed-vs-lost sweeps), "
        "report.html and manifest.json to --out. Seeds come from the config: a re-run gives "
        "the same scores.",
    )
    p.add_argument(
        "--config",
        type=Path,
        default=None,
        help="compare config TOML (default configs/experiments/compare.toml)",
    )
    p.add_argument("--out", "-o", type=Path, required=True, help="run directory")
    p.add_argument(
        "--scheduler",
        default=None,
        help="'processes' (default: a local pool), 'serial', or a Dask scheduler address "
        "(tcp://HOST:8786)",
    )
    p.add_argument("--workers", type=int, default=2, help="local pool size (default 2)")
    p.add_argument("--no-plots", action="store_true", help="tables and report without figures")
    add_force_argument(p, what="a compare run directory")
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    from workbench.io.rundirs import StagedDir
    from workbench.resources import CONFIG_DIR
    from workbench.study.compare import load_compare_config, run_compare

    stage = StagedDir(args.out, command="compare", force=args.force)
    path = args.config or CONFIG_DIR / "experiments" / "compare.toml"
    config = load_compare_config(path)
    done = run_compare(
        config,
        stage.path,
        scheduler=args.scheduler,
        workers=args.workers,
        config_path=path,
        render=not args.no_plots,
    )
    stage.commit()
    print(done["summary_md"])
    print(
        f"\n{args.out}: {done['drives']} drives x {done['settings']} filter settings = "
        f"{done['cells']} cells ({done['failed']} failed) in {done['seconds']:.0f} s; "
        f"report {stage.final_of(done['report'])}"
    )
    return 0
