"""The cells of the comparative study: one simulated drive per acquisition cell (stored as a
labelled range log and its truth), one filter setting on one drive per evaluation cell (reading
scores, map scores against the simulator's ground truth, throughput and streaming latency).
Every random number comes from the cell's seed, so a re-run gives the same scores."""

from __future__ import annotations

import itertools
import math
import time
from pathlib import Path
from typing import Any

import numpy as np

from workbench.study.config import CompareConfig, scene_for

__all__ = [
    "ARTIFACTS",
    "CELL_KEYS",
    "LATENCY_PROBE",
    "SCORE_KEYS",
    "SETTING_KEYS",
    "TIMING_KEYS",
    "acquire_cell",
    "evaluate_cell",
    "grid_cells",
    "map_metrics",
]

#: the scores a re-run must reproduce exactly (timings are measured, not reproduced)
SCORE_KEYS = (
    "mixed_removed",
    "impulse_removed",
    "garbled_removed",
    "dropout_removed",
    "valid_lost",
    "valid_lost_obstacle",
    "valid_lost_ground",
    "precision",
    "recall",
    "f1",
    "height_rmse_m",
    "step_recall",
    "step_precision",
    "false_obstacle_fraction",
    "object_recall",
    "object_recall_strict",
    "object_precision",
)
#: measured, not reproduced: kept out of results.csv / results.json (they go to timings.csv)
TIMING_KEYS = ("readings_per_s", "filter_seconds", "map_seconds")
ARTIFACTS = ("mixed", "impulse", "garbled", "dropout")
CELL_KEYS = ("id", "scene", "artifacts", "robot_speed", "target_speed", "seed")
SETTING_KEYS = ("filter", "family", "param", "value", "label")


def grid_cells(config: CompareConfig) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """The acquisition cells (one simulated drive each) and the evaluation cells (a drive × a
    filter setting), both JSON-able, with seeds derived from the config's seed and the cell."""
    from workbench.study.grid import cell_seed

    target_speeds: tuple[float | None, ...] = config.target_speeds or (None,)
    acquisitions = []
    for scene, level, v_robot, v_target, rep in itertools.product(
        config.scenes, config.artifacts, config.robot_speeds, target_speeds, range(config.repeats)
    ):
        cell = {
            "scene": scene,
            "artifacts": level.name,
            "model": dict(level.model),
            "robot_speed": float(v_robot),
            "target_speed": None if v_target is None else float(v_target),
            "seconds": config.seconds,
            "tilt_deg": config.tilt_deg,
            "repeat": rep,
        }
        cell["seed"] = cell_seed(cell, config.seed) % (2**31)
        cell["id"] = f"acq{len(acquisitions):03d}"
        acquisitions.append(cell)
    settings = []
    for sweep in config.filters:
        for setting in sweep.settings():
            swept = setting["swept"]
            label = " ".join([sweep.name, *(f"{k}={v}" for k, v in swept.items())])
            settings.append(
                {
                    "filter": sweep.name,
                    "family": sweep.family,
                    "method": sweep.method,
                    "dedup": sweep.dedup,
                    # one swept parameter: its name and value; a grid: "k,sigma" and "2.0,0.01"
                    "param": ",".join(swept) or None,
                    "value": next(iter(swept.values()))
                    if len(swept) == 1
                    else ",".join(map(str, swept.values())) or None,
                    "params": setting["params"],
                    "label": label,
                }
            )
    evaluations = [{**{k: a[k] for k in CELL_KEYS}, **s} for a in acquisitions for s in settings]
    return acquisitions, evaluations


def acquire_cell(cell: dict[str, Any]) -> dict[str, Any]:
    """Simulate one drive and store it in ``cell["log_dir"]``: `<id>.npz` (the labelled range
    log) and `<id>-truth.npz` (object id of every reading and whether it is an obstacle)."""
    from drivers.acquire import Acquisition
    from workbench.mount import rig_meta
    from workbench.rangelog import save_range_log

    out = Path(cell["log_dir"])
    log_path = out / f"{cell['id']}.npz"
    truth_path = out / f"{cell['id']}-truth.npz"
    start = time.perf_counter()
    acq = Acquisition.drive(
        scene_for(cell),
        speed=cell["robot_speed"],
        seconds=cell["seconds"],
        tilt_deg=cell["tilt_deg"],
        seed=cell["seed"],
        model=cell["model"] or None,
        truth_fields=("true_range", "object_id"),
    )
    block = acq.run("inprocess")
    object_id = acq.truth("object_id")
    flags = np.array([False, *(bool(getattr(o, "obstacle", True)) for o in acq.scene.objects)])
    obstacle = (object_id >= 1) & flags[np.clip(object_id, 0, len(flags) - 1).astype(int)]
    block.meta.update(rig_meta(acq.robot_config))  # the log carries the mount it was made with
    block.meta.update({"compare_cell": {k: v for k, v in cell.items() if k != "log_dir"}})
    save_range_log(log_path, block)
    np.savez_compressed(truth_path, object_id=object_id, obstacle=obstacle)
    counts = np.bincount(block.labels.ravel(), minlength=5) if block.labels is not None else []
    return {
        "id": cell["id"],
        "log": str(log_path),
        "truth": str(truth_path),
        "scans": block.n_scans,
        "readings": int(block.ranges.size),
        "labels": [int(c) for c in counts],
        "sim_seconds": time.perf_counter() - start,
    }


#: single-scan pushes used to measure a streaming filter's delay; a filter still holding all of
#: them is offline or windowed ("≥" in the tables)
LATENCY_PROBE = 8


def _latency_scans(
    spec_: Any, params: Any, block: Any, mount: Any, probe: int = LATENCY_PROBE
) -> int:
    """Scans held back by the streaming form after `probe` single-scan pushes (its delay)."""
    stream = spec_.stream(params, mount=mount)
    emitted = 0
    n = min(probe, block.n_scans)
    for i in range(n):
        out = stream.push(block.scans(slice(i, i + 1)))
        if out is not None:
            emitted += out.n_scans
    return n - emitted


def evaluate_cell(cell: dict[str, Any]) -> dict[str, Any]:
    """One filter setting on one stored drive: reading scores, map scores, throughput, latency."""
    from workbench import filters as registry
    from workbench.maps.config import MapConfig, load_map_config
    from workbench.maps.pipeline import build_map
    from workbench.metrics import score_readings
    from workbench.mount import resolve_mount
    from workbench.rangelog import load_range_log

    block = load_range_log(cell["log"])
    truth = np.load(cell["truth"])
    mount = resolve_mount(block.meta, source=str(cell["log"]))
    spec_ = registry.get(cell["method"])
    params = spec_.make_params(cell["params"], source=f"compare cell {cell['label']}")
    start = time.perf_counter()
    if cell.get("dedup"):
        from workbench.study.dedup import dedup_keep

        keep = dedup_keep(block, cell["method"], params, mount=mount)
    else:
        keep = spec_.batch(block, params, mount=mount)
    filter_s = time.perf_counter() - start
    scores = score_readings(block, keep, obstacle_mask=truth["obstacle"])
    latency = _latency_scans(spec_, params, block, mount)
    scan_period = float(np.median(np.diff(block.t))) if block.n_scans > 1 else math.nan
    config = load_map_config(cell["map_config"]) if cell.get("map_config") else MapConfig()
    start = time.perf_counter()
    layers = build_map(
        block.replace(keep=keep), mount=mount, filters=[{"method": "none"}], config=config
    )
    map_s = time.perf_counter() - start
    scene = scene_for(cell)
    maps = map_metrics(layers, scene, times=block.t[::8], threshold=config.terrain.threshold)
    return {
        **{k: cell[k] for k in CELL_KEYS},
        **{k: cell[k] for k in SETTING_KEYS},
        "params": cell["params"],
        **{k: v for k, v in scores.items() if not k.startswith("_")},
        **maps,
        "filter_seconds": filter_s,
        "readings_per_s": block.ranges.size / filter_s if filter_s > 0 else math.nan,
        "latency_scans": latency,
        "latency_s": latency * scan_period,
        "map_seconds": map_s,
    }


# -- map scores ----------------------------------------------------------------------------------
def map_metrics(
    layers: Any,
    scene: Any,
    *,
    times: np.ndarray | None = None,
    threshold: float = 0.04,
) -> dict[str, Any]:
    """`workbench.metrics.map_metrics` of a map against a simulated scene's truth (the
    pedestrians' cells at `times` left out of the free ground), without the per-object records."""
    from workbench import metrics

    truth = metrics.map_truth(scene, layers, times=times)
    scores = metrics.map_metrics(layers, truth, threshold=threshold)
    return {k: v for k, v in scores.items() if k != "objects"}
