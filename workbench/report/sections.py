"""The run's sections: the run directory and each step folder with its own manifest, loaded
once (its cloud with the filter's `keep`, its filtered log, its map) for every part of the page."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np


def _note(text: str) -> None:
    from workbench.io.progress import note

    note(text)


@dataclass
class _Figure:
    caption: str
    path: Path
    key: bool  # shown among the key figures at the top


@dataclass
class _Section:
    dir: Path
    title: str
    anchor: str
    run: Any
    manifest: dict[str, Any]
    cloud: dict[str, np.ndarray] | None = None
    filtered_path: Path | None = None
    filtered: Any = None
    layers: Any = None
    figures: list[_Figure] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)

    @property
    def command(self) -> str:
        return str(self.manifest.get("command", "?"))


def _section_dirs(run_dir: Path) -> list[Path]:
    """The run directory itself and every sub-folder with its own manifest (a demo's steps)."""
    dirs = [run_dir]
    dirs += sorted(p for p in run_dir.iterdir() if p.is_dir() and (p / "manifest.json").exists())
    return dirs


def _load_section(sec_dir: Path, run_dir: Path, k: int, default_mount: Any = None) -> _Section:
    from workbench.io.runs import find_run

    run = find_run(sec_dir)
    sec = _Section(
        dir=sec_dir,
        title="run" if sec_dir == run_dir else sec_dir.name,
        anchor=f"s{k}",
        run=run,
        manifest=run.manifest,
    )
    sec.filtered_path, sec.filtered = _filtered_log(sec_dir)
    cloud = run.load_cloud(default_mount=default_mount)
    sec.cloud = _with_keep(cloud, sec.filtered) if cloud is not None else None
    sec.layers = run.load_map()
    return sec


def _filtered_log(run_dir: Path) -> tuple[Path | None, Any]:
    from workbench.rangelog import load_range_log

    for p in sorted(run_dir.glob("filtered*.npz")):
        try:
            block = load_range_log(p)
        except ValueError:
            continue
        if block.keep is not None:
            return p, block
    return None, None


def _with_keep(cloud: dict[str, np.ndarray], filtered: Any) -> dict[str, np.ndarray]:
    """The cloud with the filter's `keep` of its reading (scan, beam), when they line up."""
    if filtered is None or "scan" not in cloud or "beam" not in cloud:
        return cloud
    s, b = np.asarray(cloud["scan"]), np.asarray(cloud["beam"])
    grid = filtered.keep
    if s.size and (s < grid.shape[0]).all() and (b < grid.shape[1]).all():
        return dict(cloud, keep=grid[s, b].astype(np.uint8))
    return cloud
