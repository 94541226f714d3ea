"""Matplotlib figures: maps with legends, the paper's Fig. 4/5 range-over-time plots before and
after filtering (§4), σ(ρ) of eq. (10), and metric bars for filter comparisons.

Every function writes one PNG (Agg backend, no pyplot state, no timestamps in the file) and
returns its path; the same inputs give the same bytes.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from workbench.atomic import atomic_path
from workbench.viz.colours import LABEL_COLOURS, UNKNOWN_GREY

__all__ = [
    "LABEL_COLOURS",
    "plot_height_map",
    "plot_metric_bars",
    "plot_obstacle_map",
    "plot_range_time",
    "plot_sigma",
    "save_figure",
]


def _figure(width_in: float, height_in: float) -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width_in, height_in), dpi=110, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Any, path: str | Path) -> Path:
    """Write `fig` as PNG atomically, without the Software/date metadata (deterministic bytes)."""
    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, format="png", metadata={"Software": None})
    return path


def _map_figure(layers: Any) -> tuple[Any, Any]:
    n_x, n_y = layers.shape
    aspect = n_y / max(n_x, 1)
    width = 7.5
    height = float(np.clip(width * aspect * 0.85 + 0.8, 3.0, 9.0))
    fig = _figure(width, height)
    ax = fig.add_subplot()
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_aspect("equal")
    return fig, ax


def _draw_footprints(ax: Any, layers: Any, *, colour: str, lw: float = 1.2) -> int:
    """Outline every obstacle's cells exactly (the GeoJSON footprints); returns how many."""
    from matplotlib.patches import Polygon

    from workbench.io.obstacles import cell_footprint, obstacle_label_grid

    if "memory" not in layers.layers:
        return 0
    grid = obstacle_label_grid(layers)
    count = 0
    for ob_id in np.unique(grid[grid > 0]):
        m, n = np.nonzero(grid == ob_id)
        for polygon in cell_footprint(np.column_stack([m, n]), layers.origin, layers.cell):
            for ring in polygon:
                ax.add_patch(Polygon(ring, closed=True, fill=False, edgecolor=colour, lw=lw))
        count += 1
    return count


def plot_height_map(
    layers: Any, path: str | Path, *, layer: str | None = None, title: str | None = None
) -> Path:
    """Top view of a height layer, north up, metres on the axes, a colour bar in metres;
    unknown cells grey; obstacle cells (memory ≥ 1) outlined in red."""
    from matplotlib import colormaps
    from matplotlib.lines import Line2D

    from workbench.io.rasters import north_up

    name = layer or ("height_smoothed" if "height_smoothed" in layers.layers else "height")
    h = np.asarray(layers.layers[name], np.float64)
    fig, ax = _map_figure(layers)
    x_min, x_max, y_min, y_max = layers.extent()
    cmap = colormaps["viridis"].with_extremes(bad=UNKNOWN_GREY)
    img = np.ma.masked_invalid(north_up(h))
    im = ax.imshow(img, extent=(x_min, x_max, y_min, y_max), cmap=cmap, interpolation="nearest")
    fig.colorbar(im, ax=ax, label=f"{name} (m)", shrink=0.85)
    handles = [Line2D([], [], color=UNKNOWN_GREY, lw=6, label="unknown")]
    if _draw_footprints(ax, layers, colour="red"):
        handles.append(Line2D([], [], color="red", lw=1.5, label="obstacle (memory ≥ 1)"))
    ax.legend(handles=handles, loc="upper right", fontsize=8, framealpha=0.85)
    ax.set_title(title or f"Height map: {name}, {layers.cell * 100:g} cm cells")
    return save_figure(fig, path)


def plot_obstacle_map(layers: Any, path: str | Path, *, title: str | None = None) -> Path:
    """The obstacle memory (eq. 13) north up: unknown grey, free pale, counts 1–9 yellow → red,
    each segmented obstacle labelled with its id."""
    from matplotlib.colors import BoundaryNorm, ListedColormap

    from workbench.io.obstacles import obstacle_records
    from workbench.io.rasters import north_up

    if "memory" not in layers.layers:
        msg = "plot_obstacle_map: the map has no 'memory' layer"
        raise ValueError(msg)
    from matplotlib import colormaps

    memory = np.asarray(layers.layers["memory"], np.int64)
    cap = max(9, int(memory.max()))
    ramp = colormaps["YlOrRd"](np.linspace(0.25, 1.0, cap))
    colours = [UNKNOWN_GREY, "#f3f6ee", *[tuple(c) for c in ramp]]
    cmap = ListedColormap(colours)
    norm = BoundaryNorm(np.arange(-1.5, cap + 1.0), cmap.N)
    fig, ax = _map_figure(layers)
    x_min, x_max, y_min, y_max = layers.extent()
    im = ax.imshow(
        north_up(memory),
        extent=(x_min, x_max, y_min, y_max),
        cmap=cmap,
        norm=norm,
        interpolation="nearest",
    )
    bar = fig.colorbar(im, ax=ax, ticks=np.arange(-1, cap + 1), shrink=0.85)
    bar.ax.set_yticklabels(["unknown", "free", *[str(k) for k in range(1, cap + 1)]])
    bar.set_label("obstacle memory (eq. 13)")
    records = obstacle_records(layers)
    for rec in records:
        if "bbox" in rec:
            bx0, _by0, bx1, by1 = rec["bbox"]
            ax.annotate(
                str(rec["id"]),
                ((bx0 + bx1) / 2, by1),
                xytext=(0, 3),
                textcoords="offset points",
                ha="center",
                va="bottom",
                fontsize=7,
                color="#400000",
            )
    ax.set_title(title or f"Obstacle map: {len(records)} obstacles, {layers.cell * 100:g} cm cells")
    return save_figure(fig, path)


def plot_range_time(
    block: Any,
    path: str | Path,
    *,
    beams: Sequence[int] | None = None,
    keep: np.ndarray | None = None,
    title: str | None = None,
) -> Path:
    """The paper's Fig. 4/5: range over time in chosen beam directions, before and after filtering.

    Parameters
    ----------
    block : ScanBlock — `ranges (n_scans, n_beams)` m (NaN no echo), `labels` colour the readings
        when present.
    beams : beam indices to show (default: the 2° beam of the paper's Fig. 4 and two neighbours).
    keep : (n_scans, n_beams) bool — the filter decision; default `block.keep`. Without one only
        the "before" panel is drawn.
    """
    from matplotlib.lines import Line2D

    keep = block.keep if keep is None else np.asarray(keep, bool)
    if beams is None:
        j = int(np.argmin(np.abs(block.angles - np.deg2rad(2.0))))
        beams = sorted({max(j - 1, 0), j, min(j + 1, block.n_beams - 1)})
    beams = [int(b) for b in beams]
    for b in beams:
        if not 0 <= b < block.n_beams:
            msg = f"plot_range_time: beam {b} out of range 0 … {block.n_beams - 1}"
            raise ValueError(msg)
    t = block.t - block.t[0]
    panels = 2 if keep is not None else 1
    fig = _figure(8.0, 2.4 * len(beams) + 0.6)
    axes = fig.subplots(len(beams), panels, squeeze=False, sharex=True, sharey="row")
    for row, b in enumerate(beams):
        r = block.ranges[:, b]
        lab = block.labels[:, b] if block.labels is not None else np.zeros(block.n_scans, np.uint8)
        ax = axes[row, 0]
        ax.plot(t, r, color="#bbbbbb", lw=0.6, zorder=1)
        for code, colour in LABEL_COLOURS.items():
            sel = lab == code
            if sel.any():
                ax.scatter(t[sel], r[sel], s=6, color=colour, zorder=2, linewidths=0)
        ax.set_ylabel(f"beam {b}\n λ = {np.rad2deg(block.angles[b]):+.1f}°\nrange (m)")
        if row == 0:
            ax.set_title("before filtering")
        if keep is not None:
            k = keep[:, b]
            ax2 = axes[row, 1]
            kept = np.where(k, r, np.nan)
            ax2.plot(t, kept, color="#2b6cb0", lw=0.8)
            ax2.scatter(t[k], r[k], s=5, color="#2b6cb0", linewidths=0)
            removed = ~k & np.isfinite(r)
            ax2.scatter(t[removed], r[removed], s=9, marker="x", color="#d62728", linewidths=0.7)
            ax2.text(
                0.99,
                0.97,
                f"removed {int(removed.sum())} of {int(np.isfinite(r).sum())}",
                transform=ax2.transAxes,
                ha="right",
                va="top",
                fontsize=8,
            )
            if row == 0:
                ax2.set_title("after filtering")
    for ax in axes[-1]:
        ax.set_xlabel("time (s)")
    from workbench.scan import LABEL_NAMES

    handles = [
        Line2D([], [], ls="", marker="o", ms=4, color=c, label=LABEL_NAMES[k])
        for k, c in LABEL_COLOURS.items()
        if block.labels is not None and (block.labels[:, beams] == k).any()
    ]
    if keep is not None:
        handles += [
            Line2D([], [], color="#2b6cb0", marker="o", ms=3, label="kept"),
            Line2D([], [], ls="", marker="x", color="#d62728", label="removed"),
        ]
    if handles:
        fig.legend(
            handles=handles, loc="outside lower center", ncol=min(len(handles), 7), fontsize=8
        )
    fig.suptitle(title or "Range over time per beam (paper Fig. 4/5)")
    return save_figure(fig, path)


def plot_sigma(
    bands: Sequence[tuple[float, float, float]] | np.ndarray,
    path: str | Path,
    *,
    samples: tuple[np.ndarray, np.ndarray] | None = None,
    title: str | None = None,
) -> Path:
    """σ(ρ) of eq. (10): the range-band table as steps, optionally over measured (range, σ) samples.

    bands : (k, 3) — rows (range_lo m, range_hi m, sigma m).
    samples : (ranges (n,) m, sigmas (n,) m) — per-beam measurements from a static recording.
    """
    table = np.asarray(bands, np.float64).reshape(-1, 3)
    fig = _figure(6.5, 3.6)
    ax = fig.add_subplot()
    if samples is not None:
        ax.scatter(samples[0], np.asarray(samples[1]) * 100, s=4, color="#999999", label="measured")
    for k, (lo, hi, s) in enumerate(table):
        ax.hlines(s * 100, lo, hi, color="#2b6cb0", lw=2, label="σ(ρ) table" if k == 0 else None)
    ax.set_xlabel("range ρ (m)")
    ax.set_ylabel("σ (cm)")
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title(title or "Range noise σ(ρ) per band (eq. 10)")
    return save_figure(fig, path)


def plot_metric_bars(
    metrics: Mapping[str, Mapping[str, float]],
    path: str | Path,
    *,
    names: Sequence[str] | None = None,
    title: str | None = None,
) -> Path:
    """Grouped bars: one group per metric, one bar per method (e.g. filter → precision, recall).

    metrics : {method: {metric: value}}; metrics missing for a method are left out.
    """
    methods = list(metrics)
    names = list(names) if names else sorted({m for row in metrics.values() for m in row})
    if not methods or not names:
        msg = "plot_metric_bars: nothing to plot (no methods or no metrics)"
        raise ValueError(msg)
    from matplotlib import colormaps

    fig = _figure(max(6.0, 1.1 * len(names) * max(1, len(methods)) ** 0.5 + 2), 3.8)
    ax = fig.add_subplot()
    width = 0.8 / len(methods)
    colours = colormaps["tab10"](np.arange(len(methods)) % 10)
    x = np.arange(len(names))
    for k, method in enumerate(methods):
        values = [float(metrics[method].get(n, np.nan)) for n in names]
        bars = ax.bar(
            x + (k - (len(methods) - 1) / 2) * width, values, width, label=method, color=colours[k]
        )
        ax.bar_label(bars, fmt="%.2f", fontsize=6, padding=1)
    ax.set_xticks(x, names)
    ax.grid(axis="y", alpha=0.3)
    ax.legend(fontsize=8, ncol=min(len(methods), 4))
    ax.set_title(title or "Metrics")
    return save_figure(fig, path)
