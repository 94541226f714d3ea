"""Scenes a tuner cannot learn (issue 22): the seeded random layouts of `configs/scenes/clutter.toml`
and `configs/scenes/swell.toml`, a new layout per seed, driven at 0.20 and 0.35 m/s (tilt −45°)
and surveyed by the turret from the scene's station, each mapped with the default settings and
scored against the issue's targets.

Per run (`run_one`): the demo's chains — the drive through `configs/filters/daf-pose-sigma-table.toml`,
the survey through `configs/filters/paper-turret.toml` — into the default map
(`configs/maps/default.toml`), then

- the planner check on the Nav2 export read back (`workbench.metrics.planner_metrics`, 0.15 m
  inflation, from the drive's route or the survey's station): every obstacle ≥ 5 cm (boxes,
  posts, ditches, kerbs) blocked — "planner-safe"; boxes below 4 cm passable;
- strict detection (`workbench.metrics.map_metrics`: ≥ 50 % of an object's true obstacle cells
  marked) of the objects ≥ 5 cm the scans saw;
- on the observed free ground at least `MARGIN_M` = 0.2 m from every object and true step
  (`free_ground`): the share of cells the avoidance layer marks, and the 99th percentile of the
  map height's error against the true surface.

The targets (10 seeds × every scene): planner-safe 100 %, bumps passable ≥ 90 %, strict ≥ 95 %,
false cells ≤ 0.1 %, height p99 ≤ 3 cm.

    python -m experiments.paper_layouts [--quick] [--seeds 0-9] [--out runs/paper_layouts]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from experiments.paper_rows import N_SEEDS, QUICK_SEEDS, Row, _seed_text, _seeds
from experiments.seeds import parse_seeds
from workbench.resources import CONFIG_DIR

__all__ = [
    "MARGIN_M",
    "MODES",
    "SCENES",
    "TARGETS",
    "free_ground",
    "layout_rows",
    "main",
    "run_one",
    "summarise",
    "table",
]

REPO = Path(__file__).resolve().parents[1]
SCENES = {name: CONFIG_DIR / "scenes" / f"{name}.toml" for name in ("clutter", "swell")}
#: the runs per scene and seed: drives at the paper's two speeds, and the turret survey
MODES = ("drive-0.20", "drive-0.35", "survey")
DRIVE_CHAIN = CONFIG_DIR / "filters" / "daf-pose-sigma-table.toml"
SURVEY_CHAIN = CONFIG_DIR / "filters" / "paper-turret.toml"
SURVEY_PLAN = CONFIG_DIR / "plans" / "full.toml"
QUICK_PLAN = CONFIG_DIR / "plans" / "quick.toml"
#: m — free ground is scored this far from any object or true step (the issue's 0.2 m)
MARGIN_M = 0.2
#: --quick: the drives cover x = 0.5 ... 5 m of the layout
QUICK_START, QUICK_DISTANCE = 0.5, 4.5
#: the issue's targets: share of runs planner-safe, share of bumps passable, strict detection,
#: false obstacle cells on free ground (at most), height error p99 (at most, m)
TARGETS = {"safe": 1.0, "passable": 0.9, "strict": 0.95, "false": 0.001, "p99": 0.03}


def free_ground(layers: Any, truth: Any, *, margin: float = MARGIN_M) -> dict[str, Any]:
    """The observed ground cells at least `margin` metres (cell centre to cell centre) from every
    object cell, true step (eq. 12 on the true heights > 4 cm) and moving object: how many, how
    many of them the scored obstacle layer marks, and the height error there (p99 of |map −
    truth| over the cells with a map height)."""
    from scipy import ndimage

    from workbench.maps.gradient import gradient

    heights = np.asarray(truth.heights, np.float64)
    inside = np.isfinite(heights)
    near = (truth.object_ids != 0) | (inside & (gradient(np.where(inside, heights, np.nan)) > 0.04))
    if truth.moving is not None:
        near |= truth.moving
    distance = ndimage.distance_transform_edt(~near, sampling=float(layers.cell))
    observed = np.asarray(layers.layers["hits"]) > 0
    free = observed & inside & (distance >= margin)
    layer = "avoidance" if "avoidance" in layers.layers else "memory"
    marked = np.asarray(layers.layers[layer]) >= 1
    height = np.asarray(layers.layers["height"], np.float64)
    known = free & np.isfinite(height)
    err = np.abs(height[known] - heights[known])
    n = int(free.sum())
    return {
        "free_cells_0.2m": n,
        "false_cells_0.2m": int((free & marked).sum()),
        "false_fraction_0.2m": float((free & marked).sum() / n) if n else math.nan,
        "height_p99_m": float(np.percentile(err, 99)) if err.size else math.nan,
        "height_p50_m": float(np.percentile(err, 50)) if err.size else math.nan,
    }


def _acquire(scene: Any, mode: str, seed: int, quick: bool):
    from drivers.acquire import Acquisition, default_path, load_plan

    if mode == "survey":
        plan = load_plan(QUICK_PLAN if quick else SURVEY_PLAN)
        acq = Acquisition.survey(scene, plan, seed=seed)
        st = scene.station
        return acq, np.array([[st.x, st.y]])
    speed = float(mode.split("-")[1])
    path, seconds = default_path(scene), None
    if quick:
        path = replace(path, waypoints=((QUICK_START, 0.0), path.waypoints[-1]))
        seconds = QUICK_DISTANCE / speed
    acq = Acquisition.drive(scene, path, speed=speed, seconds=seconds, seed=seed, tilt_deg=-45.0)
    return acq, None


def run_one(scene_name: str, seed: int, mode: str, *, quick: bool = False) -> dict[str, Any]:
    """One run: layout `seed` of `scene_name`, acquired with noise seed `seed` (module
    docstring); the scores as a flat dict plus the per-object records."""
    from drivers.sim.scene import load_scene
    from workbench.filters.chainfiles import load_chain
    from workbench.io.nav2 import exported_occupancy
    from workbench.maps import MapConfig, build_map
    from workbench.metrics import map_metrics, map_truth, planner_metrics

    scene = load_scene(SCENES[scene_name], seed=seed)
    acq, start = _acquire(scene, mode, seed, quick)
    block = acq.run("inprocess")
    chain = load_chain(SURVEY_CHAIN if mode == "survey" else DRIVE_CHAIN)
    config = MapConfig()
    layers = build_map(block, mount=acq.mount, filters=chain, config=config)
    truth = map_truth(acq.scene, layers, times=block.t)
    m = map_metrics(layers, truth, threshold=config.terrain.threshold)
    occupancy, doc = exported_occupancy(layers)
    p = planner_metrics(
        occupancy,
        truth,
        origin=doc["origin"][:2],
        resolution=doc["resolution"],
        start=block.pose[:, :2] if start is None else start,
        threshold=config.terrain.threshold,
    )
    free = free_ground(layers, truth)
    seen = {o["name"] for o in m["objects"] if o["seen"]}
    return {
        "scene": scene_name,
        "seed": seed,
        "mode": mode,
        "scans": int(block.n_scans),
        "planner_safe": p["planner_safe"],
        "planner_counted": p["planner_counted"],
        "planner_reachable": p["planner_reachable"],
        "bumps": sum(1 for o in p["objects"] if o["verdict"] in ("passable", "not passable")),
        "bumps_passable": p["planner_passable"],
        "objects_seen": m["objects_seen"],
        "objects_found": m["objects_found"],
        "objects_found_strict": m["objects_found_strict"],
        "strict_missed": [
            o["name"] for o in m["objects"] if o["counts"] and o["seen"] and not o["found_strict"]
        ],
        "false_obstacle_fraction": m["false_obstacle_fraction"],
        "height_rmse_m": m["height_rmse_m"],
        **free,
        "objects": [
            {**o, "seen": o["name"] in seen} for o in p["objects"] if o["verdict"] is not None
        ],
    }


def summarise(runs: Sequence[dict[str, Any]]) -> dict[str, Any]:
    """The issue's five figures over `runs` (one scene and mode): planner-safe share of runs,
    bumps passable share of bumps, strict detection share of seen objects ≥ 5 cm, false cells
    on free ground ≥ 0.2 m (pooled), height error p99 (the worst run's, and the mean)."""
    runs = list(runs)
    bumps = sum(r["bumps"] for r in runs)
    seen = sum(r["objects_seen"] for r in runs)
    free = sum(r["free_cells_0.2m"] for r in runs)
    p99 = [r["height_p99_m"] for r in runs if math.isfinite(r["height_p99_m"])]
    by_height: dict[str, list[int]] = {}
    for r in runs:
        for o in r["objects"]:
            if o["verdict"] in ("passable", "not passable"):
                tally = by_height.setdefault(f"{100 * o['height']:g} cm", [0, 0])
                tally[0] += o["verdict"] == "passable"
                tally[1] += 1
    reached: dict[str, int] = {}
    for r in runs:
        for name in r["planner_reachable"]:
            kind = name.rsplit("-", 2)[0]
            reached[kind] = reached.get(kind, 0) + 1
    return {
        "runs": len(runs),
        "safe": sum(r["planner_safe"] for r in runs) / len(runs) if runs else math.nan,
        "passable": sum(r["bumps_passable"] for r in runs) / bumps if bumps else math.nan,
        "bumps": bumps,
        "bumps_by_height": dict(sorted(by_height.items())),
        "strict": sum(r["objects_found_strict"] for r in runs) / seen if seen else math.nan,
        "seen": seen,
        "false": sum(r["false_cells_0.2m"] for r in runs) / free if free else math.nan,
        "p99_max": max(p99) if p99 else math.nan,
        "p99_mean": float(np.mean(p99)) if p99 else math.nan,
        "reachable_kinds": reached,
    }


def _pct(v: float, digits: int = 1) -> str:
    return "—" if not math.isfinite(v) else f"{100 * v:.{digits}f} %"


def _mark(ok: bool) -> str:
    return "" if ok else " ✗"


def table(summaries: dict[tuple[str, str], dict[str, Any]]) -> str:
    """Markdown: one line per scene and mode, the five figures against the targets (✗: missed)."""
    t = TARGETS
    lines = [
        "| scene | run | planner-safe | bumps < 4 cm passable | strict ≥ 5 cm | false cells "
        "(≥ 0.2 m) | height p99 (max / mean) | reachable |",
        "|---|---|---|---|---|---|---|---|",
    ]
    for (scene, mode), s in summaries.items():
        reach = ", ".join(f"{k} {v}×" for k, v in sorted(s["reachable_kinds"].items())) or "—"
        heights = ", ".join(f"{k} {a}/{b}" for k, (a, b) in s["bumps_by_height"].items())
        lines.append(
            f"| {scene} | {mode} ({s['runs']} runs) "
            f"| {_pct(s['safe'], 0)}{_mark(s['safe'] >= t['safe'])} "
            f"| {_pct(s['passable'], 0)} of {s['bumps']}{_mark(s['passable'] >= t['passable'])}"
            f" ({heights}) "
            f"| {_pct(s['strict'])} of {s['seen']}{_mark(s['strict'] >= t['strict'])} "
            f"| {_pct(s['false'], 3)}{_mark(s['false'] <= t['false'])} "
            f"| {100 * s['p99_max']:.1f} / {100 * s['p99_mean']:.1f} cm"
            f"{_mark(s['p99_max'] <= t['p99'])} | {reach} |"
        )
    return "\n".join(lines)


def run_all(
    seeds: Sequence[int], *, quick: bool = False, log: Any = None
) -> tuple[list[dict[str, Any]], dict[tuple[str, str], dict[str, Any]]]:
    """Every scene × mode × seed: the runs and their summaries per (scene, mode)."""
    runs = []
    for scene in SCENES:
        for mode in MODES:
            for seed in seeds:
                r = run_one(scene, seed, mode, quick=quick)
                runs.append(r)
                if log is not None:
                    log(
                        f"{scene} {mode} seed {seed}: safe {r['planner_safe']} "
                        f"{r['planner_reachable']}; strict {r['objects_found_strict']}/"
                        f"{r['objects_seen']} {r['strict_missed']}; bumps {r['bumps_passable']}/"
                        f"{r['bumps']}; false {r['false_cells_0.2m']}/{r['free_cells_0.2m']}; "
                        f"p99 {100 * r['height_p99_m']:.1f} cm"
                    )
    summaries = {
        (scene, mode): summarise([r for r in runs if r["scene"] == scene and r["mode"] == mode])
        for scene in SCENES
        for mode in MODES
    }
    return runs, summaries


def layout_rows(seeds: int | Sequence[int], *, quick: bool, out: Path | None = None) -> list[Row]:
    """`experiments.paper`'s rows: one per scene, its drives and survey against the targets;
    with `out`, the full table (`table`) also as ``out/layouts.md``."""
    from workbench.atomic import write_text_atomic

    seeds = _seeds(seeds)
    runs, summaries = run_all(seeds, quick=quick)
    if out is not None:
        head = (
            "# Issue 22's targets on seeded random layouts (`experiments.paper_layouts`)\n\n"
            f"{_seed_text(seeds)}{' (quick)' if quick else ''}; ✗ marks a missed target "
            "(safe 100 %, passable ≥ 90 %, strict ≥ 95 %, false ≤ 0.1 %, p99 ≤ 3 cm).\n\n"
        )
        write_text_atomic(Path(out) / "layouts.md", head + table(summaries) + "\n")
    rows = []
    for scene in SCENES:
        parts = []
        for mode in MODES:
            s = summaries[(scene, mode)]
            parts.append(
                f"{mode}: safe {_pct(s['safe'], 0)}, bumps passable {_pct(s['passable'], 0)}, "
                f"strict {_pct(s['strict'])}, false cells {_pct(s['false'], 3)}, "
                f"p99 {100 * s['p99_max']:.1f} cm"
            )
        all_runs = [r for r in runs if r["scene"] == scene]
        rows.append(
            Row(
                f"layouts_{scene}",
                f"issue 22 targets on `{scene}` (a new random layout per seed): drives at 0.20 / "
                "0.35 m/s and the turret survey",
                "not given (issue 22: safe 100 %, bumps ≥ 90 %, strict ≥ 95 %, false ≤ 0.1 %, "
                "p99 ≤ 3 cm)",
                "; ".join(parts),
                f"`{SCENES[scene].relative_to(REPO)}` drawn with {_seed_text(seeds)} (layout and "
                "noise), `experiments.paper_layouts`"
                f"{' (quick: short drives, the quick survey)' if quick else ''}: the demo's "
                "chains into the default map; planner check on the Nav2 export read back (0.15 m "
                "inflation), strict detection, free ground ≥ 0.2 m from any object; p99 is the "
                "worst run's",
                sum(r["planner_safe"] for r in all_runs) / len(all_runs),
                {
                    "summaries": {m: summaries[(scene, m)] for m in MODES},
                    "runs": [{k: v for k, v in r.items() if k != "objects"} for r in all_runs],
                },
                n=len(seeds),
            )
        )
    return rows


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--quick", action="store_true", help=f"short drives, {QUICK_SEEDS} seeds")
    ap.add_argument("--seeds", help=f"seed list, e.g. 0-9 (default {N_SEEDS} from 0)")
    ap.add_argument("--out", type=Path, default=REPO / "runs" / "paper_layouts")
    args = ap.parse_args(argv)
    seeds = (
        parse_seeds(args.seeds)
        if args.seeds
        else list(range(QUICK_SEEDS if args.quick else N_SEEDS))
    )
    args.out.mkdir(parents=True, exist_ok=True)
    runs, summaries = run_all(seeds, quick=args.quick, log=lambda s: print(s, flush=True))
    text = table(summaries)
    (args.out / "table.md").write_text(text + "\n")
    data = {
        "seeds": seeds,
        "quick": args.quick,
        "runs": runs,
        "summaries": {f"{k[0]}/{k[1]}": v for k, v in summaries.items()},
    }
    (args.out / "results.json").write_text(json.dumps(data, indent=2, default=float) + "\n")
    print(text)
    return 0


if __name__ == "__main__":
    sys.exit(main())
