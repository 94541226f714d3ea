"""The paper's results side by side with ours: every number of PAPER.md we can measure, as a
table "quantity | paper | ours | how measured", and the figures (Fig. 4, 5, 6 and eq. 4).

Eq. (10)'s worked example and eq. (4)'s 2.2 cm bound are computed with the library's own
functions; Fig. 4 and 5 on the filter study's labelled scenes (`experiments/filter_scores.py`);
Fig. 6 by driving the simulator's yard at −45° at 0.20 and 0.35 m/s through the DAF and the map
pipeline (eq. 7, 11–13) and scoring the map against the scene's ground truth; the 0.9 % garbling
through the driver's parser (`experiments/bench_driver.py`); the 732-byte telegram with the
driver's encoder; issue 22's targets on the seeded random layouts of `configs/scenes/clutter.toml`
and `swell.toml` (a new layout per seed, drives and the turret survey). The rows:
`experiments.paper_rows`; the filter figures: `experiments.paper_fig4_fig5`; Fig. 6:
`experiments.paper_fig6`; the layouts: `experiments.paper_layouts` (also ``layouts.md``).

    python -m experiments.paper [--quick] [--out runs/paper] [--seed 0 | --seeds 0-9]   (make paper)

Every figure that involves a random draw is measured over several seeds (10 by default, 2 with
--quick) and reported as mean ± sample sd with the seed list; Fig. 4 also with the background
0.5, 1 and 3 m behind the edge; Fig. 6 with the lenient ("any cell") and the strict criterion
of `workbench.metrics.map_metrics`, on the default map and on the paper's map as printed, and
the planner check of `workbench.metrics.planner_metrics` on their Nav2 exports.

Writes ``paper.md`` (the table), ``layouts.md`` (the layouts' table), ``paper.json`` (rows with
the measured values), ``figures/*.png`` and ``manifest.json`` to --out.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict
from pathlib import Path
from typing import Any

import numpy as np

from experiments.filter_scores import GAPS
from experiments.paper_fig4_fig5 import MAIN_GAP, dynamic_row, fig4_rows, fig5_rows
from experiments.paper_fig6 import FIG6_SPEEDS, fig6_rows, paper_gradient_row
from experiments.paper_layouts import SCENES as LAYOUT_SCENES
from experiments.paper_layouts import layout_rows
from experiments.paper_rows import N_SEEDS, QUICK_SEEDS, Row
from experiments.seeds import parse_seeds, seed_list
from workbench.app.config import load_robot
from workbench.filters import threshold
from workbench.geometry import Mount, ground_ranges, height_error

HERE = Path(__file__).resolve().parent
REPO = HERE.parent

__all__ = [
    "EQ4",
    "EQ10",
    "FIG6_SPEEDS",
    "MAIN_GAP",
    "N_SEEDS",
    "QUICK_SEEDS",
    "ROW_KEYS",
    "Row",
    "dynamic_row",
    "eq4_bound",
    "eq10_worked_example",
    "fig4_rows",
    "fig5_rows",
    "fig6_rows",
    "garbling_rows",
    "layout_rows",
    "main",
    "markdown",
    "paper_gradient_row",
    "run",
    "telegram_rows",
]

#: eq. (10)'s worked example (PAPER §4): ρ = 4 m, σ = 3 cm, pedestrians 1 m/s, robot 0.25 m/s
EQ10 = {"rho": 4.0, "sigma": 0.03, "v_target": 1.0, "v_robot": 0.25, "period": 0.04}
#: eq. (4) at the driving pose (PAPER §2): Δρ = 3 cm, Δλ = Δγp = 0.01°, |λ| ≤ 60°, tilt −45°
EQ4 = {
    "d_range": 0.03,
    "d_angle_deg": 0.01,
    "d_tilt_deg": 0.01,
    "max_angle_deg": 60.0,
    "tilt_deg": -45.0,
}
#: the serial link (PAPER §1): 500 kbaud, 8N1 = 10 bits on the wire per byte
BAUD = 500_000
BITS_PER_BYTE = 10

#: every row of the table, in order
ROW_KEYS = (
    "eq10_delta",
    "eq4_bound",
    "fig4_mixed_removed",
    "fig4_lambda2_removed",
    "fig4_valid_lost",
    *(f"fig4_gap_{g:g}m" for g in GAPS),
    "fig5_impulse_removed",
    "fig5_valid_lost",
    "dynamic_pedestrian",
    "fig6_objects",
    "fig6_objects_paper_map",
    "fig6_planner",
    "fig6_paper_gradient",
    "fig6_discrimination",
    "fig6_false_cells",
    "fig6_height_rmse",
    *(f"layouts_{name}" for name in LAYOUT_SCENES),
    "garbling_undetected",
    "telegram_bytes",
    "telegram_ms",
    "scan_time",
)


# -- equations ---------------------------------------------------------------------------------


def eq10_worked_example() -> Row:
    """δ = σ(ρ) + (|v_target| + |v_robot|)·T with the paper's numbers."""
    p = EQ10
    delta = float(
        threshold(
            p["rho"],
            sigma=p["sigma"],
            v_target=p["v_target"],
            v_robot=p["v_robot"],
            period=p["period"],
        )
    )
    return Row(
        "eq10_delta",
        "eq. (10) worked example: δ for ρ = 4 m, σ = 3 cm, pedestrian 1 m/s, robot 0.25 m/s",
        "8 cm",
        f"{100 * delta:.2f} cm",
        "`workbench.filters.threshold(4.0, sigma=0.03, v_target=1.0, v_robot=0.25, period=0.04)`",
        delta,
    )


def eq4_bound(mount: Mount | None = None) -> tuple[Row, dict[str, np.ndarray]]:
    """The largest |Δz| of eq. (4) over the beams |λ| ≤ 60° meeting flat ground at tilt −45°."""
    mount = mount or load_robot().mount.to_mount()
    p = EQ4
    angles = np.deg2rad(np.arange(-p["max_angle_deg"], p["max_angle_deg"] + 1e-9, 0.5))
    tilt = math.radians(p["tilt_deg"])
    rho = ground_ranges(angles, tilt, mount)
    dz = height_error(
        rho[None, :],
        angles,
        tilt,
        d_range=p["d_range"],
        d_angle=math.radians(p["d_angle_deg"]),
        d_tilt=math.radians(p["d_tilt_deg"]),
        mount=mount,
    )[0]
    worst = int(np.nanargmax(dz))
    bound = float(dz[worst])
    row = Row(
        "eq4_bound",
        "eq. (4) height error bound at tilt −45° (|λ| ≤ 60°, flat ground)",
        "≤ 2.2 cm",
        f"≤ {100 * bound:.2f} cm (at λ = {math.degrees(angles[worst]):+.1f}°, ρ = {rho[worst]:.2f} m)",
        "`workbench.geometry.height_error` with Δρ = 3 cm, Δλ = Δγp = 0.01° at the ranges where "
        f"each beam meets the ground (`ground_ranges`), mount d0 = {mount.d0} m, d1 = {mount.d1} m, "
        f"d2 = {mount.d2} m (configs/robot/morcs1.toml)",
        bound,
        {"lambda_deg": math.degrees(angles[worst]), "range_m": float(rho[worst])},
    )
    return row, {"angles": angles, "ranges": rho, "dz": dz}


# -- the link ----------------------------------------------------------------------------------


def garbling_rows(*, quick: bool) -> list[Row]:
    """0.9 % garbled telegrams through the driver's parser and scan assembler."""
    from experiments.bench_driver import bench_garbling

    results = {r["name"].rsplit(": ", 1)[1]: r for r in bench_garbling(quick, rate=0.009)}
    injected = int(results["injected"]["value"])
    rejected = int(results["rejected"]["value"])
    delivered = int(results["delivered"]["value"])
    undetected = int(results["undetected"]["value"])
    total = delivered + rejected
    return [
        Row(
            "garbling_undetected",
            "0.9 % of telegrams garbled on the link: corrupted telegrams that reach the map",
            "0 (the LMS291's CRC detects them)",
            f"{undetected} of {injected} garbled ({total} telegrams; {rejected} rejected, {delivered} delivered intact)",
            "`experiments/bench_driver.py` garbling: the virtual LMS291 garbles 0.9 % (bit flip, "
            "dropped/stray byte, 2–8 byte burst); the driver's TelegramParser + ScanAssembler; a "
            "delivered scan is compared with the words sent",
            float(undetected),
            {"injected": injected, "rejected": rejected, "delivered": delivered},
            n=1,
        )
    ]


def telegram_rows() -> list[Row]:
    """The B0 measurement telegram of a 180°/0.5° scan, its time on the wire, the scan time."""
    from drivers.lms2xx import protocol as P
    from drivers.lms2xx.timing import beam_layout

    layout = beam_layout(180.0, 0.5)
    words = P.encode_ranges(np.full(layout.n_beams, 4.0))
    telegram = P.encode_measurement(words, units="cm")
    n = len(telegram)
    wire = n * BITS_PER_BYTE / BAUD
    return [
        Row(
            "telegram_bytes",
            f"data packet of one scan ({layout.n_beams} values, start code, checksum)",
            "732 bytes",
            f"{n} bytes",
            "`len(drivers.lms2xx.protocol.encode_measurement(...))` of a 361-value B0 telegram",
            float(n),
        ),
        Row(
            "telegram_ms",
            "its transfer at 500 kbaud",
            "≈ 13.3 ms",
            f"{1000 * wire:.2f} ms",
            f"{n} bytes × {BITS_PER_BYTE} bits (8N1: start + 8 data + stop) / 500 000 baud; the "
            "paper's 13.3 ms equals one mirror turn (1/75 s) and 9.1 bits a byte",
            wire,
        ),
        Row(
            "scan_time",
            "scan time at 0.5° (two interlaced mirror turns) / values per scan",
            "26.67 ms / 361",
            f"{1000 * layout.scan_period:.2f} ms / {layout.n_beams}",
            "`drivers.lms2xx.timing.beam_layout(180, 0.5)`",
            float(layout.scan_period),
        ),
    ]


# -- the table ---------------------------------------------------------------------------------


def markdown(rows: list[Row]) -> str:
    """The side-by-side table."""

    def cell(text: str) -> str:
        return text.replace("|", "\\|").replace("\n", " ")

    lines = [
        "| quantity | paper | ours (mean ± sd over the seeds) | n | how measured |",
        "|---|---|---|---|---|",
    ]
    for r in rows:
        lines.append(
            f"| {cell(r.quantity)} | {cell(r.paper)} | {cell(r.ours)} | {r.runs} | {cell(r.how)} |"
        )
    return "\n".join(lines)


def _eq4_figure(data: dict[str, np.ndarray], bound: float, path: Path) -> Path:
    from workbench.viz.plots import _figure, save_figure

    fig = _figure(6.5, 3.4)
    ax = fig.add_subplot()
    ax.plot(
        np.rad2deg(data["angles"]), 100 * data["dz"], color="#2b6cb0", label="|Δz| bound, eq. (4)"
    )
    ax.axhline(2.2, color="#d62728", ls="--", lw=1, label="paper: 2.2 cm")
    ax.axhline(100 * bound, color="#2b6cb0", ls=":", lw=1, label=f"ours: max {100 * bound:.2f} cm")
    ax.set_xlabel("beam angle λ (°)")
    ax.set_ylabel("height error (cm)")
    ax.set_title("Eq. (4) at tilt −45°: Δρ = 3 cm, Δλ = Δγp = 0.01°, flat ground")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    return save_figure(fig, path)


def run(
    out: str | Path,
    *,
    quick: bool = False,
    seed: int = 0,
    seeds: Sequence[int] | None = None,
    figures: bool = True,
) -> dict[str, Any]:
    """Measure every row over `seeds` (default `N_SEEDS` from `seed`, `QUICK_SEEDS` with
    `quick`), write paper.md, paper.json, figures/ (of the first seed) and manifest.json to `out`."""
    from workbench.atomic import write_text_atomic
    from workbench.io.manifest import Manifest

    seeds = list(seeds) if seeds else seed_list(seed, QUICK_SEEDS if quick else N_SEEDS)
    out = Path(out)
    fig_dir = out / "figures"
    fig_dir.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    figs = fig_dir if figures else None
    rows: list[Row] = [eq10_worked_example()]
    eq4, eq4_data = eq4_bound()
    rows.append(eq4)
    if figs is not None:
        _eq4_figure(eq4_data, eq4.value, fig_dir / "eq4-height-error.png")
    rows += fig4_rows(seeds, quick=quick, figures=figs)
    rows += fig5_rows(seeds, quick=quick, figures=figs)
    rows.append(dynamic_row(seeds, quick=quick))
    rows += fig6_rows(seeds, quick=quick, figures=figs)
    rows += layout_rows(seeds, quick=quick, out=out)
    rows += garbling_rows(quick=quick)
    rows += telegram_rows()
    seconds = time.perf_counter() - started
    table = markdown(rows)
    flags = " --quick" if quick else ""
    head = (
        "# The paper's results side by side with ours\n\n"
        f"`python -m experiments.paper{flags} --seeds {','.join(map(str, seeds))}` "
        f"({seconds:.0f} s). Seeds: {', '.join(map(str, seeds))}. Figures (of seed {seeds[0]}) in "
        "`figures/`.\n\n"
    )
    md_path = write_text_atomic(out / "paper.md", head + table + "\n")
    data = {
        "quick": quick,
        "seeds": seeds,
        "seconds": seconds,
        "rows": [{**asdict(r), "runs": r.runs} for r in rows],
    }
    json_path = write_text_atomic(
        out / "paper.json", json.dumps(data, indent=2, default=float) + "\n"
    )
    manifest = Manifest(
        out,
        "experiments/paper.py",
        config={"quick": quick, "eq10": EQ10, "eq4": EQ4, "gaps_m": list(GAPS)},
        seeds={"seeds": seeds},
    )
    manifest.add_output(md_path, "table (Markdown)")
    manifest.add_output(json_path, "rows with measured values (JSON)")
    manifest.add_output(out / "layouts.md", "issue 22's targets on the random layouts (Markdown)")
    for png in sorted(fig_dir.glob("*.png")):
        manifest.add_output(png, "figure")
    manifest.results["paper"] = {r.key: r.value for r in rows}
    manifest.write()
    return {
        "rows": rows,
        "table": table,
        "seeds": seeds,
        "markdown": md_path,
        "json": json_path,
        "figures": sorted(fig_dir.glob("*.png")),
        "seconds": seconds,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short runs, 2 seeds (the tests)")
    parser.add_argument("--out", type=Path, default=REPO / "runs" / "paper")
    parser.add_argument("--seed", type=int, default=0, help="the first seed (0)")
    parser.add_argument(
        "--seeds",
        help=f"seed list, e.g. 0-9 or 0,4,7 (default: {N_SEEDS} seeds from --seed, "
        f"{QUICK_SEEDS} with --quick)",
    )
    parser.add_argument("--no-figures", action="store_true")
    args = parser.parse_args(argv)
    seeds = parse_seeds(args.seeds) if args.seeds else None
    result = run(
        args.out, quick=args.quick, seed=args.seed, seeds=seeds, figures=not args.no_figures
    )
    print(f"seeds: {', '.join(map(str, result['seeds']))}\n")
    print(result["table"])
    print(f"\n{result['markdown']} ({result['seconds']:.0f} s); figures in {args.out / 'figures'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
