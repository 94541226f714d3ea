"""The pictures of the real-data study (`experiments.realdata`): what each filter removed, the
rejected fractions, 3DTK height maps and Open3D views."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

from drivers.importers import (
    THREEDTK_MOUNT,
)
from experiments.realdata_recordings import (
    CEILING_CUT_M,
    EDGE_JUMP_M,
    depth_edges,
    load_dataset,
    unpack_keep,
)
from workbench.atomic import atomic_path
from workbench.geometry import Mount, scan_to_world
from workbench.scan import ScanBlock


# -- pictures --------------------------------------------------------------------------------------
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


def _view(points: np.ndarray, fmt: str) -> tuple[np.ndarray, tuple[float, float, float, float]]:
    """Top view (x, y) and the axis limits: the central 98 % of the points, with a margin."""
    xy = points[:, :2]
    lo, hi = np.percentile(xy, 1, axis=0), np.percentile(xy, 99, axis=0)
    pad = 0.08 * (hi - lo) + (0.5 if fmt == "3dtk" else 1.0)
    return xy, (lo[0] - pad[0], hi[0] + pad[0], lo[1] - pad[1], hi[1] + pad[1])


def plot_removed(
    block: ScanBlock, mount: Mount, results: list[dict[str, Any]], path: Path, *, fmt: str
) -> Path:
    """Small multiples, one per filter: the top view of the cloud, kept readings grey, rejected
    readings red, depth edges (for reference, first panel) blue."""
    xyz = scan_to_world(block, mount)
    valid = np.isfinite(block.ranges)
    pts = xyz[valid]
    xy, (x0, x1, y0, y1) = _view(pts, fmt)
    edges = depth_edges(block.ranges)[valid]
    n = len(results) + 1
    cols = min(4, n)
    rows = math.ceil(n / cols)
    aspect = (y1 - y0) / max(x1 - x0, 1e-9)
    fig = _figure(4.0 * cols, max(2.2, 4.0 * aspect) * rows + 0.6)
    dataset = results[0]["dataset"] if results else "?"
    fig.suptitle(
        f"{dataset}: {block.n_scans} scans × {block.n_beams} beams, top view (m); "
        "red = rejected by the filter",
        fontsize=11,
    )
    for k in range(n):
        ax = fig.add_subplot(rows, cols, k + 1)
        ax.set_aspect("equal")
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
        ax.tick_params(labelsize=7)
        ax.scatter(xy[:, 0], xy[:, 1], s=0.2, c="#8c8c8c", linewidths=0, rasterized=True)
        if k == 0:
            ax.scatter(xy[edges, 0], xy[edges, 1], s=0.6, c="#1f77b4", linewidths=0)
            ax.set_title(
                f"depth edges (|Δρ| > {EDGE_JUMP_M:g} m): {edges.mean():.1%} of valid", fontsize=9
            )
            continue
        res = results[k - 1]
        rejected = ~unpack_keep(res)[valid]
        ax.scatter(xy[rejected, 0], xy[rejected, 1], s=0.5, c="#d62728", linewidths=0)
        share = res["at_edges_share"]
        share_text = "—" if not math.isfinite(share) else f"{share:.0%}"
        ax.set_title(
            f"{res['variant']}: {res['rejected_frac']:.1%} rejected, {share_text} at edges",
            fontsize=9,
        )
    return _save(fig, path)


def plot_fractions(results: list[dict[str, Any]], path: Path) -> Path:
    """Per dataset and filter: top, the fraction of valid readings rejected (log scale); bottom,
    the share of those rejections at depth edges, against the share of edges in the data (black
    tick: a filter blind to edges would sit on it)."""
    from matplotlib import colormaps

    ds_names = list(dict.fromkeys(r["dataset"] for r in results))
    var_names = list(dict.fromkeys(r["variant"] for r in results))
    table = {(r["dataset"], r["variant"]): r for r in results}
    fig = _figure(max(9.0, 0.35 * len(ds_names) * len(var_names) + 2.0), 7.5)
    top, bottom = fig.add_subplot(2, 1, 1), fig.add_subplot(2, 1, 2, sharex=None)
    width = 0.8 / max(len(var_names), 1)
    cmap = colormaps["tab10"]
    for v, var in enumerate(var_names):
        xs, rejected, share = [], [], []
        for d, ds in enumerate(ds_names):
            r = table.get((ds, var))
            if r is None or not math.isfinite(r["rejected_frac"]):
                continue
            xs.append(d + (v - (len(var_names) - 1) / 2) * width)
            rejected.append(max(r["rejected_frac"], 1e-5))
            share.append(r["at_edges_share"] if math.isfinite(r["at_edges_share"]) else 0.0)
        top.bar(xs, rejected, width, color=cmap(v % 10), label=var)
        bottom.bar(xs, share, width, color=cmap(v % 10))
    for d, ds in enumerate(ds_names):
        base = next(table[(ds, v)]["edge_frac_of_valid"] for v in var_names if (ds, v) in table)
        bottom.hlines(base, d - 0.45, d + 0.45, colors="black", linestyles="--", linewidth=1.2)
    top.set_yscale("log")
    top.set_ylim(1e-4, 1.5)
    top.set_ylabel("rejected / valid")
    top.set_title("How much each filter rejects on real recordings (filter defaults unless named)")
    top.legend(fontsize=7, ncols=5, loc="lower center", bbox_to_anchor=(0.5, 1.08))
    bottom.set_ylim(0, 1)
    bottom.set_ylabel("share of rejections at depth edges")
    bottom.set_title(
        f"…and where: at depth edges (|Δρ| > {EDGE_JUMP_M:g} m); dashed = edges' share of the data"
    )
    for ax in (top, bottom):
        ax.set_xticks(range(len(ds_names)), ds_names, fontsize=8)
        ax.grid(axis="y", alpha=0.3)
    return _save(fig, path)


def plot_height_maps(
    blocks: list[ScanBlock], keeps: dict[str, list[np.ndarray]], path: Path, *, cell: float = 0.10
) -> Path:
    """Height maps (eq. 7, max per cell) of the merged 3DTK scans, one panel per filter."""
    from workbench.maps.heightmap import HeightMap

    panels = {"no filter": [np.ones(b.ranges.shape, bool) for b in blocks], **keeps}
    clouds = [scan_to_world(b, THREEDTK_MOUNT) for b in blocks]
    maps = {}
    for name, masks in panels.items():
        hm = HeightMap(cell=cell, quantum=0.02, aggregate="max", revisit_gap=math.inf)
        for xyz, blk, keep in zip(clouds, blocks, masks, strict=True):
            sel = keep & np.isfinite(blk.ranges)
            # the ground and what stands on it, not the ceiling: up to CEILING_CUT_M above the
            # scanner (Kurt3D's scanner is ~0.5 m above the floor)
            pts = xyz[sel]
            pts = pts[pts[:, 2] < CEILING_CUT_M]
            hm.add_points(pts, 0.0)
        maps[name] = hm
    # the central 98 % of the unfiltered cloud (a few far returns would stretch the map)
    allpts = np.concatenate(
        [xyz[np.isfinite(b.ranges)] for xyz, b in zip(clouds, blocks, strict=True)]
    )
    lo, hi = (
        np.percentile(allpts[:, :2], 1, axis=0) - 1.0,
        np.percentile(allpts[:, :2], 99, axis=0) + 1.0,
    )
    m0, n0 = maps["no filter"].cell_of(lo[0], lo[1])
    m1, n1 = maps["no filter"].cell_of(hi[0], hi[1])
    bounds = (int(m0), int(m1) + 1, int(n0), int(n1) + 1)
    layers = {name: hm.to_layers(bounds) for name, hm in maps.items()}
    cols = min(3, len(layers))
    rows = math.ceil(len(layers) / cols)
    first = layers["no filter"]
    x0, x1, y0, y1 = first.extent()
    aspect = (y1 - y0) / max(x1 - x0, 1e-9)
    fig = _figure(5.0 * cols, (5.0 * aspect + 0.5) * rows + 0.5)
    fig.suptitle(
        f"3DTK scans merged with their poses: height map, {cell * 100:g} cm cells, max per cell, "
        f"points up to {CEILING_CUT_M:g} m above the scanner",
        fontsize=11,
    )
    finite = first.layers["height"][np.isfinite(first.layers["height"])]
    vmin, vmax = np.percentile(finite, [2, 98]) if finite.size else (0.0, 1.0)
    from matplotlib import colormaps

    cmap = colormaps["viridis"].with_extremes(bad="#d0d0d0")
    for k, (name, lay) in enumerate(layers.items()):
        ax = fig.add_subplot(rows, cols, k + 1)
        h = lay.layers["height"]
        img = np.ma.masked_invalid(h.T[::-1])
        im = ax.imshow(
            img, extent=lay.extent(), cmap=cmap, vmin=vmin, vmax=vmax, interpolation="nearest"
        )
        known = int(np.isfinite(h).sum())
        ax.set_title(f"{name}: {known} known cells", fontsize=9)
        ax.set_aspect("equal")
        ax.tick_params(labelsize=7)
    fig.colorbar(im, ax=fig.axes, label="height above the scanner (m)", shrink=0.8)
    return _save(fig, path)


def render_3d_views(
    desc: dict[str, Any], results: list[dict[str, Any]], folder: Path
) -> list[Path]:
    """Open3D renders (`workbench.viz.renders`) of one 3DTK scan: coloured by height, and by the
    decision of the DAF at δ = 3 cm and of Open3D SOR."""
    from workbench.cloud import block_to_cloud
    from workbench.viz.renders import render_cloud

    block, mount = load_dataset(desc)
    name = desc["dataset"].replace("/", "_")
    done = [
        render_cloud(
            block_to_cloud(block, mount),
            folder / f"{name}_height.png",
            color="height",
            view="iso",
            title=f"{desc['dataset']}: the nodding scan, coloured by height",
        )
    ]
    for variant in ("daf δ=3cm", "sor"):
        res = next(
            (r for r in results if r["dataset"] == desc["dataset"] and r["variant"] == variant),
            None,
        )
        if res is None:
            continue
        cloud = block_to_cloud(block.replace(keep=unpack_keep(res)), mount)
        slug = variant.replace(" ", "_").replace("δ=", "")
        done.append(
            render_cloud(
                cloud,
                folder / f"{name}_{slug}.png",
                color="keep",
                view="iso",
                title=f"{desc['dataset']}, {variant}: {res['rejected_frac']:.1%} rejected, "
                f"{res['at_edges_share']:.0%} of them at depth edges",
            )
        )
    return done
