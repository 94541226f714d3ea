"""The figures of a section: drawn into a scratch folder (or the renders `workbench render`
already wrote into the run, hash checked), embedded as PNG data URIs."""

from __future__ import annotations

import base64
import logging
import time
import warnings
from pathlib import Path
from typing import Any

import numpy as np

from workbench.report.formatting import _esc
from workbench.report.sections import _Figure, _note, _Section

log = logging.getLogger("workbench.report")  # one logger for the package, as before the split


def _data_uri(path: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def _figure_html(f: _Figure, section: str | None = None) -> str:
    caption = (f"<b>{_esc(section)}</b>: " if section else "") + _esc(f.caption)
    return (
        f'<figure><img src="{_data_uri(f.path)}" alt="{_esc(f.caption)}">'
        f"<figcaption>{caption}</figcaption></figure>"
    )


class _Figures:
    """Makes figures into a scratch folder and keeps them for embedding."""

    def __init__(self, scratch: Path, section: str, renders: dict[tuple[str, str], Path]) -> None:
        self.scratch = scratch
        self.section = section
        self.renders = renders  # (colour, view) -> a render `workbench render` wrote
        self.items: list[_Figure] = []
        self.failures: list[str] = []

    def add(self, caption: str, make: Any, name: str, *, key: bool = False) -> None:
        path = self.scratch / f"{len(self.items):02d}-{name}.png"
        start = time.monotonic()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                make(path)
        except Exception as err:  # a figure that cannot be drawn must not lose the report
            log.warning("report: figure %r failed: %s", caption, err)
            self.failures.append(f"{caption}: {err}")
            return
        _note(f"report: {self.section}: {name} ({time.monotonic() - start:.1f} s)")
        self.items.append(_Figure(caption, path, key))

    def add_render(
        self, caption: str, make: Any, name: str, colour: str, view: str, *, key: bool = False
    ) -> None:
        """A render: the one `workbench render` wrote with this colour and view, else drawn."""
        done = self.renders.get((colour, view))
        if done is not None:
            self.items.append(_Figure(f"{caption} ({done.name})", done, key))
            return
        self.add(caption, make, name, key=key)


def _recorded_renders(run_dir: Path, manifest: dict[str, Any]) -> dict[tuple[str, str], Path]:
    """Renders recorded in the manifest whose file is still the one recorded (sha256)."""
    from workbench.io.manifest import file_sha256

    found: dict[tuple[str, str], Path] = {}
    for rel, info in sorted(manifest.get("outputs", {}).items()):
        if info.get("kind") != "render":
            continue
        path = run_dir / rel
        if not path.exists() or file_sha256(path) != info.get("sha256"):
            continue
        found[(str(info.get("color") or "height"), str(info.get("view") or ""))] = path
    return found


def _section_figures(sec: _Section, figs: _Figures, size: tuple[int, int]) -> None:
    from workbench.viz.plots import plot_height_map, plot_obstacle_map, plot_range_time
    from workbench.viz.renders import render_cloud, render_map

    run = sec.run
    cloud = sec.cloud
    filtered_path, filtered = sec.filtered_path, sec.filtered
    labels = np.asarray(cloud.get("label", np.full(1, 255))) if cloud is not None else None
    if cloud is not None:
        has_keep = "keep" in cloud and (np.asarray(cloud["keep"]) == 0).any()
        if not has_keep:  # else the filter decision below shows the cloud
            figs.add_render(
                "Cloud coloured by height (iso view)",
                lambda p: render_cloud(cloud, p, color="height", view="iso", size=size),
                "cloud-height",
                "height",
                "",
                key=sec.layers is None,
            )
        if has_keep:
            figs.add_render(
                "Filter decision: kept and removed readings"
                + (
                    " by their true class (removed points drawn larger)"
                    if (labels != 255).any()
                    else ""
                ),
                lambda p: render_cloud(cloud, p, color="keep", view="iso", size=size),
                "cloud-keep",
                "keep",
                "",
                key=True,
            )
        elif (labels != 255).any():
            figs.add_render(
                "Ground-truth labels of the readings (artifacts drawn larger)",
                lambda p: render_cloud(cloud, p, color="label", view="iso", size=size),
                "cloud-label",
                "label",
                "",
            )
        if "class" in cloud:
            figs.add_render(
                "Points by obstacle-map class (eq. 13 memory of their cell)",
                lambda p: render_cloud(cloud, p, color="class", view="top", size=size),
                "cloud-class",
                "class",
                "top",
            )
    block = filtered if filtered is not None else run.load_block()
    if block is not None:
        caption = "Range over time in chosen beams (paper Fig. 4/5 style)"
        if filtered is not None:
            caption += f", before and after the filter of {filtered_path.name}"
        figs.add(
            caption, lambda p: plot_range_time(block, p), "range-time", key=filtered is not None
        )
    layers = sec.layers
    if layers is not None:
        has_memory = "memory" in layers.layers
        if has_memory:
            figs.add(
                "Obstacle memory (eq. 13) with obstacle ids",
                lambda p: plot_obstacle_map(layers, p),
                "obstacle-map",
                key=True,
            )
        figs.add(
            "Height map with obstacle outlines (north up)",
            lambda p: plot_height_map(layers, p),
            "height-map",
            key=not has_memory,
        )
        top = (
            "Height map, top view (obstacles red)",
            lambda p: render_map(layers, p, view="top", size=size),
            "map-top",
        )
        if cloud is None:  # a run's own "height" render is its cloud's when it has one
            figs.add_render(*top, "height", "")
        else:
            figs.add(*top)
        figs.add(
            "Height map as a terrain surface",
            lambda p: render_map(layers, p, view="iso", size=size),
            "map-iso",
        )
