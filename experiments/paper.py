"""The paper's results side by side with ours: every number of PAPER.md we can measure, as a
table "quantity | paper | ours | how measured", and the figures (Fig. 4, 5, 6 and eq. 4).

Eq. (10)'s worked example and eq. (4)'s 2.2 cm bound are computed with the library's own
functions; Fig. 4 and 5 on the filter study's labelled scenes (`experiments/filters_paper.py`);
Fig. 6 by driving the simulator's yard at −45° at 0.20 and 0.35 m/s through the DAF and the map
pipeline (eq. 7, 11–13) and scoring the map against the scene's ground truth; the 0.9 % garbling
through the driver's parser (`experiments/bench_driver.py`); the 732-byte telegram with the
driver's encoder.

    python -m experiments.paper [--quick] [--out runs/paper] [--seed 0]      (make paper)

Writes ``paper.md`` (the table), ``paper.json`` (rows with the measured values),
``figures/*.png`` and ``manifest.json`` to --out.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from workbench.config import CONFIG_DIR, load_robot
from workbench.filters import threshold
from workbench.geometry import Mount, ground_ranges, height_error

HERE = Path(__file__).resolve().parent
REPO = HERE.parent

__all__ = [
    "EQ4",
    "EQ10",
    "ROW_KEYS",
    "Row",
    "eq4_bound",
    "eq10_worked_example",
    "fig4_rows",
    "fig5_rows",
    "fig6_rows",
    "garbling_rows",
    "main",
    "markdown",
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
#: Fig. 6: the yard drive at the ends of the paper's 20–35 cm/s
FIG6_SPEEDS = (0.20, 0.35)
FIG6_SCENE = CONFIG_DIR / "scenes" / "yard.toml"
FIG6_FILTERS = CONFIG_DIR / "filters" / "paper-dynamic.toml"
#: --quick drives 2.1 m from x = 0.9 m: the scan line (0.81 m ahead) passes the 3 and 5 cm boxes
QUICK_START, QUICK_DISTANCE = 0.9, 2.1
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
    "fig5_impulse_removed",
    "fig5_valid_lost",
    "dynamic_pedestrian",
    "fig6_objects",
    "fig6_discrimination",
    "fig6_false_cells",
    "fig6_height_rmse",
    "garbling_undetected",
    "telegram_bytes",
    "telegram_ms",
    "scan_time",
)


@dataclass
class Row:
    """One line of the table. `value` is the measured number behind `ours` (SI units or a
    fraction; None when the row is a yes/no), `extra` any further measured numbers."""

    key: str
    quantity: str
    paper: str
    ours: str
    how: str
    value: float | None = None
    extra: dict[str, Any] | None = None


def _pct(v: float, digits: int = 1) -> str:
    return "—" if v is None or not math.isfinite(v) else f"{100 * v:.{digits}f} %"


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


# -- the filter figures ------------------------------------------------------------------------


def fig4_rows(seed: int, *, quick: bool, figures: Path | None = None) -> list[Row]:
    """Fig. 4: static scene, mixed pixels along λ = 2°, the DAF with δ = 1 cm."""
    from experiments import filters_paper as fp

    study = fp.fig4_static_mixed(seed, quick=quick)
    f = study["figures"]
    how = (
        f"`experiments/filters_paper.py` Fig. 4 scene: scanner level and still, a box edge in the "
        f"λ = 2° direction 3 m ahead, σ = 1 cm, {study['scans']} scans, seed {seed}; labels from "
        "the ray caster's footprint"
    )
    rows = [
        Row(
            "fig4_mixed_removed",
            "Fig. 4: mixed-pixel readings removed (static, δ = 1 cm)",
            "98 %",
            f"{_pct(f['mixed_removed'])} of {f['n_mixed']}",
            how,
            f["mixed_removed"],
        ),
        Row(
            "fig4_lambda2_removed",
            "Fig. 4: readings removed in the λ = 2° direction",
            "(the scattered readings there)",
            _pct(f["lambda_2deg_removed"]),
            "same run: the beam nearest λ = 2°, every finite reading",
            f["lambda_2deg_removed"],
        ),
        Row(
            "fig4_valid_lost",
            "Fig. 4: valid readings lost",
            "not given",
            _pct(f["valid_lost"], 2),
            "same run",
            f["valid_lost"],
        ),
    ]
    if figures is not None:
        from workbench import filters
        from workbench.viz.plots import plot_range_time

        block, _, _ = fp.static_scene(seed, n_scans=study["scans"])
        keep = filters.apply_chain(block, [{"method": "daf", "sigma": 0.01}])
        plot_range_time(
            block,
            figures / "fig4-range-time.png",
            keep=keep,
            title="Fig. 4: static scene, DAF δ = 1 cm — the λ = 2° beam and its neighbours",
        )
    return rows


def fig5_rows(seed: int, *, quick: bool, figures: Path | None = None) -> list[Row]:
    """Fig. 5: the turret panning at 16°/s, the DAF with δ = 3 cm."""
    from experiments import filters_paper as fp

    study = fp.fig5_turret(seed, quick=quick)
    f = study["figures"]
    how = (
        f"`experiments/filters_paper.py` Fig. 5 scene: turret panning at 16°/s at tilt −30° over "
        f"boxes of 5–40 cm and a wall, {study['scans']} scans, seed {seed}"
    )
    rows = [
        Row(
            "fig5_impulse_removed",
            "Fig. 5: isolated scattered readings removed (turret rotating, δ = 3 cm)",
            "removed (shown, not counted)",
            _pct(f["impulse_removed"]),
            how + "; impulse-labelled readings",
            f["impulse_removed"],
        ),
        Row(
            "fig5_valid_lost",
            "Fig. 5: valid readings lost (all beams / |λ| ≤ 60°)",
            "not given",
            f"{_pct(f['valid_lost'], 2)} / {_pct(f['valid_lost_within_60deg'], 2)}",
            "same run; beyond 60° the grazing ground beams' neighbours differ by more than δ",
            f["valid_lost"],
            {"valid_lost_within_60deg": f["valid_lost_within_60deg"]},
        ),
    ]
    if figures is not None:
        from workbench import filters
        from workbench.scan import Label
        from workbench.viz.plots import plot_range_time

        block, _, _ = fp.turret_scene(seed, n_scans=study["scans"])
        keep = filters.apply_chain(block, [{"method": "daf", "sigma": 0.03}])
        counts = (block.labels == Label.IMPULSE).sum(axis=0)
        inner = np.abs(block.angles) <= np.deg2rad(30.0)
        beams = sorted(
            np.flatnonzero(inner)[np.argsort(-counts[inner], kind="stable")[:3]].tolist()
        )
        plot_range_time(
            block,
            figures / "fig5-range-time.png",
            beams=beams,
            keep=keep,
            title="Fig. 5: turret panning at 16°/s, DAF δ = 3 cm — the beams with the most impulses",
        )
    return rows


def dynamic_row(seed: int, *, quick: bool) -> Row:
    """The dynamic scene: the velocity term of eq. (10) keeps a walking pedestrian."""
    from experiments import filters_paper as fp

    study = fp.dynamic_pedestrian(seed, quick=quick)
    f = study["figures"]
    return Row(
        "dynamic_pedestrian",
        "eq. (10) in a dynamic scene: pedestrian readings lost, δ = σ vs δ = σ + (v_t + v_r)·T",
        "the velocity term keeps moving targets (δ = 8 cm in the example)",
        f"{_pct(f['pedestrian_lost_without_velocity'])} → {_pct(f['pedestrian_lost_with_velocity'])} "
        f"(σ = 1 cm); {_pct(f['pedestrian_lost_sigma3_without'])} → "
        f"{_pct(f['pedestrian_lost_sigma3_worked_example'])} (σ = 3 cm, δ = 8 cm)",
        f"`experiments/filters_paper.py` dynamic scene: pedestrian at 1 m/s, robot at 0.25 m/s, "
        f"{study['scans']} scans, seed {seed}; valid readings on the pedestrian removed",
        f["pedestrian_lost_with_velocity"],
        {k: f[k] for k in f if k.startswith("pedestrian_lost")},
    )


# -- Fig. 6: driving, the height map and the segmentation --------------------------------------


def _drive(speed: float, seed: int, quick: bool):
    from drivers.acquire import Acquisition, default_path
    from drivers.sim.scene import load_scene

    scene = load_scene(FIG6_SCENE)
    path = default_path(scene)
    seconds = None
    if quick:  # the stretch past the 3 and 5 cm boxes only
        path = replace(path, waypoints=((QUICK_START, 0.0), path.waypoints[-1]))
        seconds = QUICK_DISTANCE / speed
    acq = Acquisition.drive(scene, path, speed=speed, seconds=seconds, seed=seed, tilt_deg=-45.0)
    return acq, acq.run("inprocess")


def _fig6_figure(scene, layers, truth: Any, path: Path, speed: float, chain_name: str) -> Path:
    """(b) the filtered height map, (c) free / obstacle / unknown with the true objects."""
    from matplotlib import colormaps
    from matplotlib.colors import ListedColormap
    from matplotlib.patches import Patch, Rectangle

    from workbench.io.rasters import north_up
    from workbench.viz.plots import UNKNOWN_GREY, _figure, save_figure

    x0, x1, y0, y1 = layers.extent()
    wide = (x1 - x0) >= (y1 - y0)
    if wide:  # a long drive: the two panels one above the other
        fig = _figure(11.0, 1.4 + 2 * 8.6 * (y1 - y0) / (x1 - x0))
        axes = fig.subplots(2, 1, sharex=True)
    else:
        fig = _figure(11.0, 1.0 + 4.6 * (y1 - y0) / (x1 - x0))
        axes = fig.subplots(1, 2, sharey=True)
    extent = (x0, x1, y0, y1)
    h = np.ma.masked_invalid(north_up(np.asarray(layers.layers["height_smoothed"], np.float64)))
    cmap = colormaps["viridis"].with_extremes(bad=UNKNOWN_GREY)
    im = axes[0].imshow(h, extent=extent, cmap=cmap, interpolation="nearest", vmin=-0.1, vmax=0.45)
    # one colour bar beside both panels keeps them the same size (the same x range)
    fig.colorbar(im, ax=list(axes), label="(b) height (m)", shrink=0.6)
    axes[0].set_title(
        f"(b) filtered height map (eq. 7, 11), {chain_name}, {100 * speed:.0f} cm/s", fontsize=9
    )
    memory = np.asarray(layers.layers["memory"], np.int64)
    seg = np.where(memory < 0, 0, np.where(memory >= 1, 2, 1))
    seg_cmap = ListedColormap([UNKNOWN_GREY, "#dcebc9", "#c62828"])
    axes[1].imshow(
        north_up(seg), extent=extent, cmap=seg_cmap, vmin=0, vmax=2, interpolation="nearest"
    )
    trail = north_up(truth.moving)
    if trail.any():
        axes[1].imshow(
            np.ma.masked_where(~trail, np.ones(trail.shape)),
            extent=extent,
            cmap=ListedColormap(["#7b1fa2"]),
            alpha=0.35,
            interpolation="nearest",
        )
    for ob in scene.objects_truth():
        if ob["moving"] or ob["kind"] == "wall":
            continue
        bx0, by0, bx1, by1 = ob["bbox"]
        if bx1 < x0 or bx0 > x1 or by1 < y0 or by0 > y1:
            continue
        axes[1].add_patch(
            Rectangle(
                (bx0, by0), bx1 - bx0, by1 - by0, fill=False, lw=0.8, ls="--", edgecolor="#1f3d7a"
            )
        )
        axes[1].annotate(ob["name"], (bx0, by1), fontsize=6, color="#1f3d7a", va="bottom")
    axes[1].set_title("(c) free / obstacle segmentation (eq. 12, 13)", fontsize=9)
    legend = [
        Patch(color="#dcebc9", label="free"),
        Patch(color="#c62828", label="obstacle (memory ≥ 1)"),
        Patch(color=UNKNOWN_GREY, label="unknown"),
        Patch(fill=False, ls="--", edgecolor="#1f3d7a", label="true object"),
    ]
    if trail.any():
        legend.append(Patch(color="#7b1fa2", alpha=0.35, label="walker trail (not scored)"))
    axes[1].legend(handles=legend, loc="lower right", fontsize=7, framealpha=0.9)
    for ax in axes:
        ax.set_aspect("equal")
        ax.set_xlim(x0, x1)
        ax.set_ylim(y0, y1)
    axes[-1].set_xlabel("x (m)")
    axes[0].set_ylabel("y (m)")
    if wide:
        axes[1].set_ylabel("y (m)")
    else:
        axes[0].set_xlabel("x (m)")
    return save_figure(fig, path)


def fig6_rows(seed: int, *, quick: bool, figures: Path | None = None) -> list[Row]:
    """Fig. 6: drives at 0.20 and 0.35 m/s at tilt −45° through the DAF (the worked example's
    δ = 8 cm) and the map pipeline; objects found, 5 cm discrimination, false cells, RMSE."""
    from workbench.filters import load_chain
    from workbench.metrics import map_metrics, map_truth
    from workbench.pipeline import MapConfig, build_map

    chain = load_chain(FIG6_FILTERS)
    config = MapConfig()
    runs = []
    for speed in FIG6_SPEEDS:
        started = time.perf_counter()
        acq, block = _drive(speed, seed, quick)
        layers = build_map(block, mount=acq.mount, filters=chain, config=config)
        truth = map_truth(acq.scene, layers, times=block.t)
        score = map_metrics(layers, truth, threshold=config.terrain.threshold)
        score.update(speed=speed, scans=block.n_scans, seconds=time.perf_counter() - started)
        score["obstacles"] = len(layers.obstacles)
        runs.append(score)
        if figures is not None:
            _fig6_figure(
                acq.scene,
                layers,
                truth,
                figures / f"fig6-drive-{round(100 * speed)}cm_s.png",
                speed,
                "DAF δ = 8 cm",
            )
    how = (
        f"simulator yard ({FIG6_SCENE.relative_to(REPO)}) driven along its path at tilt −45°"
        f"{f' (quick: {QUICK_DISTANCE} m from x = {QUICK_START} m)' if quick else ''}, seed {seed}, "
        f"DAF {FIG6_FILTERS.relative_to(REPO)}, default map config; map vs the scene's ground truth"
    )
    found, discrimination, false, rmse = [], [], [], []
    for r in runs:
        at = f"at {100 * r['speed']:.0f} cm/s"
        found.append(
            f"{r['objects_found']}/{r['objects_seen']} (strict: {r['objects_found_strict']}"
            f"/{r['objects_seen']}) {at}"
        )
        seen = {o["name"]: o for o in r["objects"] if o["seen"]}

        def marked(name: str, seen=seen) -> str:
            return (
                "not seen"
                if name not in seen
                else "marked"
                if seen[name]["found"]
                else "not marked"
            )

        discrimination.append(
            f"{100 * r['speed']:.0f} cm/s: 5 cm box {marked('box-5cm')}, 3 cm box {marked('box-3cm')}"
        )
        false.append(
            f"{r['false_obstacles']} of {r['free_cells']} "
            f"({_pct(r['false_obstacles'] / max(r['free_cells'], 1), 3)}) {at}"
        )
        rmse.append(f"{100 * r['height_rmse_m']:.2f} cm {at}")
    n_found = sum(r["objects_found"] for r in runs)
    n_tall = sum(r["objects_seen"] for r in runs)
    return [
        Row(
            "fig6_objects",
            "Fig. 6: obstacles ≥ 5 cm detected while driving at −45°, 20–35 cm/s",
            "all detected (a), segmented for avoidance (c)",
            "; ".join(found),
            how + "; `workbench.metrics.map_metrics`: an object is found when a marked cell "
            "(memory ≥ 1) touches its footprint; strict: ≥ 50 % of its true obstacle cells marked",
            n_found / n_tall if n_tall else math.nan,
            {
                "runs": runs,
                "strict": sum(r["objects_found_strict"] for r in runs) / n_tall
                if n_tall
                else math.nan,
            },
        ),
        Row(
            "fig6_discrimination",
            "5 cm height discrimination (threshold 2 quanta = 4 cm)",
            "meets 5 cm",
            "; ".join(discrimination),
            "same drives: the 5 cm and 3 cm boxes of the yard",
            None,
        ),
        Row(
            "fig6_false_cells",
            "false obstacle cells on observed free ground",
            "not given",
            "; ".join(false),
            "same drives: marked cells on observed ground two cells or more from any object or "
            "true step, walker trail left out",
            sum(r["false_obstacles"] for r in runs) / max(sum(r["free_cells"] for r in runs), 1),
        ),
        Row(
            "fig6_height_rmse",
            "height map error on observed cells off the steps",
            "|Δz| ≤ 2.2 cm (eq. 4 estimate)",
            "; ".join(rmse),
            "same drives: map `height` (max per cell) against the true surface on the known "
            "cells off the true steps",
            float(np.nanmean([r["height_rmse_m"] for r in runs])),
        ),
    ]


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

    lines = ["| quantity | paper | ours | how measured |", "|---|---|---|---|"]
    for r in rows:
        lines.append(f"| {cell(r.quantity)} | {cell(r.paper)} | {cell(r.ours)} | {cell(r.how)} |")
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
    out: str | Path, *, quick: bool = False, seed: int = 0, figures: bool = True
) -> dict[str, Any]:
    """Measure every row, write paper.md, paper.json, figures/ and manifest.json to `out`."""
    from workbench.atomic import write_text_atomic
    from workbench.manifest import Manifest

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
    rows += fig4_rows(seed, quick=quick, figures=figs)
    rows += fig5_rows(seed, quick=quick, figures=figs)
    rows.append(dynamic_row(seed, quick=quick))
    rows += fig6_rows(seed, quick=quick, figures=figs)
    rows += garbling_rows(quick=quick)
    rows += telegram_rows()
    seconds = time.perf_counter() - started
    table = markdown(rows)
    head = (
        "# The paper's results side by side with ours\n\n"
        f"`experiments/paper.py{' --quick' if quick else ''} --seed {seed}` ({seconds:.0f} s). "
        "Figures in `figures/`.\n\n"
    )
    md_path = write_text_atomic(out / "paper.md", head + table + "\n")
    data = {"quick": quick, "seed": seed, "seconds": seconds, "rows": [asdict(r) for r in rows]}
    json_path = write_text_atomic(
        out / "paper.json", json.dumps(data, indent=2, default=float) + "\n"
    )
    manifest = Manifest(
        out,
        "experiments/paper.py",
        config={"quick": quick, "eq10": EQ10, "eq4": EQ4},
        seeds={"seed": seed},
    )
    manifest.add_output(md_path, "table (Markdown)")
    manifest.add_output(json_path, "rows with measured values (JSON)")
    for png in sorted(fig_dir.glob("*.png")):
        manifest.add_output(png, "figure")
    manifest.results["paper"] = {r.key: r.value for r in rows}
    manifest.write()
    return {
        "rows": rows,
        "table": table,
        "markdown": md_path,
        "json": json_path,
        "figures": sorted(fig_dir.glob("*.png")),
        "seconds": seconds,
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="short runs (tests; under a minute)")
    parser.add_argument("--out", type=Path, default=REPO / "runs" / "paper")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--no-figures", action="store_true")
    args = parser.parse_args(argv)
    result = run(args.out, quick=args.quick, seed=args.seed, figures=not args.no_figures)
    print(result["table"])
    print(f"\n{result['markdown']} ({result['seconds']:.0f} s); figures in {args.out / 'figures'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
