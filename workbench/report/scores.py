"""Scores: calls into the one reading scorer and the one map scorer (`workbench.metrics`),
with the ground truth a simulated run wrote on disk in the shape the map scorer reads."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from workbench.report.sections import _Section


def _filter_scores(sec: _Section) -> dict[str, Any] | None:
    """The filter's decision against the labels (readings with a range are scored)."""
    from workbench.metrics import reading_metrics

    block = sec.filtered
    if block is None or block.labels is None:
        return None
    return reading_metrics(block.labels, block.keep, valid_mask=np.isfinite(block.ranges))


class _DiskTruth:
    """The ground truth a simulated run wrote (`ground_truth.npz`) in the shape the map scorer
    reads a scene's truth: the true grid looked up at the map's cell centres, the objects."""

    def __init__(self, path: Path) -> None:
        with np.load(path, allow_pickle=False) as npz:
            self.heights = np.asarray(npz["heights"], np.float64)
            self.obstacle = np.asarray(npz["obstacle"])
            self.object_ids = np.asarray(npz["object_ids"])
            self.origin = np.asarray(npz["origin"], np.float64)
            self.cell = float(npz["cell"])
            self.objects = json.loads(str(npz["objects"])) if "objects" in npz.files else []
            # the cells a pedestrian covered (older runs: none recorded)
            self.moving = np.asarray(npz["moving"], bool) if "moving" in npz.files else None
        self.path = path

    def ground_truth(self, origin: Any, cell: float, shape: tuple[int, int]) -> Any:
        from types import SimpleNamespace

        idx = []
        for axis in (0, 1):
            centres = origin[axis] + (np.arange(shape[axis]) + 0.5) * cell
            i = np.floor((centres - self.origin[axis]) / self.cell).astype(np.int64)
            idx.append(i)
        ok_x = (idx[0] >= 0) & (idx[0] < self.heights.shape[0])
        ok_y = (idx[1] >= 0) & (idx[1] < self.heights.shape[1])
        ix, iy = (
            np.clip(idx[0], 0, self.heights.shape[0] - 1),
            np.clip(idx[1], 0, self.heights.shape[1] - 1),
        )
        inside = ok_x[:, None] & ok_y[None, :]
        pick = np.ix_(ix, iy)
        moving = None
        if self.moving is not None:
            moving = inside & self.moving[pick]
        return SimpleNamespace(
            moving=moving,
            heights=np.where(inside, self.heights[pick], np.nan),
            obstacle=np.where(inside, self.obstacle[pick], 0).astype(self.obstacle.dtype),
            object_ids=np.where(inside, self.object_ids[pick], 0).astype(self.object_ids.dtype),
        )

    def objects_truth(self) -> list[dict[str, Any]]:
        return list(self.objects)


def _truth_for(sec: _Section, by_dir: dict[Path, _Section]) -> Path | None:
    """The ground truth of a map's input: its own run's, or that of the run it was made from
    (found where it is now: in the staging directory of a demo being written)."""
    from workbench.io.rundirs import staged_path

    if sec.run.ground_truth is not None:
        return sec.run.ground_truth
    source = str(sec.manifest.get("inputs", {}).get("source", ""))
    if "://" in source:
        source = source.split("://", 1)[1]
    if source:
        candidate = staged_path(Path(source).parent / "ground_truth.npz")
        if candidate.exists():
            return candidate
    return None


def _route(sec: _Section) -> np.ndarray | None:
    """(k, 2) world x, y of the robot during the run the map was made from (None: no poses)."""
    for block in (sec.filtered, sec.run.load_block(), _source_block(sec)):
        if block is not None and block.pose is not None and block.n_scans:
            return np.asarray(block.pose[:, :2], np.float64)
    return None


def _source_block(sec: _Section) -> Any:
    """The range log a map run was made from (`inputs.source` of its manifest; found where it is
    now, in the staging directory of a demo being written), or None."""
    from workbench.io.rundirs import staged_path
    from workbench.rangelog import load_range_log

    source = str(sec.manifest.get("inputs", {}).get("source", ""))
    if "://" in source:
        source = source.split("://", 1)[1]
    if not source.endswith(".npz"):
        return None
    path = staged_path(Path(source))
    return load_range_log(path) if path.exists() else None


def _map_scores(sec: _Section, truth: Path) -> dict[str, Any]:
    """The map against the truth on disk, scored by the one map scorer, and the planner check
    on the map as the Nav2 export writes it (read back as map_server reads it)."""
    from workbench.io.nav2 import exported_occupancy
    from workbench.metrics import map_metrics, map_truth, planner_metrics

    threshold = float(sec.layers.meta.get("config", {}).get("terrain", {}).get("threshold", 0.04))
    disk = _DiskTruth(truth)
    truth_grid = map_truth(disk, sec.layers)
    moving = disk.ground_truth(sec.layers.origin, sec.layers.cell, sec.layers.shape).moving
    if moving is not None:  # the pedestrians' trail is no free ground to score
        truth_grid = replace(truth_grid, moving=moving)
    scores = map_metrics(sec.layers, truth_grid, threshold=threshold)
    route = _route(sec)
    if route is not None and "memory" in sec.layers.layers:
        occupancy, doc = exported_occupancy(sec.layers)
        scores["planner"] = planner_metrics(
            occupancy,
            truth_grid,
            origin=doc["origin"][:2],
            resolution=doc["resolution"],
            start=route,
            threshold=threshold,
        )
    return scores
