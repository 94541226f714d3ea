"""Fig. 6 in `experiments.paper`: driving the simulator's yard at −45° through the DAF and the map
pipeline (eq. 7, 11–13), the map scored against the scene's ground truth; the paper-mode
quantised gradient."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from experiments.paper_rows import Row, _seed_text, _seeds
from experiments.seeds import Stat
from workbench.resources import CONFIG_DIR

__all__ = [
    "FIG6_FILTERS",
    "FIG6_PAPER_MAP",
    "FIG6_SCENE",
    "FIG6_SPEEDS",
    "QUICK_DISTANCE",
    "QUICK_START",
    "fig6_rows",
    "paper_gradient_row",
]


REPO = Path(__file__).resolve().parents[1]

#: Fig. 6: the yard drive at the ends of the paper's 20–35 cm/s
FIG6_SPEEDS = (0.20, 0.35)
FIG6_SCENE = CONFIG_DIR / "scenes" / "yard.toml"
FIG6_FILTERS = CONFIG_DIR / "filters" / "paper-dynamic.toml"
#: Fig. 6 again with the paper's map as printed: eq. (12) on quantised heights, g > 2 quanta
FIG6_PAPER_MAP = CONFIG_DIR / "maps" / "paper.toml"
#: --quick drives 2.1 m from x = 0.9 m: the scan line (0.81 m ahead) passes the 3 and 5 cm boxes
QUICK_START, QUICK_DISTANCE = 0.9, 2.1


# -- Fig. 6: driving, the height map and the segmentation --------------------------------------


def _drive(speed: float, seed: int, quick: bool):
    from drivers.acquire import Acquisition, default_path
    from drivers.sim.scene import load_scene

    scene = load_scene(FIG6_SCENE)
    path = default_path(scene)
    seconds = None
    if quick:  # the stretch past the 3 and 5 cm boxes only
        path = replace(path, waypoints=((QUICK_START, 0.0), path.waypoints[-1]))
        seconds = QUICK_DISTANCE / speed
    acq = Acquisition.drive(scene, path, speed=speed, seconds=seconds, seed=seed, tilt_deg=-45.0)
    return acq, acq.run("inprocess")


def _fig6_figure(scene, layers, truth: Any, path: Path, speed: float, chain_name: str) -> Path:
    """(b) the filtered height map, (c) free / obstacle / unknown with the true objects."""
    from matplotlib import colormaps
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch, Rectangle

    from workbench.io.rasters import north_up
    from workbench.viz.plots import UNKNOWN_GREY, _figure, save_figure

    x0, x1, y0, y1 = layers.extent()
    wide = (x1 - x0) >= (y1 - y0)
    if wide:  # a long drive: the two panels one above the other
        fig = _figure(11.0, 1.4 + 2 * 8.6 * (y1 - y0) / (x1 - x0))
        axes = fig.subplots(2, 1, sharex=True)
    else:
        fig = _figure(11.0, 1.0 + 4.6 * (y1 - y0) / (x1 - x0))
        axes = fig.subplots(1, 2, sharey=True)
    extent = (x0, x1, y0, y1)
    h = np.ma.masked_invalid(north_up(np.asarray(layers.layers["height_smoothed"], np.float64)))
    cmap = colormaps["viridis"].with_extremes(bad=UNKNOWN_GREY)
    im = axes[0].imshow(h, extent=extent, cmap=cmap, interpolation="nearest", vmin=-0.1, vmax=0.45)
    # one colour bar beside both panels keeps them the same size (the same x range)
    fig.colorbar(im, ax=list(axes), label="(b) height (m)", shrink=0.6)
    axes[0].set_title(
        f"(b) filtered height map (eq. 7, 11), {chain_name}, {100 * speed:.0f} cm/s", fontsize=9
    )
    memory = np.asarray(layers.layers.get("avoidance", layers.layers["memory"]), np.int64)
    seg = np.where(memory < 0, 0, np.where(memory >= 1, 2, 1))
    seg_cmap = ListedColormap([UNKNOWN_GREY, "#dcebc9", "#c62828"])
    axes[1].imshow(
        north_up(seg), extent=extent, cmap=seg_cmap, vmin=0, vmax=2, interpolation="nearest"
    )
    trail = north_up(truth.moving)
    if trail.any():
        axes[1].imshow(
            np.ma.masked_where(~trail, np.ones(trail.shape)),
            extent=extent,
            cmap=ListedColormap(["#7b1fa2"]),
            alpha=0.35,
            interpolation="nearest",
        )
    for ob in scene.objects_truth():
        if ob["moving"] or ob["kind"] == "wall":
            continue
        bx0, by0, bx1, by1 = ob["bbox"]
        if bx1 < x0 or bx0 > x1 or by1 < y0 or by0 > y1:
            continue
        axes[1].add_patch(
            Rectangle(
                (bx0, by0), bx1 - bx0, by1 - by0, fill=False, lw=0.8, ls="--", edgecolor="#1f3d7a"
            )
        )
        axes[1].annotate(ob["name"], (bx0, by1), fontsize=6, color="#1f3d7a", va="bottom")
    axes[1].set_title(
        "(c) free / obstacle segmentation for avoidance (eq. 12, 13, maps.avoidance)", fontsize=9
    )
    legend = [
        Patch(color="#dcebc9", label="free"),
        Patch(color="#c62828", label="obstacle (what the Nav2 export writes)"),
        Patch(color=UNKNOWN_GREY, label="unknown"),
        Patch(fill=False, ls="--", edgecolor="#1f3d7a", label="true object"),
    ]
    if trail.any():
        legend.append(Patch(color="#7b1fa2", alpha=0.35, label="walker trail (not scored)"))
    axes[1].legend(handles=legend, loc="lower right", fontsize=7, framealpha=0.9)
    for ax in axes:
        ax.set_aspect("equal")
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
    axes[-1].set_xlabel("x (m)")
    axes[0].set_ylabel("y (m)")
    if wide:
        axes[1].set_ylabel("y (m)")
    else:
        axes[0].set_xlabel("x (m)")
    return save_figure(fig, path)


def paper_gradient_row(quantum: float = 0.02, threshold: float = 0.04) -> Row:
    """The paper-mode obstacle test on exact steps: eq. (12) on quantised heights (A = ⌊z/q⌋)
    and eq. (13)'s g > 2 quanta — a 5 cm step is 2 quanta, not an obstacle; 6 cm is 3."""
    from workbench.maps.gradient import gradient, is_obstacle

    out = {}
    for step in (0.04, 0.05, 0.06):
        height = np.zeros((5, 5))
        height[:, 3:] = step
        g = gradient(height, mode="paper", quantum=quantum)
        marked = is_obstacle(g, threshold, mode="paper", quantum=quantum)
        out[step] = (round(float(np.nanmax(g)) / quantum), bool(marked.any()))
    text = "; ".join(
        f"{100 * step:.0f} cm step: g = {q} quanta, {'marked' if m else 'not marked'}"
        for step, (q, m) in out.items()
    )
    return Row(
        "fig6_paper_gradient",
        "eq. (12)–(13) as printed: a step on quantised heights (q = 2 cm) against g > 2 quanta",
        "threshold 2 quanta (= 4 cm); 5 cm claimed",
        text,
        "`workbench.maps.gradient.gradient(..., mode='paper')` and `is_obstacle` on an exact step "
        "of a flat map (A = ⌊z/q⌋ = 0 | 2 | 3): in the paper's own arithmetic a 5 cm step gives "
        "g = 2 quanta and is not marked; a real 5 cm box is marked only when noise lifts its "
        "cells' maximum to 6 cm or the ground's below 0 (Fig. 6 with the paper's map)",
        float(out[0.05][0]),
        {f"{100 * k:.0f}cm": {"quanta": q, "marked": m} for k, (q, m) in out.items()},
    )


def fig6_rows(seeds: int | Sequence[int], *, quick: bool, figures: Path | None = None) -> list[Row]:
    """Fig. 6 over `seeds`: drives at 0.20 and 0.35 m/s at tilt −45° through the DAF (the worked
    example's δ = 8 cm), each mapped twice — the default (metric) map and the paper's map as
    printed (`configs/maps/paper.toml`) — and scored by `workbench.metrics.map_metrics`: objects
    found (any cell / strict), the planner check on the Nav2 export read back (0.15 m robot,
    from the drive's route), 5 cm discrimination, false cells, RMSE."""
    from workbench.filters.chainfiles import load_chain
    from workbench.io.nav2 import exported_occupancy
    from workbench.maps import MapConfig, build_map, load_map_config
    from workbench.metrics import ROBOT_RADIUS, map_metrics, map_truth, planner_metrics

    seeds = _seeds(seeds)
    chain = load_chain(FIG6_FILTERS)
    configs = {"metric": MapConfig(), "paper": load_map_config(FIG6_PAPER_MAP)}
    runs: list[dict[str, Any]] = []
    for seed in seeds:
        for speed in FIG6_SPEEDS:
            acq, block = _drive(speed, seed, quick)
            for mode, config in configs.items():
                layers = build_map(block, mount=acq.mount, filters=chain, config=config)
                truth = map_truth(acq.scene, layers, times=block.t)
                score = map_metrics(layers, truth, threshold=config.terrain.threshold)
                occupancy, doc = exported_occupancy(layers)
                score["planner"] = planner_metrics(
                    occupancy,
                    truth,
                    origin=doc["origin"][:2],
                    resolution=doc["resolution"],
                    start=block.pose[:, :2],
                    threshold=config.terrain.threshold,
                )
                score.update(seed=seed, speed=speed, mode=mode, scans=block.n_scans)
                score["obstacles"] = len(layers.obstacles)
                runs.append(score)
                if figures is not None and seed == seeds[0] and mode == "metric":
                    _fig6_figure(
                        acq.scene,
                        layers,
                        truth,
                        figures / f"fig6-drive-{round(100 * speed)}cm_s.png",
                        speed,
                        "DAF δ = 8 cm",
                    )

    def pick(mode: str, speed: float) -> list[dict[str, Any]]:
        return [r for r in runs if r["mode"] == mode and r["speed"] == speed]

    def stat(key: str, mode: str, speed: float | None = None) -> Stat:
        speeds = FIG6_SPEEDS if speed is None else (speed,)
        return Stat.of(r[key] for s in speeds for r in pick(mode, s))

    how = (
        f"simulator yard ({FIG6_SCENE.relative_to(REPO)}) driven along its path at tilt −45°"
        f"{f' (quick: {QUICK_DISTANCE} m from x = {QUICK_START} m)' if quick else ''}, "
        f"{_seed_text(seeds)}, DAF {FIG6_FILTERS.relative_to(REPO)}; map vs the scene's ground "
        "truth by `workbench.metrics.map_metrics`: an object is found (any cell) when a marked "
        "cell (the default map's avoidance layer, the paper's map's memory ≥ 1) touches its "
        "footprint, strictly when ≥ 50 % of its true obstacle cells (its true step cells) are "
        "marked"
    )

    def objects(mode: str) -> str:
        parts = []
        for speed in FIG6_SPEEDS:
            seen = stat("objects_seen", mode, speed)
            parts.append(
                f"{100 * speed:.0f} cm/s: any cell {stat('object_recall', mode, speed).pct()}, "
                f"strict {stat('object_recall_strict', mode, speed).pct()} of {seen.mean:.1f} seen"
            )
        return "; ".join(parts)

    def marked(mode: str) -> str:
        parts = []
        for speed in FIG6_SPEEDS:
            rs = pick(mode, speed)
            counts = []
            for name in ("box-5cm", "box-3cm"):
                recs = [o for r in rs for o in r["objects"] if o["name"] == name and o["seen"]]
                hit = sum(o["found"] for o in recs)
                counts.append(f"{name.split('-')[1]} box marked in {hit}/{len(recs)}")
            parts.append(f"{100 * speed:.0f} cm/s: " + ", ".join(counts))
        return "; ".join(parts)

    def false_cells(mode: str) -> str:
        return "; ".join(
            f"{stat('false_obstacle_fraction', mode, s).pct(3)} "
            f"({stat('false_obstacles', mode, s).fmt(digits=1)} of "
            f"{stat('free_cells', mode, s).mean:.0f} cells) at {100 * s:.0f} cm/s"
            for s in FIG6_SPEEDS
        )

    def planner(mode: str) -> str:
        rs = [r["planner"] for r in runs if r["mode"] == mode]
        safe = sum(p["planner_safe"] for p in rs)
        reached: dict[str, int] = {}
        for p in rs:
            for name in p["planner_reachable"]:
                reached[name] = reached.get(name, 0) + 1
        low = sum(p["planner_low"] for p in rs)
        text = f"safe in {safe}/{len(rs)} runs"
        if reached:
            text += " (reachable: " + ", ".join(f"{k} {v}×" for k, v in sorted(reached.items()))
            text += ")"
        if low:
            text += f", bumps < 4 cm passable {sum(p['planner_passable'] for p in rs)}/{low}"
        return text

    n = len(seeds)
    safe_runs = [float(r["planner"]["planner_safe"]) for r in runs if r["mode"] == "metric"]
    recall = {m: stat("object_recall", m) for m in configs}
    strict = {m: stat("object_recall_strict", m) for m in configs}
    return [
        Row(
            "fig6_objects",
            "Fig. 6: obstacles ≥ 5 cm detected while driving at −45°, 20–35 cm/s (default map)",
            "all detected (a), segmented for avoidance (c)",
            objects("metric"),
            how + "; the default map (`configs/maps/default.toml`: g on metric heights > 4 cm)",
            recall["metric"].mean,
            {
                "runs": [r for r in runs if r["mode"] == "metric"],
                "sd": recall["metric"].sd,
                "strict": strict["metric"].mean,
                "strict_sd": strict["metric"].sd,
            },
            n=n,
        ),
        Row(
            "fig6_objects_paper_map",
            "Fig. 6 with the paper's map as printed (quantised g > 2 quanta, last point, unknown = 0)",
            "all detected",
            objects("paper"),
            f"the same drives mapped with `{FIG6_PAPER_MAP.relative_to(REPO)}`",
            recall["paper"].mean,
            {
                "runs": [r for r in runs if r["mode"] == "paper"],
                "sd": recall["paper"].sd,
                "strict": strict["paper"].mean,
                "strict_sd": strict["paper"].sd,
            },
            n=n,
        ),
        Row(
            "fig6_planner",
            f"planner check: no obstacle ≥ 5 cm reachable by a {ROBOT_RADIUS:.2f} m robot "
            "(default map / paper's map)",
            "segmented for avoidance (c)",
            f"default map: {planner('metric')} / paper's map: {planner('paper')}",
            "same drives: the Nav2 export (`obstacles.yaml`, the avoidance layer of the default "
            "map, the memory of the paper's) read back by map_server's trinary rule, occupied "
            f"cells inflated by {ROBOT_RADIUS} m, unknown not passable, reached 8-connected from "
            "the drive's route (`workbench.metrics.planner_metrics`): an obstacle is reachable "
            "when the robot's centre reaches one of its true step cells",
            float(np.mean(safe_runs)) if safe_runs else None,
            {"runs": [{k: r[k] for k in ("seed", "speed", "mode", "planner")} for r in runs]},
            n=n,
        ),
        paper_gradient_row(),
        Row(
            "fig6_discrimination",
            "5 cm height discrimination (threshold 2 quanta = 4 cm): runs with the box marked",
            "meets 5 cm",
            f"default map — {marked('metric')}; paper's map — {marked('paper')}",
            "same drives: the yard's 5 cm and 3 cm boxes, any marked cell on or next to them, "
            "counted over the seeds that saw them",
            None,
            n=n,
        ),
        Row(
            "fig6_false_cells",
            "false obstacle cells on observed free ground (default map / paper's map)",
            "not given",
            f"{false_cells('metric')} / paper's map: {false_cells('paper')}",
            "same drives: marked cells on observed ground two cells or more from any object or "
            "true step, walker trail left out",
            stat("false_obstacle_fraction", "metric").mean,
            {"sd": stat("false_obstacle_fraction", "metric").sd},
            n=n,
        ),
        Row(
            "fig6_height_rmse",
            "height map error on observed cells off the steps (default map)",
            "|Δz| ≤ 2.2 cm (eq. 4 estimate)",
            "; ".join(
                f"{stat('height_rmse_m', 'metric', s).fmt(100, 2, 'cm')} at {100 * s:.0f} cm/s"
                for s in FIG6_SPEEDS
            ),
            "same drives: map `height` (max per cell) against the true surface on the known "
            "cells off the true steps",
            stat("height_rmse_m", "metric").mean,
            {"sd": stat("height_rmse_m", "metric").sd},
            n=n,
        ),
    ]
