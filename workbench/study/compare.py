"""The comparative filter study behind `workbench compare`: which filter, with which parameters,
for my sensor and speed?

A grid over scenes × artifact levels × robot and target speeds (simulated drives, PAPER §7) ×
filters × parameter values (`workbench.study.config`). Per cell (`workbench.study.cells`): the
per-reading scores and the map scores of `workbench.metrics`, and the filter's throughput and
streaming latency; tables in `workbench.study.tables`, figures and the HTML page in
`workbench.study.report` (per filter family the Pareto front of artefacts removed against valid
and obstacle readings lost), the grid run by `workbench.study.grid`; `workbench.study.dedup` runs
SOR / ROR on de-duplicated points. A study, not core: it imports
the simulator, the pipeline and matplotlib lazily.
"""

from __future__ import annotations

import dataclasses
import json
import time
from pathlib import Path
from typing import Any

from workbench.atomic import write_text_atomic
from workbench.io.manifest import jsonable
from workbench.study.cells import (
    CELL_KEYS,
    SCORE_KEYS,
    SETTING_KEYS,
    TIMING_KEYS,
    acquire_cell,
    evaluate_cell,
    grid_cells,
    map_metrics,
)
from workbench.study.config import (
    ArtifactLevel,
    CompareConfig,
    FilterSweep,
    load_compare_config,
    scene_path,
)
from workbench.study.report import plot_overview, plot_pareto, plot_sweeps, write_report
from workbench.study.tables import (
    CSV_COLUMNS,
    TIMING_COLUMNS,
    markdown_cells,
    markdown_pareto,
    markdown_summary,
    pareto_front,
    summarise,
    write_csv,
)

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
    "markdown_cells",
    "markdown_pareto",
    "markdown_summary",
    "pareto_front",
    "run_compare",
    "summarise",
]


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
    from workbench.io.manifest import Manifest
    from workbench.study.grid import CellFailure, run_grid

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
            "scenes": [str(scene_path(s)) for s in config.scenes],
        },
        config=jsonable(dataclasses.asdict(config)),
        seeds={a["id"]: a["seed"] for a in acquisitions},
    )
    write_csv(out / "results.csv", CSV_COLUMNS, results)
    manifest.add_output(out / "results.csv", "table")
    timings = [
        *(
            {"id": d["id"], "label": "(simulation)", "filter_seconds": d["sim_seconds"]}
            for d in drives
        ),
        *results,
    ]
    write_csv(out / "timings.csv", TIMING_COLUMNS, timings)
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
    pareto_md = markdown_pareto(summary) if summary else ""
    manifest.add_output(
        write_text_atomic(
            out / "summary.md",
            f"# Comparative filter study\n\n{summary_md}\n\n"
            "## Pareto-optimal settings per family (artefacts removed vs readings lost)\n\n"
            f"{pareto_md}\n",
        ),
        "table",
    )
    manifest.add_output(
        write_text_atomic(out / "cells.md", markdown_cells(results) + "\n"), "table"
    )
    figures: list[Path] = []
    if render and summary:
        figures.append(plot_overview(summary, out / "figures" / "overview.png"))
        figures.extend(plot_pareto(summary, out / "figures"))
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
    report = write_report(
        out, config=config, summary_md=summary_md, figures=figures, meta=meta, pareto_md=pareto_md
    )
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
