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
from workbench.errors import InputError
from workbench.viz.colours import LABEL_COLOURS, UNKNOWN_GREY

__all__ = [
    "LABEL_COLOURS",
    "obstacle_map_figure",
    "place_labels",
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
    height = float(np.clip(width * aspect * 0.75 + 1.5, 3.4, 9.5))
    fig = _figure(width, height)
    ax = fig.add_subplot()
    ax.set_xlabel("x (m), east")
    ax.set_ylabel("y (m), north")
    ax.set_aspect("equal")
    return fig, ax


def _scale_bar_and_north(ax: Any, layers: Any) -> None:
    """A scale bar (a 1-2-5 length near a fifth of the map's width) above the map's top-left
    corner and a north arrow above its top-right corner: outside the data, exact in metres
    (the bar is drawn in data units)."""
    from matplotlib.patches import Rectangle
    from matplotlib.transforms import blended_transform_factory

    x_min, x_max, _, _ = layers.extent()
    most = (x_max - x_min) / 4
    k = np.floor(np.log10(most))
    length = max(m * 10.0**k for m in (1.0, 2.0, 5.0) if m * 10.0**k <= most)
    trans = blended_transform_factory(ax.transData, ax.transAxes)
    for k in range(2):  # two halves, black and white: the cartographic bar
        ax.add_patch(
            Rectangle(
                (x_min + k * length / 2, 1.025),
                length / 2,
                0.018,
                transform=trans,
                facecolor="black" if k == 0 else "white",
                edgecolor="black",
                lw=0.8,
                clip_on=False,
            )
        )
    for x, text in ((x_min, "0"), (x_min + length, f"{length:g} m")):
        ax.text(x, 1.05, text, transform=trans, ha="center", va="bottom", fontsize=7)
    # north arrow: the map is north (+y) up
    from matplotlib.transforms import offset_copy

    fig = ax.figure
    ax.text(
        0.985,
        1.012,
        "N",
        transform=ax.transAxes,
        ha="center",
        va="bottom",
        fontsize=8,
        fontweight="bold",
    )
    ax.annotate(
        "",
        xy=(0.985, 1.012),
        xycoords=offset_copy(ax.transAxes, fig=fig, y=27, units="points"),
        xytext=(0.985, 1.012),
        textcoords=offset_copy(ax.transAxes, fig=fig, y=11, units="points"),
        arrowprops={"arrowstyle": "-|>", "color": "black", "lw": 1.2},
        annotation_clip=False,
    )


def _draw_footprints(
    ax: Any, layers: Any, *, colour: str, lw: float = 1.2, ids: set[int] | None = None
) -> int:
    """Outline every obstacle's cells exactly (the GeoJSON footprints), or those in `ids`;
    returns how many."""
    from matplotlib.patches import Polygon

    from workbench.io.obstacles import cell_footprint, obstacle_label_grid

    if "memory" not in layers.layers:
        return 0
    grid = obstacle_label_grid(layers)
    count = 0
    for ob_id in np.unique(grid[grid > 0]):
        if ids is not None and int(ob_id) not in ids:
            continue
        m, n = np.nonzero(grid == ob_id)
        for polygon in cell_footprint(np.column_stack([m, n]), layers.origin, layers.cell):
            for ring in polygon:
                ax.add_patch(Polygon(ring, closed=True, fill=False, edgecolor=colour, lw=lw))
        count += 1
    return count


def plot_height_map(
    layers: Any, path: str | Path, *, layer: str | None = None, title: str | None = None
) -> Path:
    """Top view of a height layer, north up, metres on the axes, the height above the ground on
    the asinh ramp of `workbench.viz.colours.HeightScale` (1st–99th percentiles of the cells:
    3–40 cm boxes stay distinct beside 1 m walls); unknown cells grey; obstacle cells (memory
    ≥ 1) outlined in red; legend, scale bar and north arrow outside the map."""
    from matplotlib import colormaps
    from matplotlib.lines import Line2D

    from workbench.io.rasters import north_up
    from workbench.viz.colours import MAP_PERCENTILES, fmt_m, height_scale

    name = layer or ("height_smoothed" if "height_smoothed" in layers.layers else "height")
    h = np.asarray(layers.layers[name], np.float64)
    scale = height_scale(h, MAP_PERCENTILES)
    fig, ax = _map_figure(layers)
    x_min, x_max, y_min, y_max = layers.extent()
    cmap = colormaps[scale.cmap].with_extremes(bad=UNKNOWN_GREY)
    img = np.ma.masked_invalid(north_up(h) - scale.ground)
    im = ax.imshow(
        img,
        extent=(x_min, x_max, y_min, y_max),
        cmap=cmap,
        norm=scale.norm(),
        interpolation="nearest",
    )
    bar = fig.colorbar(im, ax=ax, shrink=0.85)
    gap = 0.06
    ticks = scale.ticks(min_gap=gap)
    bar.set_ticks([v for v, _ in ticks], labels=[fmt_m(v) for v, _ in ticks])
    bar.set_label(f"height above ground (m)\nground z = {fmt_m(scale.ground)} m, asinh scale")

    handles = [Line2D([], [], color=UNKNOWN_GREY, lw=6, label="unknown")]
    if _draw_footprints(ax, layers, colour="red"):
        handles.append(Line2D([], [], color="red", lw=1.5, label="obstacle (memory ≥ 1)"))
    fig.legend(handles=handles, loc="outside lower center", ncol=len(handles), fontsize=8)
    _scale_bar_and_north(ax, layers)
    ax.set_title(title or f"Height map: {name}, {layers.cell * 100:g} cm cells", pad=30)
    return save_figure(fig, path)


#: obstacles with a footprint at least this large (m²) get their id written on the map
LABEL_MIN_AREA_M2 = 0.01


def _boxes_overlap(a: Any, b: Any) -> bool:
    return a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1


def place_labels(
    ax: Any, items: Sequence[tuple[str, tuple[float, float, float, float]]], *, fontsize: float = 7
) -> list[Any]:
    """Write each (text, world bbox x0, y0, x1, y1) next to its box where it overlaps no label
    placed before it and none of the boxes, and stays inside the axes (above, below, right, left, then the corners,
    then twice as far with a leader line); a label with no free place is left out.

    Returns the text artists placed, in `items` order (those left out are not returned)."""
    fig = ax.figure
    fig.canvas.draw()  # positions need the final layout
    renderer = fig.canvas.get_renderer()
    frame = ax.get_window_extent(renderer)
    from matplotlib.transforms import Bbox

    placed: list[Any] = []
    boxes: list[Any] = []
    # the labelled objects themselves: a label covers none of them
    things = [Bbox(ax.transData.transform([(b[0], b[1]), (b[2], b[3])])) for _, b in items]
    for text, (bx0, by0, bx1, by1) in items:
        cx, cy = (bx0 + bx1) / 2, (by0 + by1) / 2
        spots = [
            ((cx, by1), (0, 3), "center", "bottom"),
            ((cx, by0), (0, -3), "center", "top"),
            ((bx1, cy), (3, 0), "left", "center"),
            ((bx0, cy), (-3, 0), "right", "center"),
            ((bx1, by1), (3, 3), "left", "bottom"),
            ((bx0, by1), (-3, 3), "right", "bottom"),
            ((bx1, by0), (3, -3), "left", "top"),
            ((bx0, by0), (-3, -3), "right", "top"),
        ]
        spots += [(xy, (4 * dx, 4 * dy), ha, va) for xy, (dx, dy), ha, va in spots]
        for k, (xy, offset, ha, va) in enumerate(spots):
            far = k >= 8
            artist = ax.annotate(
                text,
                xy,
                xytext=offset,
                textcoords="offset points",
                ha=ha,
                va=va,
                fontsize=fontsize,
                color="#300000",
                bbox={"boxstyle": "round,pad=0.15", "fc": "white", "ec": "none", "alpha": 0.8},
                arrowprops={"arrowstyle": "-", "lw": 0.6, "color": "#300000"} if far else None,
                gid="obstacle-label",
            )
            box = artist.get_window_extent(renderer)
            inside = (
                box.x0 >= frame.x0
                and box.x1 <= frame.x1
                and box.y0 >= frame.y0
                and box.y1 <= frame.y1
            )
            if (
                inside
                and not any(_boxes_overlap(box, b) for b in boxes)
                and not any(_boxes_overlap(box, b) for b in things)
            ):
                placed.append(artist)
                boxes.append(box)
                break
            artist.remove()
    return placed


def obstacle_map_figure(layers: Any, *, title: str | None = None) -> Any:
    """The figure of `plot_obstacle_map` (for tests and notebooks): memory colours, objects
    outlined and, above `LABEL_MIN_AREA_M2`, labelled with their ids without overlaps; boundary
    pieces (walls, the edge of the map) outlined apart and not labelled."""
    from matplotlib import colormaps
    from matplotlib.colors import BoundaryNorm, ListedColormap
    from matplotlib.lines import Line2D

    from workbench.io.obstacles import obstacle_records
    from workbench.io.rasters import north_up

    if "memory" not in layers.layers:
        msg = "plot_obstacle_map: the map has no 'memory' layer"
        raise InputError(msg)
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
    objects = [r for r in records if r.get("kind", "object") == "object"]
    boundary = [r for r in records if r.get("kind") == "boundary"]
    _draw_footprints(ax, layers, colour="#202020", lw=0.7, ids={int(r["id"]) for r in objects})
    _draw_footprints(ax, layers, colour="#2b6cb0", lw=0.9, ids={int(r["id"]) for r in boundary})
    big = [r for r in objects if "bbox" in r and r.get("area_m2", 0.0) >= LABEL_MIN_AREA_M2]
    big.sort(key=lambda r: -r.get("area_m2", 0.0))  # the largest get the best places
    handles = [
        Line2D([], [], color="#202020", lw=1, label=f"object ({len(objects)})"),
        Line2D([], [], color="#2b6cb0", lw=1, label=f"boundary: walls, map edge ({len(boundary)})"),
    ]
    fig.legend(handles=handles, loc="outside lower center", ncol=2, fontsize=8)
    _scale_bar_and_north(ax, layers)
    ax.set_title(
        title
        or f"Obstacle map: {len(objects)} objects + {len(boundary)} boundary "
        f"piece{'' if len(boundary) == 1 else 's'}, "
        f"{layers.cell * 100:g} cm cells",
        pad=30,
    )
    placed = place_labels(ax, [(str(r["id"]), tuple(r["bbox"])) for r in big])
    skipped = len(big) - len(placed)
    note = f"ids on objects ≥ {LABEL_MIN_AREA_M2 * 1e4:g} cm² ({len(placed)} of {len(objects)})"
    if skipped:
        note += f"; {skipped} without room"
    ax.text(0.5, 1.012, note, transform=ax.transAxes, ha="center", va="bottom", fontsize=7)
    return fig


def plot_obstacle_map(layers: Any, path: str | Path, *, title: str | None = None) -> Path:
    """The obstacle memory (eq. 13) north up: unknown grey, free pale, counts 1–9 yellow → red;
    objects outlined and labelled with their ids (above `LABEL_MIN_AREA_M2`, no two labels
    overlapping), boundary pieces outlined in blue; scale bar, north arrow, legend outside."""
    return save_figure(obstacle_map_figure(layers, title=title), path)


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
            raise InputError(msg)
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
            count = f"removed {int(removed.sum())} of {int(np.isfinite(r).sum())}"
            # above the panel, not over the data
            ax2.set_title(f"after filtering: {count}" if row == 0 else count, fontsize=9)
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
        raise InputError(msg)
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
