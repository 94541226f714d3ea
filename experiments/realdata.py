"""Every filter on real recordings: how much each rejects, and where (depth edges vs elsewhere).

Real data have no labels, so this study measures what a filter *does*: the fraction of valid
readings it rejects, and how those rejections split between depth edges — where mixed pixels
live (PAPER §4, Fig. 4) — and the rest. Inputs: the 3DTK nodding-SICK scans (a turret-like
range image: scan lines 0.517° apart) and CARMEN FLASER logs (2D scans, one per pose node).
Outputs: results.csv/.md/.json, pictures of the clouds and maps, manifest.json.

    python -m experiments.realdata --out runs/realdata [--data ../shared/data/real] [--quick]
    python -m experiments.realdata --acceptance --out runs/paper/realdata   (make paper)

`--acceptance` runs the recordings through the command line as a user would (the mount each
range log carries, `map --input` for the airborne PCDs, `register` for the 3DTK stations):
`experiments.realdata_acceptance`. The pictures: `experiments.realdata_pictures`.
"""

from __future__ import annotations

import argparse
import csv
import json
import logging
import math
import sys
import time
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from experiments.realdata_recordings import (
    CARMEN_SCANS,
    CARMEN_SCANS_QUICK,
    DEFAULT_DATA,
    EDGE_JUMP_M,
    NEAR_M,
    datasets,
    depth_edges,
    load_dataset,
    unpack_keep,
)
from workbench.atomic import atomic_path, write_text_atomic
from workbench.io.manifest import jsonable

log = logging.getLogger(__name__)

#: extra DAF settings beside every filter's defaults: the paper's δ of Fig. 5 and of the worked
#: example of eq. (10) (σ 3 cm + (1 + 0.25 m/s)·0.04 s = 8 cm)
EXTRA_VARIANTS: dict[str, list[dict[str, Any]]] = {
    "daf δ=3cm": [{"method": "daf", "sigma": 0.03}],
    "daf δ=8cm": [{"method": "daf", "sigma": 0.03, "v_target": 1.0, "v_robot": 0.25}],
}

__all__ = [
    "rejection_stats",
    "run_cell",
    "variants",
]


# -- data ------------------------------------------------------------------------------------------
def variants(filter_names: Sequence[str] | None = None) -> dict[str, list[dict[str, Any]]]:
    """label -> filter chain: every registered filter at its defaults (except `none`), then the
    DAF at the paper's other thresholds."""
    from workbench import filters

    names = list(filter_names) if filter_names else [n for n in filters.names() if n != "none"]
    out = {name: [{"method": name}] for name in names}
    if not filter_names or "daf" in names:
        if "daf" in filters.names():
            out.update(EXTRA_VARIANTS)
    return out


# -- measures --------------------------------------------------------------------------------------
def rejection_stats(
    ranges: np.ndarray, keep: np.ndarray, *, jump: float = EDGE_JUMP_M, near: float = NEAR_M
) -> dict[str, Any]:
    """Where a filter's rejections fall.

    Returns the counts of valid readings, of rejected ones, of depth edges, and the fractions:
    `rejected_frac` (of valid), `at_edges_share` (of the rejections, the part at depth edges),
    `edge_rejected_frac` / `elsewhere_rejected_frac` (of edge / non-edge readings, how many
    were rejected), `edge_enrichment` (their ratio: > 1 means the filter picks edges), and
    `near_rejected_frac` (of returns closer than `near`).
    """
    rho = np.asarray(ranges, dtype=np.float64)
    valid = np.isfinite(rho)
    rejected = valid & ~np.asarray(keep, dtype=bool)
    edge = depth_edges(rho, jump)
    near_mask = valid & (np.nan_to_num(rho, nan=np.inf) < near)
    n_valid, n_rej, n_edge = int(valid.sum()), int(rejected.sum()), int(edge.sum())
    rej_edge = int((rejected & edge).sum())
    n_else = n_valid - n_edge

    def frac(a: int, b: int) -> float:
        return a / b if b else math.nan

    edge_frac = frac(rej_edge, n_edge)
    else_frac = frac(n_rej - rej_edge, n_else)
    return {
        "readings": int(rho.size),
        "valid": n_valid,
        "rejected": n_rej,
        "rejected_frac": frac(n_rej, n_valid),
        "edges": n_edge,
        "edge_frac_of_valid": frac(n_edge, n_valid),
        "rejected_at_edges": rej_edge,
        "at_edges_share": frac(rej_edge, n_rej),
        "edge_rejected_frac": edge_frac,
        "elsewhere_rejected_frac": else_frac,
        "edge_enrichment": (edge_frac / else_frac) if else_frac and else_frac > 0 else math.nan,
        "near": int(near_mask.sum()),
        "near_rejected_frac": frac(int((rejected & near_mask).sum()), int(near_mask.sum())),
    }


def run_cell(cell: dict[str, Any]) -> dict[str, Any]:
    """One (dataset, filter chain) cell: the filter's decision and where its rejections fall.

    Module-level, so the grid runner can send it to worker processes or a Dask cluster.
    """
    from workbench import filters

    block, mount = load_dataset(cell)
    start = time.perf_counter()
    keep = filters.apply_chain(block, cell["chain"], mount=mount)
    seconds = time.perf_counter() - start
    stats = rejection_stats(block.ranges, keep, jump=cell.get("edge_jump_m", EDGE_JUMP_M))
    return {
        "dataset": cell["dataset"],
        "variant": cell["variant"],
        "scans": block.n_scans,
        "beams": block.n_beams,
        **stats,
        "seconds": seconds,
        "readings_per_s": block.ranges.size / seconds if seconds > 0 else math.nan,
        "keep_packed": np.packbits(keep, axis=None),
        "shape": list(keep.shape),
    }


# -- tables ----------------------------------------------------------------------------------------
COLUMNS = (
    "dataset",
    "variant",
    "scans",
    "beams",
    "valid",
    "rejected",
    "rejected_frac",
    "edges",
    "edge_frac_of_valid",
    "at_edges_share",
    "edge_rejected_frac",
    "elsewhere_rejected_frac",
    "edge_enrichment",
    "near",
    "near_rejected_frac",
    "seconds",
    "readings_per_s",
    "error",
)


def _fmt(value: Any, key: str) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        if not math.isfinite(value):
            return "—"
        if key.endswith("_frac") or key.endswith("_share") or key == "edge_frac_of_valid":
            return f"{value:.2%}"
        if key == "readings_per_s":
            return f"{value / 1e6:.2f} M" if value >= 1e6 else f"{value / 1e3:.0f} k"
        if key == "seconds":
            return f"{value:.3f}"
        return f"{value:.2f}"
    return str(value)


def markdown_table(results: list[dict[str, Any]]) -> str:
    cols = (
        ("dataset", "dataset"),
        ("variant", "filter"),
        ("valid", "valid readings"),
        ("rejected_frac", "rejected"),
        ("at_edges_share", "of which at edges"),
        ("edge_frac_of_valid", "edges in data"),
        ("edge_rejected_frac", "edge readings rejected"),
        ("elsewhere_rejected_frac", "others rejected"),
        ("edge_enrichment", "edge enrichment"),
        ("near_rejected_frac", f"returns < {NEAR_M:g} m rejected"),
        ("readings_per_s", "readings/s"),
    )
    lines = ["| " + " | ".join(h for _, h in cols) + " |", "|" + "---|" * len(cols)]
    for r in results:
        if "error" in r:
            lines.append(
                f"| {r['dataset']} | {r['variant']} | FAILED: {r['error']} |"
                + " |" * (len(cols) - 3)
            )
            continue
        lines.append("| " + " | ".join(_fmt(r.get(k), k) for k, _ in cols) + " |")
    return "\n".join(lines)


# -- the study -------------------------------------------------------------------------------------
def run(
    out: Path,
    *,
    data_dir: Path = DEFAULT_DATA,
    quick: bool = False,
    filter_names: Sequence[str] | None = None,
    scheduler: str | None = None,
    workers: int = 2,
    render: bool = True,
    render_3d: bool = True,
) -> dict[str, Any]:
    """Run every filter on every recording under `data_dir`; write tables, pictures, manifest.

    `render` draws the matplotlib figures; `render_3d` adds the Open3D renders of one 3DTK scan
    (a few seconds each with software Vulkan)."""
    from experiments.realdata_pictures import (
        plot_fractions,
        plot_height_maps,
        plot_removed,
        render_3d_views,
    )
    from workbench.io.manifest import Manifest
    from workbench.study.grid import CellFailure, run_grid

    out = Path(out)
    (out / "figures").mkdir(parents=True, exist_ok=True)
    found = datasets(data_dir, quick=quick)
    if not found:
        msg = f"{data_dir}: no 3dtk-nodding-sick/scan*.3d or carmen-sick-2d/*.log.gz recordings"
        raise FileNotFoundError(msg)
    chains = variants(filter_names)
    cells = [
        {**ds, "variant": label, "chain": chain, "edge_jump_m": EDGE_JUMP_M}
        for ds in found
        for label, chain in chains.items()
    ]
    raw = run_grid(
        cells, run_cell, scheduler=scheduler, workers=workers, on_error="record", progress=True
    )
    results: list[dict[str, Any]] = []
    for cell, res in zip(cells, raw, strict=True):
        if isinstance(res, CellFailure):
            results.append(
                {"dataset": cell["dataset"], "variant": cell["variant"], "error": res.error}
            )
        else:
            results.append(res)
    ok = [r for r in results if "error" not in r]
    manifest = Manifest(
        out,
        "experiments/realdata.py",
        inputs={ds["dataset"]: ds["path"] for ds in found},
        config={
            "edge_jump_m": EDGE_JUMP_M,
            "near_m": NEAR_M,
            "variants": chains,
            "quick": quick,
            "carmen_max_scans": CARMEN_SCANS_QUICK if quick else CARMEN_SCANS,
        },
    )
    table = markdown_table(results)
    write_text_atomic(out / "results.md", f"# Filters on real recordings\n\n{table}\n")
    manifest.add_output(out / "results.md", "table")
    with atomic_path(out / "results.csv") as tmp, tmp.open("w", newline="") as fh:
        writer = csv.DictWriter(fh, fieldnames=COLUMNS, extrasaction="ignore")
        writer.writeheader()
        for r in results:
            writer.writerow({k: r.get(k, "") for k in COLUMNS})
    manifest.add_output(out / "results.csv", "table")
    plain = [{k: v for k, v in r.items() if k not in ("keep_packed",)} for r in results]
    write_text_atomic(out / "results.json", json.dumps(jsonable(plain), indent=1) + "\n")
    manifest.add_output(out / "results.json", "table")
    figures: list[Path] = []
    if render and ok:
        figures.append(plot_fractions(ok, out / "figures" / "rejected_fractions.png"))
        for ds in found:
            mine = [r for r in ok if r["dataset"] == ds["dataset"]]
            if not mine:
                continue
            block, mount = load_dataset(ds)
            name = ds["dataset"].replace("/", "_")
            figures.append(
                plot_removed(
                    block, mount, mine, out / "figures" / f"{name}_removed.png", fmt=ds["format"]
                )
            )
        uos = [ds for ds in found if ds["format"] == "3dtk"]
        if uos:
            blocks = [load_dataset(ds)[0] for ds in uos]
            keeps = {}
            for var in ("daf", "daf δ=3cm", "median", "sor"):
                got = [
                    next(
                        (r for r in ok if r["dataset"] == ds["dataset"] and r["variant"] == var),
                        None,
                    )
                    for ds in uos
                ]
                if all(g is not None for g in got):
                    keeps[var] = [unpack_keep(g) for g in got]
            figures.append(
                plot_height_maps(blocks, keeps, out / "figures" / "3dtk_height_maps.png")
            )
            if render_3d:
                figures.extend(render_3d_views(uos[0], ok, out / "figures"))
        for fig in figures:
            manifest.add_output(fig, "figure")
    manifest.results.update({"cells": len(cells), "failed": len(results) - len(ok)})
    manifest.write()
    return {"results": results, "table": table, "figures": figures, "out": out}


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--out", type=Path, default=Path("runs/realdata"))
    parser.add_argument(
        "--data",
        type=Path,
        default=DEFAULT_DATA,
        help="folder with 3dtk-nodding-sick/ and carmen-sick-2d/",
    )
    parser.add_argument("--quick", action="store_true", help="one 3DTK scan, two short CARMEN logs")
    parser.add_argument(
        "--filters", default=None, help="comma-separated filter names (default: all)"
    )
    parser.add_argument(
        "--scheduler",
        default=None,
        help="'serial', 'processes' (default) or a Dask scheduler address",
    )
    parser.add_argument("--workers", type=int, default=2)
    parser.add_argument("--no-render", action="store_true", help="tables only, no pictures")
    parser.add_argument("--no-3d", action="store_true", help="no Open3D renders")
    parser.add_argument(
        "--acceptance",
        action="store_true",
        help="the recordings through the command line instead (3DTK import/filter/map/export "
        "and registration, ISPRS map --input scored against the ground subsets)",
    )
    args = parser.parse_args(argv)
    if args.acceptance:
        from experiments import realdata_acceptance as rd

        report = rd.acceptance(args.out, data_dir=args.data)
        print(rd.acceptance_markdown(report))
        print(f"{args.out}: acceptance.md, acceptance.json, manifest.json")
        return 0
    # run_cell must be pickled by reference to an importable module, not __main__
    from experiments import realdata

    done = realdata.run(
        args.out,
        data_dir=args.data,
        quick=args.quick,
        filter_names=args.filters.split(",") if args.filters else None,
        scheduler=args.scheduler,
        workers=args.workers,
        render=not args.no_render,
        render_3d=not args.no_3d,
    )
    print(done["table"])
    for fig in done["figures"]:
        print(f"figure: {fig}")
    print(f"{args.out}: results.md, results.csv, results.json, manifest.json")
    return 0


if __name__ == "__main__":
    sys.exit(main())
