"""`workbench demo`: the main job end to end on the simulated yard, as a list of steps.

The demo is written into a staging directory beside DIR and renamed into place when every step
has run (`workbench.io.rundirs`): an existing DIR is refused unless ``--force`` (a fresh demo
replaces it at the end; `make demo` passes it, so `make demo` twice works) or ``--resume`` (the
existing demo is the starting point: ``--steps map,report --resume`` redoes those steps). The
steps write only inside the demo's own staging directory, so they pass ``--force`` to the
commands they run (a resumed demo redoes its own outputs); what they print names DIR, never the
staging directory (`workbench.io.rundirs.unstaged_output`).

Each step is a `Step(name, help, fn)` with `fn(ctx: DemoContext) -> dict` (the step's results,
recorded in DIR/manifest.json). The acquisition steps come first; later steps (filter, map,
exports, report) are appended to `STEPS` and read what earlier steps wrote through `ctx`
(`ctx.out / "survey"`, `ctx.out / "drive"`, `ctx.results[...]`).
"""

from __future__ import annotations

import argparse
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from workbench.io.rundirs import add_force_argument


@dataclass
class DemoContext:
    """What a demo step sees: the run directory, the options and earlier steps' results."""

    out: Path
    quick: bool = False
    via: str = "pty"
    seed: int = 0
    scene: Path | None = None
    results: dict[str, Any] = field(default_factory=dict)

    @property
    def scene_path(self) -> Path:
        from workbench.resources import CONFIG_DIR

        return self.scene or CONFIG_DIR / "scenes" / "yard.toml"


@dataclass(frozen=True)
class Step:
    name: str
    help: str
    fn: Callable[[DemoContext], dict[str, Any]]


def _survey(ctx: DemoContext) -> dict[str, Any]:
    from drivers.acquire import Acquisition, load_plan
    from workbench.app.commands._acquisition import acquire_and_write, print_summary
    from workbench.resources import CONFIG_DIR

    plan = CONFIG_DIR / "plans" / ("quick.toml" if ctx.quick else "full.toml")
    acq = Acquisition.survey(ctx.scene_path, load_plan(plan), seed=ctx.seed)
    print(acq.describe())
    out = ctx.out / "survey"
    results = acquire_and_write(
        acq,
        out,
        command="survey",
        force=True,
        via=ctx.via,
        inputs={"scene": str(ctx.scene_path), "plan": str(plan), "via": ctx.via},
    )
    print_summary(out, results)
    return results


def _drive(ctx: DemoContext) -> dict[str, Any]:
    from drivers.acquire import Acquisition
    from workbench.app.commands._acquisition import acquire_and_write, print_summary

    acq = Acquisition.drive(ctx.scene_path, seed=ctx.seed, seconds=15.0 if ctx.quick else None)
    print(acq.describe())
    out = ctx.out / "drive"
    results = acquire_and_write(
        acq,
        out,
        command="drive",
        force=True,
        via=ctx.via,
        inputs={"scene": str(ctx.scene_path), "path": "default", "via": ctx.via},
    )
    print_summary(out, results)
    return results


def _cli(argv: list[str]) -> None:
    """Run one `workbench` command as a step: the demo composes the commands a user would run."""
    from workbench.app.cli import main
    from workbench.app.commands import CommandError
    from workbench.io.rundirs import unstage

    print("  $ workbench " + " ".join(unstage(argv)))
    # the steps write inside the demo's own staging directory: replacing is always theirs to do
    status = main([*argv, "--force"])
    if status != 0:
        msg = f"demo step failed: workbench {' '.join(argv)} exited with {status}"
        raise CommandError(msg)


def _sub_results(run_dir: Path, key: str) -> dict[str, Any]:
    from workbench.io.manifest import load_manifest

    return load_manifest(run_dir).get("results", {}).get(key, {})


def _chain(name: str) -> str:
    from workbench.resources import CONFIG_DIR

    return str(CONFIG_DIR / "filters" / name)


#: the DAF as the paper uses it in motion: δ = σ(ρ) + (|v_target| + |v_robot|)·T, with the
#: σ(ρ) table, pedestrians at 1 m/s and the robot's speed from its poses; a survey's turret
#: sweep is the paper's Fig. 5 case (δ = 3 cm)
DRIVE_CHAIN, SURVEY_CHAIN = "daf-pose-sigma-table.toml", "paper-turret.toml"


def _filter(ctx: DemoContext) -> dict[str, Any]:
    drive = ctx.out / "drive"
    out = drive / "filtered-daf.npz"
    _cli(
        [
            *("filter", "--config", _chain(DRIVE_CHAIN)),
            *("--input", str(drive / "scans.npz"), "--output", str(out)),
        ]
    )
    from workbench.metrics import score_readings
    from workbench.rangelog import load_range_log

    # the scorer `workbench filter` prints: over the readings with a range (dropouts apart)
    scores = score_readings(load_range_log(out))
    return {
        "output": str(out.relative_to(ctx.out)),
        "chain": DRIVE_CHAIN,
        "metrics": {k: v for k, v in scores.items() if isinstance(v, int | float)},
    }


def _map(ctx: DemoContext) -> dict[str, Any]:
    results = {}
    for name, src, chain in (
        ("map", ctx.out / "drive", DRIVE_CHAIN),
        ("survey-map", ctx.out / "survey", SURVEY_CHAIN),
    ):
        run_dir = ctx.out / name
        _cli(
            [
                *("map", "--input", str(src / "scans.npz")),
                *("--out", str(run_dir), "--filters", _chain(chain)),
            ]
        )
        results[name] = _sub_results(run_dir, "map")
    return results


def _exports(ctx: DemoContext) -> dict[str, Any]:
    """Every planner/GIS/3D format of the maps and clouds (each bundle lists its files)."""
    written = {}
    for name in ("map", "survey-map", "survey", "drive"):
        _cli(
            [
                "export",
                str(ctx.out / name),
                "--format",
                "all",
                "--out",
                str(ctx.out / name / "exports"),
            ]
        )
        exports = (ctx.out / name / "exports").iterdir()
        written[name] = sorted(p.name for p in exports if not p.name.startswith("."))
    mesh = ctx.out / "survey" / "exports" / "surface-poisson.ply"
    _cli(
        ["export", str(ctx.out / "survey" / "cloud.ply"), "--method", "poisson", "--out", str(mesh)]
    )
    written["survey-surface"] = [mesh.name]
    return written


def _renders(ctx: DemoContext) -> dict[str, Any]:
    shots = {
        "survey/render-height.png": [str(ctx.out / "survey" / "cloud.ply"), "--color", "height"],
        "drive/render-keep.png": [str(ctx.out / "drive" / "filtered-daf.npz"), "--color", "keep"],
        "map/render-map.png": [str(ctx.out / "map" / "map.npz")],
    }
    for target, argv in shots.items():
        _cli(["render", *argv, "--out", str(ctx.out / target)])
    return {"renders": sorted(shots)}


def _report(ctx: DemoContext) -> dict[str, Any]:
    from workbench.app.rig import default_mount
    from workbench.report import write_report

    path = write_report(ctx.out, default_mount=default_mount)
    print(f"report: {path}")
    return {"report": str(path.relative_to(ctx.out))}


#: the demo, in order; later issues append their steps here
STEPS: list[Step] = [
    Step("survey", "a turret survey of the yard from its station (DIR/survey)", _survey),
    Step("drive", "a drive through the yard at 0.30 m/s, tilt -45 deg (DIR/drive)", _drive),
    Step("filter", "the DAF on the drive's scans, scored against the labels", _filter),
    Step("map", "height map, terrain and obstacle memory of the drive and the survey", _map),
    Step("exports", "GeoTIFF, ASCII grid, PNGs, Nav2 map, obstacles, meshes, PCD, LAS", _exports),
    Step(
        "renders", "Open3D renders of the survey cloud, the filter decision and the map", _renders
    ),
    Step("report", "one self-contained HTML report of the whole run (DIR/report.html)", _report),
]


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "demo",
        help="run the main job on the simulated yard, end to end",
        description="Survey and drive through configs/scenes/yard.toml through the virtual "
        "LMS291 on a pseudo-terminal (the real driver end to end), then every later step "
        "(filters, maps, exports, report) that is installed. Steps: "
        + "; ".join(f"{s.name}: {s.help}" for s in STEPS),
    )
    p.add_argument("--out", "-o", type=Path, required=True, help="run directory")
    add_force_argument(p, resume=True, what="an existing demo run directory (at the end)")
    p.add_argument("--quick", action="store_true", help="a short survey and a 15 s drive")
    p.add_argument(
        "--via",
        choices=("pty", "inprocess"),
        default="pty",
        help="pty: through the virtual LMS291 and the real client (default); inprocess: faster",
    )
    p.add_argument("--seed", type=int, default=0, help="simulator seed (0)")
    p.add_argument("--scene", type=Path, default=None, help="scene TOML (default the yard)")
    p.add_argument(
        "--steps",
        default=None,
        metavar="A,B",
        help="run only these steps (names: " + ", ".join(s.name for s in STEPS) + ")",
    )
    p.set_defaults(run=run)


def run(args: argparse.Namespace) -> int:
    import time

    from workbench.app.commands import CommandError
    from workbench.io.manifest import Manifest
    from workbench.io.rundirs import MARKER, StagedDir, unstaged_output

    steps = STEPS
    if args.steps:
        wanted = [s.strip() for s in args.steps.split(",") if s.strip()]
        known = {s.name for s in STEPS}
        unknown = [w for w in wanted if w not in known]
        if unknown:
            msg = (
                f"--steps: unknown step {unknown[0]!r} (steps: {', '.join(s.name for s in STEPS)})"
            )
            raise CommandError(msg)
        steps = [s for s in STEPS if s.name in wanted]
    stage = StagedDir(
        args.out, command="demo", force=args.force, resume=args.resume, resumable=True
    )
    ctx = DemoContext(
        out=stage.path, quick=args.quick, via=args.via, seed=args.seed, scene=args.scene
    )
    timings: dict[str, float] = {}

    def record() -> None:
        # after every step, so a later step (the report) and an interrupted demo see what ran
        manifest = Manifest(
            ctx.out,
            "demo",
            inputs={"scene": str(ctx.scene_path), "via": ctx.via, "quick": ctx.quick},
            seeds={"simulator": ctx.seed},
        )
        manifest.results.update(
            {"steps": [s.name for s in steps], "step_seconds": timings, **ctx.results}
        )
        report = ctx.out / "report.html"
        if report.exists():
            manifest.add_output(report, "report")
        # every file the steps wrote into the demo's folder is the demo's (what --force may
        # replace: `workbench.io.rundirs.unknown_file`)
        for path in sorted(ctx.out.rglob("*")):
            if path.is_file() and path.name not in (MARKER, "manifest.json", "report.html"):
                if not (path.name.startswith(".") and path.name.endswith(".lock")):
                    manifest.add_output(path, "step")
        manifest.write()

    start = time.perf_counter()
    with unstaged_output():  # the steps write into the staging directory, the user reads DIR
        for k, step in enumerate(steps, start=1):
            print(f"[{k}/{len(steps)}] {step.name}: {step.help}")
            t0 = time.perf_counter()
            ctx.results[step.name] = step.fn(ctx)
            timings[step.name] = round(time.perf_counter() - t0, 2)
            record()
        stage.commit()
    print(f"demo: {len(steps)} steps in {time.perf_counter() - start:.1f} s -> {args.out}")
    return 0
