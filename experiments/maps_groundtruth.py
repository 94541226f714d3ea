"""The maps against the simulator's ground truth: a drive through `configs/scenes/yard.toml` at
0.25 m/s with the laser at −45°, mapped through the DAF, `none` and every baseline filter.

Per filter, all from `workbench.metrics.map_metrics`: object-level recall of the objects ≥ 5 cm
(high or deep) that the scans saw, lenient (any marked cell) and strict (half of the object's true
obstacle cells marked); cell recall and precision of the obstacle cells against the true steps
(eq. 12 applied to the true height field); false obstacle cells on flat ground as a
fraction of the observed free ground cells (target ≤ 0.1 %); the height RMSE on observed ground
cells; and what the walking pedestrian leaves behind. Obstacle cells are counted twice: in the
final map (after forgetting) and "ever" (any obstacle observation during the drive).

    python -m experiments.maps_groundtruth [--quick] [--out runs/maps_groundtruth] [--seed 0 | --seeds 0-9]

`--seeds` runs once per seed (``out/seed-N``) and reports every filter's figures as mean ± sd
(`over_seeds`, ``seeds.md``).

Writes `results.json`, `table.md` and the drive's range log (reused on a second run) to --out.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import signal
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np
from scipy import ndimage

from workbench.maps import MapConfig, MapLayers, MapPipeline
from workbench.metrics import map_metrics, map_truth
from workbench.scan import ScanBlock

HERE = Path(__file__).resolve().parent
REPO = HERE.parent

__all__ = ["SEED_KEYS", "evaluate", "main", "over_seeds", "run"]

SCENE = REPO / "configs" / "scenes" / "yard.toml"
SPEED = 0.25
TILT_DEG = -45.0
MIN_OBJECT_HEIGHT = 0.05
#: the sim's σ(ρ) is 1 cm + 0.1 %·ρ: 1.1–1.3 cm over the ground-looking beams
DAF = {"method": "daf", "sigma": 0.012, "v_target": 1.0, "v_robot": "pose"}
FILTERS: dict[str, list[dict[str, Any]]] = {
    "daf": [DAF],
    "none": [{"method": "none"}],
    "cas": [{"method": "cas"}],
    "median": [{"method": "median"}],
    "temporal-median": [{"method": "temporal-median"}],
    "shadow": [{"method": "shadow"}],
    "speckle": [{"method": "speckle"}],
    "sor": [{"method": "sor"}],
    "ror": [{"method": "ror"}],
}


def acquire(out: Path, *, seconds: float | None, seed: int) -> tuple[ScanBlock, Any, Any]:
    """The drive (cached in `out`), the scene and the true poses at each scan's beams."""
    from drivers.acquire import Acquisition
    from workbench.rangelog import load_range_log, save_range_log

    acq = Acquisition.drive(SCENE, speed=SPEED, tilt_deg=TILT_DEG, seconds=seconds, seed=seed)
    tag = f"drive-{seed}-{acq.n_scans}"
    path = out / f"{tag}.npz"
    truth_path = out / f"{tag}-truepose.npy"
    if path.exists() and truth_path.exists():
        return load_range_log(path), acq, np.load(truth_path)
    block = acq.run("inprocess")
    save_range_log(path, block)
    true_pose = acq.true_poses(block.t)
    np.save(truth_path, true_pose)
    return block, acq, true_pose


def _map(block: ScanBlock, mount: Any, chain: list[dict[str, Any]], config: MapConfig):
    """The final map and the cells that were ever observed as obstacles (keys)."""
    pipe = MapPipeline(mount, config, chain)
    ever: list[np.ndarray] = []
    observe = pipe.memory.observe_keys

    def spy(keys: np.ndarray, obstacle: np.ndarray) -> None:
        ever.append(np.asarray(keys)[np.asarray(obstacle, bool)])
        observe(keys, obstacle)

    pipe.memory.observe_keys = spy  # type: ignore[method-assign]
    started = time.perf_counter()
    for i in range(0, block.n_scans, 64):
        pipe.push(block.scans(slice(i, i + 64)))
    layers = pipe.finish()
    seconds = time.perf_counter() - started
    keys = np.unique(np.concatenate(ever)) if ever else np.empty(0, np.int64)
    m, n = pipe.height_map.grid.cells(keys)
    m0, _, n0, _ = layers.meta["cell_bounds"]
    ever_grid = np.zeros(layers.shape, bool)
    ok = (m - m0 >= 0) & (m - m0 < layers.shape[0]) & (n - n0 >= 0) & (n - n0 < layers.shape[1])
    ever_grid[m[ok] - m0, n[ok] - n0] = True
    return layers, ever_grid, seconds


def _walker_trail(
    scene: Any, layers: MapLayers, t: np.ndarray, name: str = "walker"
) -> tuple[np.ndarray, np.ndarray]:
    """Cells the pedestrian covered at times `t` (its disc plus one cell) and, per cell, the last
    time it was there (NaN never)."""
    last = np.full(layers.shape, np.nan)
    xc, yc = layers.cell_centres()
    for ti in t:
        ob = next(o for o in scene.objects_truth(float(ti)) if o["kind"] == "pedestrian")
        cx, cy = ob["center"]
        radius = 0.5 * (ob["bbox"][2] - ob["bbox"][0]) + layers.cell
        i0, i1 = np.searchsorted(xc, [cx - radius, cx + radius])
        j0, j1 = np.searchsorted(yc, [cy - radius, cy + radius])
        if i1 <= i0 or j1 <= j0:
            continue
        dx = xc[i0:i1, None] - cx
        dy = yc[None, j0:j1] - cy
        inside = dx**2 + dy**2 <= radius**2
        last[i0:i1, j0:j1][inside] = ti
    return np.isfinite(last), last


def evaluate(
    layers: MapLayers,
    ever: np.ndarray,
    scene: Any,
    *,
    walker: np.ndarray | None = None,
    walker_last: np.ndarray | None = None,
    t_end: float | None = None,
    window: np.ndarray | None = None,
    threshold: float = 0.04,
) -> dict[str, Any]:
    """Every figure of the module docstring for one map: `workbench.metrics.map_metrics` of the
    final map and of every cell ever marked, and what the walker left behind."""
    truth = map_truth(scene, layers)
    ring = ndimage.generate_binary_structure(2, 2)
    if walker is not None:
        truth = replace(truth, moving=ndimage.binary_dilation(walker, ring))
    scores = {
        name: map_metrics(
            layers, truth, threshold=threshold, min_height=MIN_OBJECT_HEIGHT, marked=marked
        )
        for name, marked in (("final", None), ("ever", ever))
    }
    out: dict[str, Any] = {"observed_cells": scores["final"]["observed_cells"]}
    for name, m in scores.items():
        out[f"step_recall_{name}"] = m["step_recall"]
        out[f"step_precision_{name}"] = m["step_precision"]
        out[f"false_flat_{name}"] = m["false_obstacles"]
        out[f"false_flat_fraction_{name}"] = m["false_obstacle_fraction"]
        out[f"object_recall_{name}"] = m["object_recall"]
        out[f"object_recall_strict_{name}"] = m["object_recall_strict"]
    out["flat_observed_cells"] = scores["final"]["free_cells"]
    per_object = [
        {
            "name": ever_rec["name"],
            "height": ever_rec["height"],
            "seen": ever_rec["seen"],
            "found_final": final_rec["found"],
            "found_ever": ever_rec["found"],
            "found_strict_ever": ever_rec["found_strict"],
            "footprint_fraction_ever": ever_rec["footprint_fraction"],
            "counts": ever_rec["counts"],
        }
        for final_rec, ever_rec in zip(
            scores["final"]["objects"], scores["ever"]["objects"], strict=True
        )
    ]
    counted = [o for o in per_object if o["counts"] and o["seen"]]
    out["objects"] = per_object
    out["objects_counted"] = len(counted)
    small = [o for o in per_object if not o["counts"] and o["seen"]]
    out["other_objects_marked"] = [o["name"] for o in small if o["found_ever"]]
    out["objects_missed"] = [o["name"] for o in counted if not o["found_ever"]]
    out["height_rmse_m"] = scores["final"]["height_rmse_m"]
    out["height_bias_m"] = scores["final"]["height_bias_m"]
    if walker is not None:
        final = layers.layers["memory"] >= 1
        observed = layers.layers["hits"] > 0
        object_cells = truth.object_ids > 0
        trail = walker & ~ndimage.binary_dilation(object_cells, ring, iterations=2)
        out["walker_cells_seen"] = int((trail & observed).sum())
        out["walker_marked_ever"] = int((trail & ever).sum())
        out["walker_marked_final"] = int((trail & final).sum())
        if window is not None:
            out["walker_marked_final_in_window"] = int((trail & final & window).sum())
        if walker_last is not None and t_end is not None and window is not None:
            age = t_end - walker_last
            for limit in (30, 60, 90):
                out[f"walker_marked_final_in_window_left_over_{limit}s"] = int(
                    (trail & final & window & (age > limit)).sum()
                )
    return out


def run(
    out: Path,
    *,
    quick: bool = False,
    seed: int = 0,
    filters: list[str] | None = None,
    park: float = 100.0,
    timeout: float = 600.0,
) -> dict[str, Any]:
    """The drive (plus `park` seconds standing at its end, so the data clock runs on and the
    memory forgets), mapped with every filter; writes results.json and table.md to `out`."""
    from workbench import filters as registry

    out.mkdir(parents=True, exist_ok=True)
    seconds = 20.0 if quick else None
    if not quick and park > 0:
        from drivers.acquire import Acquisition

        seconds = Acquisition.drive(SCENE, speed=SPEED, tilt_deg=TILT_DEG, seed=seed).duration
        seconds += park
    block, acq, true_pose = acquire(out, seconds=seconds, seed=seed)
    scene, mount = acq.scene, acq.mount
    config = MapConfig()
    wanted = filters or list(FILTERS)
    results: dict[str, Any] = {
        "scene": str(SCENE.relative_to(REPO)),
        "speed_m_s": SPEED,
        "tilt_deg": TILT_DEG,
        "seed": seed,
        "scans": block.n_scans,
        "duration_s": float(block.t[-1] - block.t[0]),
        "parked_s": 0.0 if quick else park,
        "config": config.to_dict(),
        "filters": {},
    }
    runs: list[tuple[str, ScanBlock, list[dict[str, Any]]]] = []
    for name in wanted:
        chain = FILTERS[name]
        if chain[0]["method"] not in registry.REGISTRY:
            results["filters"][name] = {"skipped": "filter not registered"}
            continue
        runs.append((name, block, chain))
    if "daf" in wanted:
        runs.insert(1, ("daf, true poses", block.replace(pose=true_pose), FILTERS["daf"]))
    for name, blk, chain in runs:
        try:
            with _time_limit(timeout):
                layers, ever, secs = _map(blk, mount, chain, config)
        except Exception as err:  # a baseline that cannot run here must not hide the others
            results["filters"][name] = {"error": f"{type(err).__name__}: {err}"}
            print(f"{name:<16} {results['filters'][name]['error']}", flush=True)
            _write(out, results)
            continue
        walker, walker_last = _walker_trail(scene, layers, blk.t[::4])
        robot_m, robot_n = np.floor((blk.pose[-1, :2] - layers.origin) / layers.cell).astype(int)
        half = config.terrain.forget_window // 2
        window = np.zeros(layers.shape, bool)
        window[
            max(robot_m - half, 0) : max(robot_m - half + config.terrain.forget_window, 0),
            max(robot_n - half, 0) : max(robot_n - half + config.terrain.forget_window, 0),
        ] = True
        res = evaluate(
            layers,
            ever,
            scene,
            walker=walker,
            walker_last=walker_last,
            t_end=float(blk.t[-1]),
            window=window,
        )
        res["seconds"] = secs
        res["obstacles"] = len(layers.obstacles)
        results["filters"][name] = res
        print(_line(name, res), flush=True)
        _write(out, results)  # after every filter: a slow baseline cannot lose the others
    _write(out, results)
    return results


def _write(out: Path, results: dict[str, Any]) -> None:
    (out / "results.json").write_text(json.dumps(results, indent=2, default=float) + "\n")
    (out / "table.md").write_text(table(results) + "\n")


@contextlib.contextmanager
def _time_limit(seconds: float):
    """Raise TimeoutError in the main thread after `seconds` (Unix; no limit elsewhere)."""
    if not hasattr(signal, "SIGALRM") or seconds <= 0:
        yield
        return

    def expire(signum: int, frame: Any) -> None:
        msg = f"took longer than {seconds:g} s"
        raise TimeoutError(msg)

    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, seconds)
    try:
        yield
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)


def _pct(v: float) -> str:
    return f"{100 * v:.1f} %"


def _line(name: str, r: dict[str, Any]) -> str:
    return (
        f"{name:<16} objects {r['object_recall_ever']:.0%} (final {r['object_recall_final']:.0%}) "
        f"step recall {_pct(r['step_recall_ever'])} precision {_pct(r['step_precision_ever'])} "
        f"false flat {100 * r['false_flat_fraction_ever']:.3f} % rmse {100 * r['height_rmse_m']:.2f} cm"
    )


def table(results: dict[str, Any]) -> str:
    """The side-by-side Markdown table."""
    head = (
        "| filter | objects ≥ 5 cm found (ever / final) | step cells recall / precision | "
        "objects found strict (ever / final) | false obstacle cells on flat ground (ever / final) | "
        "height RMSE on known cells off steps | pedestrian trail marked ever / still marked |\n"
        "|---|---|---|---|---|---|---|"
    )
    rows = [head]
    for name, r in results["filters"].items():
        if "object_recall_ever" not in r:
            rows.append(f"| {name} | {r.get('error') or r.get('skipped')} | | | | | |")
            continue
        n = r["objects_counted"]
        rows.append(
            f"| {name} | {round(r['object_recall_ever'] * n)}/{n} / "
            f"{round(r['object_recall_final'] * n)}/{n} | "
            f"{_pct(r['step_recall_ever'])} / {_pct(r['step_precision_ever'])} | "
            f"{_pct(r['object_recall_strict_ever'])} / {_pct(r['object_recall_strict_final'])} | "
            f"{r['false_flat_ever']} = {100 * r['false_flat_fraction_ever']:.3f} % / "
            f"{r['false_flat_final']} = {100 * r['false_flat_fraction_final']:.3f} % | "
            f"{100 * r['height_rmse_m']:.2f} cm (bias {100 * r['height_bias_m']:+.2f}) | "
            f"{r.get('walker_marked_ever', '–')} / {r.get('walker_marked_final', '–')} "
            f"({r.get('walker_marked_final_in_window', '–')} in the window, "
            f"{r.get('walker_marked_final_in_window_left_over_90s', '–')} left > 90 s ago) "
            f"of {r.get('walker_cells_seen', '–')} seen |"
        )
    return "\n".join(rows)


#: the figures `over_seeds` reports as mean ± sd
SEED_KEYS = (
    "object_recall_ever",
    "object_recall_strict_ever",
    "object_recall_final",
    "object_recall_strict_final",
    "step_recall_ever",
    "step_precision_ever",
    "false_flat_fraction_ever",
    "false_flat_fraction_final",
    "height_rmse_m",
)


def over_seeds(out: Path, seeds: list[int], **kwargs: Any) -> dict[str, Any]:
    """`run` once per seed (in ``out/seed-N``) and every filter's `SEED_KEYS` as mean ± sd over
    the seeds (`experiments.seeds.Stat`); writes ``seeds.json`` and ``seeds.md`` to `out`."""
    from experiments.seeds import Stat

    per_seed = {seed: run(out / f"seed-{seed}", seed=seed, **kwargs) for seed in seeds}
    names = list(dict.fromkeys(n for r in per_seed.values() for n in r["filters"]))
    stats: dict[str, dict[str, Stat]] = {}
    for name in names:
        runs = [r["filters"].get(name, {}) for r in per_seed.values()]
        runs = [r for r in runs if "object_recall_ever" in r]
        stats[name] = {k: Stat.of(r[k] for r in runs) for k in SEED_KEYS}
    head = (
        f"Seeds: {', '.join(map(str, seeds))}; mean ± sd\n\n"
        "| filter | objects found any / strict (ever) | objects found any / strict (final) | "
        "step recall / precision (ever) | false flat cells (ever / final) | height RMSE |\n"
        "|---|---|---|---|---|---|"
    )
    rows = [head]
    for name, st in stats.items():
        rows.append(
            f"| {name} | {st['object_recall_ever'].pct()} / {st['object_recall_strict_ever'].pct()} | "
            f"{st['object_recall_final'].pct()} / {st['object_recall_strict_final'].pct()} | "
            f"{st['step_recall_ever'].pct()} / {st['step_precision_ever'].pct()} | "
            f"{st['false_flat_fraction_ever'].pct(3)} / {st['false_flat_fraction_final'].pct(3)} | "
            f"{st['height_rmse_m'].fmt(100, 2, 'cm')} |"
        )
    table_md = "\n".join(rows)
    doc = {
        "seeds": seeds,
        "filters": {
            n: {k: {"mean": v.mean, "sd": v.sd, "n": v.n} for k, v in st.items()}
            for n, st in stats.items()
        },
    }
    out.mkdir(parents=True, exist_ok=True)
    (out / "seeds.json").write_text(json.dumps(doc, indent=2, default=float) + "\n")
    (out / "seeds.md").write_text(table_md + "\n")
    return {"seeds": seeds, "stats": stats, "table": table_md}


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="a 20 s drive")
    parser.add_argument("--out", type=Path, default=REPO / "runs" / "maps_groundtruth")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--seeds", help="e.g. 0-9: one run per seed (out/seed-N) and the figures as mean ± sd"
    )
    parser.add_argument(
        "--park", type=float, default=100.0, help="seconds standing at the end of the path (100)"
    )
    parser.add_argument("--filters", help="comma-separated subset of " + ", ".join(FILTERS))
    parser.add_argument(
        "--timeout", type=float, default=600.0, help="seconds per filter before giving up (600)"
    )
    args = parser.parse_args(argv)
    wanted = args.filters.split(",") if args.filters else None
    if args.seeds:
        from experiments.seeds import parse_seeds

        seeds = parse_seeds(args.seeds)
        print(f"seeds: {', '.join(map(str, seeds))}")
        summary = over_seeds(
            args.out,
            seeds,
            quick=args.quick,
            filters=wanted,
            park=args.park,
            timeout=args.timeout,
        )
        print(summary["table"])
        return 0
    results = run(
        args.out,
        quick=args.quick,
        seed=args.seed,
        filters=wanted,
        park=args.park,
        timeout=args.timeout,
    )
    print(table(results))
    return 0


if __name__ == "__main__":
    sys.exit(main())
