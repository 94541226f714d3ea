"""The comparative filter study behind `workbench compare`: which filter, with which parameters,
for my sensor and speed?

A grid over scenes × artifact levels × robot and target speeds (simulated drives, PAPER §7) ×
filters × parameter values. Per cell: the per-reading scores of `workbench.metrics` (removed per
artifact class, valid readings lost on obstacles and on the ground), map scores against the
simulator's ground truth (height RMSE, step recall/precision, false obstacles, objects found;
eq. 7, 12, 13) and the filter's throughput and streaming latency. Every random number comes from
the cell's seed, so a re-run gives the same scores. Composition root: imports the simulator,
the pipeline and matplotlib lazily.
"""

from __future__ import annotations

import base64
import csv
import dataclasses
import html
import itertools
import json
import logging
import math
import time
import tomllib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from workbench.atomic import atomic_path, write_text_atomic
from workbench.config import (
    CONFIG_DIR,
    ConfigError,
    ConfigValueError,
    from_mapping,
    read_toml,
    spec,
)
from workbench.manifest import jsonable

__all__ = [
    "SCORE_KEYS",
    "ArtifactLevel",
    "CompareConfig",
    "FilterSweep",
    "acquire_cell",
    "evaluate_cell",
    "grid_cells",
    "load_compare_config",
    "map_metrics",
    "run_compare",
    "summarise",
]

log = logging.getLogger(__name__)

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
    "object_precision",
)
#: measured, not reproduced: kept out of results.csv / results.json (they go to timings.csv)
TIMING_KEYS = ("readings_per_s", "filter_seconds", "map_seconds")
ARTIFACTS = ("mixed", "impulse", "garbled", "dropout")
CELL_KEYS = ("id", "scene", "artifacts", "robot_speed", "target_speed", "seed")
SETTING_KEYS = ("filter", "param", "value", "label")


# -- configuration -------------------------------------------------------------------------------
@dataclass(frozen=True)
class ArtifactLevel:
    """One artifact level: a name and overrides of the simulator's beam model (`BeamModel`
    fields, e.g. ``impulse_rate``, ``dropout_rate``, ``mixed_prob``, ``footprint_scale``)."""

    name: str
    model: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class FilterSweep:
    """A filter and the values of one parameter to sweep (a threshold-sweep curve).

    method : a registered filter name. name : the curve's name in tables and plots (default the
    method; give one when a method is swept twice, e.g. the DAF with and without its velocity
    term). param : the swept parameter (omit for a single run at `fixed`). values : its values,
    in the order of the curve. fixed : the other parameters.
    """

    method: str
    name: str = ""
    param: str = ""
    values: tuple[Any, ...] = ()
    fixed: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not self.name:
            object.__setattr__(self, "name", self.method)
        if bool(self.param) != bool(self.values):
            raise ConfigValueError(
                "values",
                f"param and values go together: param={self.param!r}, values={self.values!r}",
            )


@dataclass(frozen=True)
class CompareConfig:
    """`configs/experiments/compare.toml` (every key documented in README "Comparative study")."""

    scenes: tuple[str, ...]
    filters: tuple[FilterSweep, ...]
    artifacts: tuple[ArtifactLevel, ...] = (ArtifactLevel("nominal"),)
    robot_speeds: tuple[float, ...] = (0.25,)
    target_speeds: tuple[float, ...] = ()
    seconds: float = field(default=20.0, metadata=spec(lo=0.5, hi=3600.0))
    tilt_deg: float = field(default=-45.0, metadata=spec(lo=-50.0, hi=15.0))
    seed: int = 0
    repeats: int = field(default=1, metadata=spec(lo=1, hi=100))
    description: str = ""
    map_config: str = ""

    def __post_init__(self) -> None:
        if not self.scenes:
            raise ConfigValueError("scenes", "at least one scene is needed")
        if not self.filters:
            raise ConfigValueError("filters", "at least one [[filters]] table is needed")
        for i, v in enumerate(self.robot_speeds):
            if not 0.0 < v <= 2.0:
                raise ConfigValueError(f"robot_speeds[{i}]", f"must be in (0, 2] m/s, got {v!r}")
        for i, v in enumerate(self.target_speeds):
            if not 0.0 <= v <= 5.0:
                raise ConfigValueError(f"target_speeds[{i}]", f"must be in [0, 5] m/s, got {v!r}")
        curves = [f.name or f.method for f in self.filters]
        if len(set(curves)) != len(curves):
            raise ConfigValueError(
                "filters", f"two [[filters]] share a name, give each a distinct name: {curves}"
            )
        names = [a.name for a in self.artifacts]
        if len(set(names)) != len(names):
            raise ConfigValueError("artifacts", f"artifact level names must be unique, got {names}")


def load_compare_config(path: str | Path) -> CompareConfig:
    """Read and check a compare config; errors name the file and the key (`ConfigError`).

    Filters and their parameters, scenes, target speeds and beam-model keys are all checked
    now, not mid-run."""
    from workbench import filters as registry

    path = Path(path)
    source = str(path)
    data = read_toml(path)
    config = from_mapping(data, CompareConfig, source=source)
    for i, sweep in enumerate(config.filters):
        prefix = f"filters[{i}]"
        if sweep.method not in registry.REGISTRY:
            raise ConfigError(
                source,
                f"{prefix}.method",
                f"unknown filter {sweep.method!r}; known filters: {', '.join(registry.REGISTRY)}",
            )
        spec_ = registry.get(sweep.method)
        for value in sweep.values or (None,):
            params = dict(sweep.fixed)
            if sweep.param:
                params[sweep.param] = value
            spec_.make_params(params, source=source, prefix=prefix)
    for i, scene in enumerate(config.scenes):
        if not _scene_path(scene).exists():
            raise ConfigError(source, f"scenes[{i}]", f"no scene {scene!r} ({_scene_path(scene)})")
        for j, speed in enumerate(config.target_speeds or (None,)):
            try:
                _scene_for({"scene": scene, "target_speed": speed})
            except ConfigError as err:
                key = f"target_speeds[{j}]" if speed is not None else f"scenes[{i}]"
                raise ConfigError(source, key, f"scene {scene!r} refuses it: {err}") from err
    from drivers.sim.lidar import BeamModel

    known = {f.name for f in dataclasses.fields(BeamModel)}
    for i, level in enumerate(config.artifacts):
        for key in level.model:
            if key not in known:
                raise ConfigError(
                    source,
                    f"artifacts[{i}].model.{key}",
                    f"unknown beam model key; known: {', '.join(sorted(known))}",
                )
    return config


def _scene_path(scene: str) -> Path:
    p = Path(scene)
    if p.suffix == ".toml":
        return p if p.is_absolute() or p.exists() else CONFIG_DIR.parent / p
    return CONFIG_DIR / "scenes" / f"{scene}.toml"


# -- the grid ------------------------------------------------------------------------------------
def grid_cells(config: CompareConfig) -> tuple[list[dict[str, Any]], list[dict[str, Any]]]:
    """The acquisition cells (one simulated drive each) and the evaluation cells (a drive × a
    filter setting), both JSON-able, with seeds derived from the config's seed and the cell."""
    from workbench.grid import cell_seed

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
        for value in sweep.values or (None,):
            params = dict(sweep.fixed)
            if sweep.param:
                params[sweep.param] = value
            label = sweep.name if not sweep.param else f"{sweep.name} {sweep.param}={value}"
            settings.append(
                {
                    "filter": sweep.name,
                    "method": sweep.method,
                    "param": sweep.param or None,
                    "value": value,
                    "params": params,
                    "label": label,
                }
            )
    evaluations = [{**{k: a[k] for k in CELL_KEYS}, **s} for a in acquisitions for s in settings]
    return acquisitions, evaluations


def _scene_for(cell: dict[str, Any]) -> Any:
    from drivers.sim.scene import scene_from_mapping

    path = _scene_path(cell["scene"])
    data = tomllib.loads(path.read_text())
    if cell.get("target_speed") is not None:
        for obj in data.get("objects", []):
            if obj.get("kind") == "pedestrian":
                obj["speed_m_s"] = cell["target_speed"]
    return scene_from_mapping(data, source=str(path), base_dir=path.parent)


def acquire_cell(cell: dict[str, Any]) -> dict[str, Any]:
    """Simulate one drive and store it in ``cell["log_dir"]``: `<id>.npz` (the labelled range
    log) and `<id>-truth.npz` (object id of every reading and whether it is an obstacle)."""
    from drivers.acquire import Acquisition
    from workbench.io import save_range_log

    out = Path(cell["log_dir"])
    log_path = out / f"{cell['id']}.npz"
    truth_path = out / f"{cell['id']}-truth.npz"
    start = time.perf_counter()
    acq = Acquisition.drive(
        _scene_for(cell),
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
    from workbench.config import load_robot
    from workbench.io import load_range_log
    from workbench.metrics import reading_metrics
    from workbench.pipeline import MapConfig, build_map, load_map_config

    block = load_range_log(cell["log"])
    truth = np.load(cell["truth"])
    mount = load_robot().mount.to_mount()
    spec_ = registry.get(cell["method"])
    params = spec_.make_params(cell["params"], source=f"compare cell {cell['label']}")
    start = time.perf_counter()
    keep = spec_.batch(block, params, mount=mount)
    filter_s = time.perf_counter() - start
    finite = np.isfinite(block.ranges)
    scores = reading_metrics(block.labels, keep, valid_mask=finite, obstacle_mask=truth["obstacle"])
    # the dropouts are readings with no range: scored over every reading, not only finite ones
    dropouts = block.labels == 3
    scores["n_dropout"] = int(dropouts.sum())
    scores["dropout_removed"] = float((~keep[dropouts]).mean()) if dropouts.any() else math.nan
    latency = _latency_scans(spec_, params, block, mount)
    scan_period = float(np.median(np.diff(block.t))) if block.n_scans > 1 else math.nan
    config = load_map_config(cell["map_config"]) if cell.get("map_config") else MapConfig()
    start = time.perf_counter()
    layers = build_map(
        block.replace(keep=keep), mount=mount, filters=[{"method": "none"}], config=config
    )
    map_s = time.perf_counter() - start
    scene = _scene_for(cell)
    maps = map_metrics(layers, scene, times=block.t, threshold=config.terrain.threshold)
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
    """A map against the scene's ground truth (cells of `layers`; the pedestrians' trail, when
    `times` are given, is left out of the free-ground scores).

    Returns
    -------
    dict — `height_rmse_m` / `height_bias_m` on observed free ground away from objects; the true
    steps (eq. 12 on the true height field > `threshold`): `step_recall` (observed true steps with
    an obstacle cell within one cell) and `step_precision` (obstacle cells within one cell of a
    true step or obstacle); `false_obstacles` / `false_obstacle_fraction` (obstacle cells on
    observed flat ground); `object_recall` over the static obstacle objects seen (≥ 3 observed
    cells), `objects_seen`, `objects_found`; `object_precision` over the `obstacle_regions`
    (8-connected obstacle cells) — the share touching a true step, obstacle or the pedestrian's
    trail; `observed_cells`, `obstacle_cells`.
    """
    from scipy import ndimage

    from workbench.terrain import gradient

    gt = scene.ground_truth(layers.origin, layers.cell, layers.shape)
    observed = np.asarray(layers.layers["hits"]) > 0
    marked = (np.asarray(layers.layers["memory"]) >= 1) & observed
    inside = np.isfinite(gt.heights)
    ring = ndimage.generate_binary_structure(2, 2)
    true_step = inside & (gradient(np.where(inside, gt.heights, np.nan)) > threshold)
    true_any = true_step | (gt.obstacle != 0)
    objects = gt.object_ids > 0
    flat = observed & inside & (gt.object_ids == 0)
    flat &= ~ndimage.binary_dilation(true_step | objects, ring, iterations=2)
    walker_zone = None
    if times is not None and len(times):
        trail = np.zeros(layers.shape, bool)
        for positions in scene.pedestrian_positions(np.asarray(times)[::8]).values():
            m = np.floor((positions[:, 0] - layers.origin[0]) / layers.cell).astype(int)
            n = np.floor((positions[:, 1] - layers.origin[1]) / layers.cell).astype(int)
            ok = (m >= 0) & (m < layers.shape[0]) & (n >= 0) & (n < layers.shape[1])
            trail[m[ok], n[ok]] = True
        # a pedestrian is ~0.5 m across: its cells and a margin
        if trail.any():
            walker_zone = ndimage.binary_dilation(
                trail, ring, iterations=max(1, round(0.5 / layers.cell))
            )
            flat &= ~walker_zone
    steps_seen = true_step & observed
    near_marked = ndimage.binary_dilation(marked, ring, iterations=1)
    near_true = ndimage.binary_dilation(true_any, ring, iterations=1)
    # object level: connected obstacle regions (8-connected, as the segmentation) that touch a
    # true step or obstacle, or the pedestrian's trail (a moving obstacle seen), are right
    regions, n_regions = ndimage.label(marked, structure=ring)
    right_zone = near_true | (walker_zone if walker_zone is not None else False)
    right = np.unique(regions[right_zone & marked])
    n_right = int((right > 0).sum())
    out: dict[str, Any] = {
        "observed_cells": int(observed.sum()),
        "obstacle_cells": int(marked.sum()),
        "step_recall": _frac(int((steps_seen & near_marked).sum()), int(steps_seen.sum())),
        "step_precision": _frac(int((marked & near_true).sum()), int(marked.sum())),
        "false_obstacles": int((marked & flat).sum()),
        "false_obstacle_fraction": _frac(int((marked & flat).sum()), int(flat.sum())),
        "obstacle_regions": int(n_regions),
        "object_precision": _frac(n_right, int(n_regions)),
    }
    err = np.asarray(layers.layers["height"])[flat] - gt.heights[flat]
    err = err[np.isfinite(err)]
    out["height_rmse_m"] = float(np.sqrt(np.mean(err**2))) if err.size else math.nan
    out["height_bias_m"] = float(np.mean(err)) if err.size else math.nan
    seen = found = 0
    for ob in scene.objects_truth():
        if ob["moving"] or not ob["obstacle"]:
            continue
        region = ndimage.binary_dilation(gt.object_ids == ob["id"], ring, iterations=1)
        if (region & observed).sum() >= 3:
            seen += 1
            found += bool((region & marked).any())
    out.update(objects_seen=seen, objects_found=found, object_recall=_frac(found, seen))
    return out


def _frac(num: int, den: int) -> float:
    return num / den if den else math.nan


# -- tables --------------------------------------------------------------------------------------
CSV_COLUMNS = (
    *CELL_KEYS,
    *SETTING_KEYS,
    *[f"n_{a}" for a in ARTIFACTS],
    *[f"{a}_removed" for a in ARTIFACTS],
    "n_valid",
    "valid_lost",
    "valid_lost_obstacle",
    "valid_lost_ground",
    "precision",
    "recall",
    "f1",
    "height_rmse_m",
    "height_bias_m",
    "step_recall",
    "step_precision",
    "false_obstacles",
    "false_obstacle_fraction",
    "objects_seen",
    "objects_found",
    "object_recall",
    "obstacle_regions",
    "object_precision",
    "latency_scans",
    "latency_s",
    "error",
)
TIMING_COLUMNS = ("id", "label", *TIMING_KEYS)


def _finite(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def _mean(values: list[Any]) -> float:
    finite = [v for v in values if _finite(v)]
    return float(np.mean(finite)) if finite else math.nan


def summarise(results: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per filter setting: the scores averaged over every drive of the grid."""
    out = []
    labels = list(dict.fromkeys(r["label"] for r in results if "error" not in r))
    for label in labels:
        rows = [r for r in results if r.get("label") == label and "error" not in r]
        row: dict[str, Any] = {k: rows[0][k] for k in SETTING_KEYS}
        for key in (*SCORE_KEYS, "readings_per_s", "latency_s", "false_obstacles"):
            row[key] = _mean([r.get(key) for r in rows])
        row["latency_capped"] = any(r.get("latency_scans") == LATENCY_PROBE for r in rows)
        row["cells"] = len(rows)
        out.append(row)
    return out


def _pct(v: Any) -> str:
    return f"{100 * v:.1f} %" if _finite(v) else "—"


def _scaled(v: Any, factor: float, fmt: str) -> str:
    return format(v * factor, fmt) if _finite(v) else "—"


def markdown_summary(summary: list[dict[str, Any]]) -> str:
    """The summary as a Markdown table (means over the drives)."""
    head = [
        "filter setting",
        "mixed removed",
        "impulse removed",
        "valid lost",
        "lost on obstacles",
        "lost on ground",
        "F1",
        "height RMSE (cm)",
        "step recall",
        "step precision",
        "false obstacles (cells/drive)",
        "objects found",
        "object precision",
        "M readings/s",
        "latency (ms)",
    ]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in summary:
        cells = [
            r["label"],
            _pct(r["mixed_removed"]),
            _pct(r["impulse_removed"]),
            _pct(r["valid_lost"]),
            _pct(r["valid_lost_obstacle"]),
            _pct(r["valid_lost_ground"]),
            _scaled(r["f1"], 1, ".3f"),
            _scaled(r["height_rmse_m"], 100, ".2f"),
            _pct(r["step_recall"]),
            _pct(r["step_precision"]),
            f"{_pct(r['false_obstacle_fraction'])} ({_scaled(r['false_obstacles'], 1, '.1f')})",
            _pct(r["object_recall"]),
            _pct(r["object_precision"]),
            _scaled(r["readings_per_s"], 1e-6, ".4g"),
            ("≥ " if r.get("latency_capped") else "") + _scaled(r["latency_s"], 1000, ".0f"),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def markdown_cells(results: list[dict[str, Any]]) -> str:
    """Every cell as a Markdown table row."""
    head = [
        "drive",
        "scene",
        "artifacts",
        "v robot",
        "v target",
        "filter setting",
        "mixed removed",
        "impulse removed",
        "valid lost",
        "lost on obstacles",
        "height RMSE (cm)",
        "false obstacles",
    ]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in results:
        v_target = "—" if r["target_speed"] is None else format(r["target_speed"], "g")
        lead = [r["id"], r["scene"], r["artifacts"], format(r["robot_speed"], "g"), v_target]
        if "error" in r:
            lines.append("| " + " | ".join([*lead, r["label"], f"FAILED: {r['error']}"]) + " |")
            continue
        cells = [
            *lead,
            r["label"],
            _pct(r["mixed_removed"]),
            _pct(r["impulse_removed"]),
            _pct(r["valid_lost"]),
            _pct(r["valid_lost_obstacle"]),
            _scaled(r["height_rmse_m"], 100, ".2f"),
            _pct(r["false_obstacle_fraction"]),
        ]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


# -- pictures and the report ---------------------------------------------------------------------
def _figure(width: float, height: float) -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Any, path: Path) -> Path:
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", metadata={"Software": None})
    return path


def plot_sweeps(results: list[dict[str, Any]], folder: Path) -> list[Path]:
    """One figure per filter curve: removed-vs-lost along its parameter sweep, one curve per
    artifact class, averaged over the drives (faint: each artifact level on its own)."""
    from matplotlib import colormaps

    ok = [r for r in results if "error" not in r]
    colours = {a: colormaps["tab10"](i) for i, a in enumerate(ARTIFACTS)}
    levels = list(dict.fromkeys(r["artifacts"] for r in ok))
    paths = []

    def point(rows: list[dict[str, Any]], key: str) -> tuple[float, float]:
        return _mean([r["valid_lost"] for r in rows]), _mean([r[key] for r in rows])

    # dropouts have no range: every filter "removes" them, a flat line at 1 that says nothing
    plotted = [a for a in ARTIFACTS if a != "dropout"]
    for curve in dict.fromkeys(r["filter"] for r in ok):
        rows = [r for r in ok if r["filter"] == curve]
        settings = list(dict.fromkeys(r["label"] for r in rows))
        param = rows[0]["param"]
        fig = _figure(6.4, 4.8)
        ax = fig.add_subplot()
        for art in plotted:
            key = f"{art}_removed"
            if not any(_finite(r.get(key)) for r in rows):
                continue
            for level in levels if len(levels) > 1 else ():
                pts = [
                    point([r for r in rows if r["label"] == s and r["artifacts"] == level], key)
                    for s in settings
                ]
                ax.plot(*zip(*pts, strict=True), color=colours[art], alpha=0.3, lw=1, marker=".")
            pts = [point([r for r in rows if r["label"] == s], key) for s in settings]
            ax.plot(*zip(*pts, strict=True), color=colours[art], lw=2, marker="o", label=art)
            if param:
                for s, (x, y) in zip(settings, pts, strict=True):
                    if _finite(x) and _finite(y):
                        ax.annotate(
                            s.split("=", 1)[-1],
                            (x, y),
                            fontsize=7,
                            xytext=(3, 3),
                            textcoords="offset points",
                        )
        ax.set_xscale("symlog", linthresh=1e-3)
        ax.set_xlim(left=0)
        ax.set_ylim(-0.02, 1.02)
        ax.set_xlabel("valid readings lost (fraction, symlog)")
        ax.set_ylabel("artifact readings removed (fraction)")
        sweep = f"sweep of {param}" if param else "one setting"
        ax.set_title(
            f"{curve}: removed vs lost, {sweep}\n"
            "(bold: mean over drives; faint: per artifact level)",
            fontsize=10,
        )
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8, loc="lower right")
        slug = "".join(c if c.isalnum() or c in "-_" else "_" for c in curve)
        paths.append(_save(fig, folder / f"sweep_{slug}.png"))
    return paths


def plot_overview(summary: list[dict[str, Any]], path: Path) -> Path:
    """Every filter curve: mixed-pixel and impulse removal against the valid loss (means)."""
    from matplotlib import colormaps

    cmap = colormaps["tab10"]
    fig = _figure(11.0, 4.6)
    curves = list(dict.fromkeys(r["filter"] for r in summary))
    for k, art in enumerate(("mixed", "impulse")):
        ax = fig.add_subplot(1, 2, k + 1)
        for i, curve in enumerate(curves):
            rows = [r for r in summary if r["filter"] == curve]
            xs = [r["valid_lost"] for r in rows]
            ys = [r[f"{art}_removed"] for r in rows]
            ax.plot(xs, ys, marker="o", color=cmap(i % 10), label=curve, lw=1.5)
        ax.set_xscale("symlog", linthresh=1e-3)
        ax.set_xlim(left=0)
        ax.set_ylim(-0.02, 1.02)
        ax.set_xlabel("valid readings lost (symlog)")
        ax.set_ylabel(f"{art} readings removed")
        ax.set_title(f"{art}: every filter's sweep (mean over drives)", fontsize=10)
        ax.grid(alpha=0.3)
    fig.axes[0].legend(fontsize=7, loc="lower right")
    return _save(fig, path)


def write_report(
    out: Path,
    *,
    config: CompareConfig,
    summary_md: str,
    figures: list[Path],
    meta: dict[str, Any],
) -> Path:
    """A self-contained HTML page: the configuration, the summary table, every figure inline."""
    table = ["<table>"]
    for i, line in enumerate(summary_md.splitlines()):
        if i == 1:
            continue
        cells = [html.escape(c.strip()) for c in line.strip().strip("|").split("|")]
        tag = "th" if i == 0 else "td"
        table.append("<tr>" + "".join(f"<{tag}>{c}</{tag}>" for c in cells) + "</tr>")
    table.append("</table>")
    imgs = []
    for fig in figures:
        data = base64.b64encode(Path(fig).read_bytes()).decode()
        name = html.escape(Path(fig).name)
        imgs.append(
            f'<figure><img alt="{name}" src="data:image/png;base64,{data}">'
            f"<figcaption>{name}</figcaption></figure>"
        )
    cfg = html.escape(json.dumps(jsonable(dataclasses.asdict(config)), indent=1))
    doc = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>workbench compare</title>
<style>body{{font-family:sans-serif;margin:2em;max-width:1400px}}
table{{border-collapse:collapse;font-size:13px}}
td,th{{border:1px solid #ccc;padding:3px 6px;text-align:right}}
td:first-child,th:first-child{{text-align:left}}
figure{{display:inline-block;margin:1em}}img{{max-width:640px}}
pre{{background:#f6f6f6;padding:1em;font-size:12px}}</style>
</head><body>
<h1>Comparative filter study</h1>
<p>{html.escape(config.description)}</p>
<p>{meta["drives"]} simulated drives × {meta["settings"]} filter settings = {meta["cells"]} cells,
{meta["failed"]} failed; {meta["seconds"]:.0f} s on {meta["workers"]} workers
({html.escape(str(meta["scheduler"]))}). Scores are means over the drives; every cell is in
<a href="results.csv">results.csv</a> and <a href="cells.md">cells.md</a>, the timings in
<a href="timings.csv">timings.csv</a>.</p>
<h2>Summary</h2>
{"".join(table)}
<h2>Removed vs lost, per filter and artifact class</h2>
{"".join(imgs)}
<h2>Configuration</h2>
<pre>{cfg}</pre>
</body></html>
"""
    return write_text_atomic(out / "report.html", doc)


def _write_csv(path: Path, columns: tuple[str, ...], rows: list[dict[str, Any]]) -> Path:
    with atomic_path(path) as tmp, tmp.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=columns, extrasaction="ignore")
        writer.writeheader()
        for r in rows:
            writer.writerow({k: ("" if r.get(k) is None else r.get(k)) for k in columns})
    return path


# -- the study -----------------------------------------------------------------------------------
def run_compare(
    config: CompareConfig,
    out: str | Path,
    *,
    scheduler: str | None = None,
    workers: int = 2,
    config_path: str | Path | None = None,
    render: bool = True,
) -> dict[str, Any]:
    """The whole study: simulate the drives, evaluate every filter setting on each, write
    results.csv, results.json, summary.md, cells.md, figures/, report.html, manifest.json."""
    from workbench.grid import CellFailure, run_grid
    from workbench.manifest import Manifest

    out = Path(out)
    (out / "logs").mkdir(parents=True, exist_ok=True)
    (out / "figures").mkdir(exist_ok=True)
    started = time.perf_counter()
    acquisitions, evaluations = grid_cells(config)
    for cell in acquisitions:
        cell["log_dir"] = str(out / "logs")
    drives = run_grid(
        acquisitions, acquire_cell, scheduler=scheduler, workers=workers, progress=True
    )
    by_id = {d["id"]: d for d in drives}
    for cell in evaluations:
        cell["log"] = by_id[cell["id"]]["log"]
        cell["truth"] = by_id[cell["id"]]["truth"]
        cell["map_config"] = config.map_config
    raw = run_grid(
        evaluations,
        evaluate_cell,
        scheduler=scheduler,
        workers=workers,
        on_error="record",
        progress=True,
    )
    results = []
    for cell, res in zip(evaluations, raw, strict=True):
        if isinstance(res, CellFailure):
            results.append(
                {**{k: cell[k] for k in (*CELL_KEYS, *SETTING_KEYS)}, "error": res.error}
            )
        else:
            results.append(res)
    summary = summarise(results)
    seconds = time.perf_counter() - started
    manifest = Manifest(
        out,
        "workbench compare",
        inputs={
            "config": str(config_path) if config_path else None,
            "scenes": [str(_scene_path(s)) for s in config.scenes],
        },
        config=jsonable(dataclasses.asdict(config)),
        seeds={a["id"]: a["seed"] for a in acquisitions},
    )
    _write_csv(out / "results.csv", CSV_COLUMNS, results)
    manifest.add_output(out / "results.csv", "table")
    timings = [
        *(
            {"id": d["id"], "label": "(simulation)", "filter_seconds": d["sim_seconds"]}
            for d in drives
        ),
        *results,
    ]
    _write_csv(out / "timings.csv", TIMING_COLUMNS, timings)
    manifest.add_output(out / "timings.csv", "table")
    # results.json holds what a re-run reproduces: no timings, no paths of this run
    document = {
        "drives": [
            {k: v for k, v in d.items() if k not in ("sim_seconds", "log", "truth")} for d in drives
        ],
        "cells": [{k: v for k, v in r.items() if k not in TIMING_KEYS} for r in results],
        "summary": [{k: v for k, v in r.items() if k != "readings_per_s"} for r in summary],
    }
    manifest.add_output(
        write_text_atomic(out / "results.json", json.dumps(jsonable(document), indent=1) + "\n"),
        "table",
    )
    summary_md = markdown_summary(summary)
    manifest.add_output(
        write_text_atomic(out / "summary.md", f"# Comparative filter study\n\n{summary_md}\n"),
        "table",
    )
    manifest.add_output(
        write_text_atomic(out / "cells.md", markdown_cells(results) + "\n"), "table"
    )
    figures: list[Path] = []
    if render and summary:
        figures.append(plot_overview(summary, out / "figures" / "overview.png"))
        figures.extend(plot_sweeps(results, out / "figures"))
    meta = {
        "drives": len(acquisitions),
        "settings": len(evaluations) // max(len(acquisitions), 1),
        "cells": len(evaluations),
        "failed": sum("error" in r for r in results),
        "seconds": seconds,
        "workers": workers,
        "scheduler": scheduler or "processes",
    }
    report = write_report(out, config=config, summary_md=summary_md, figures=figures, meta=meta)
    for fig in figures:
        manifest.add_output(fig, "figure")
    manifest.add_output(report, "report")
    for d in drives:
        manifest.add_output(Path(d["log"]), "range log")
    manifest.results.update(meta)
    manifest.write()
    return {
        "results": results,
        "summary": summary,
        "summary_md": summary_md,
        "report": report,
        "figures": figures,
        **meta,
    }
