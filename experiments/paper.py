"""The paper's results side by side with ours: every number of PAPER.md we can measure, as a
table "quantity | paper | ours | how measured", and the figures (Fig. 4, 5, 6 and eq. 4).

Eq. (10)'s worked example and eq. (4)'s 2.2 cm bound are computed with the library's own
functions; Fig. 4 and 5 on the filter study's labelled scenes (`experiments/filters_paper.py`);
Fig. 6 by driving the simulator's yard at −45° at 0.20 and 0.35 m/s through the DAF and the map
pipeline (eq. 7, 11–13) and scoring the map against the scene's ground truth; the 0.9 % garbling
through the driver's parser (`experiments/bench_driver.py`); the 732-byte telegram with the
driver's encoder.

    python -m experiments.paper [--quick] [--out runs/paper] [--seed 0 | --seeds 0-9]   (make paper)

Every figure that involves a random draw is measured over several seeds (10 by default, 2 with
--quick) and reported as mean ± sample sd with the seed list; Fig. 4 also with the background
0.5, 1 and 3 m behind the edge; Fig. 6 with the lenient ("any cell") and the strict criterion
of `workbench.metrics.map_metrics`, on the default map and on the paper's map as printed.

Writes ``paper.md`` (the table), ``paper.json`` (rows with the measured values),
``figures/*.png`` and ``manifest.json`` to --out.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Sequence
from dataclasses import asdict, dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from experiments.filters_paper import GAPS
from experiments.seeds import Stat, parse_seeds, seed_list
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
#: seeds per figure: a full run and --quick (the test suite runs --quick)
N_SEEDS, QUICK_SEEDS = 10, 2
#: Fig. 4's main rows: the background 3 m behind the edge (the scene of filters_paper)
MAIN_GAP = 3.0
#: Fig. 6: the yard drive at the ends of the paper's 20–35 cm/s
FIG6_SPEEDS = (0.20, 0.35)
FIG6_SCENE = CONFIG_DIR / "scenes" / "yard.toml"
FIG6_FILTERS = CONFIG_DIR / "filters" / "paper-dynamic.toml"
#: Fig. 6 again with the paper's map as printed: eq. (12) on quantised heights, g > 2 quanta
FIG6_PAPER_MAP = CONFIG_DIR / "maps" / "paper.toml"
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
    *(f"fig4_gap_{g:g}m" for g in GAPS),
    "fig5_impulse_removed",
    "fig5_valid_lost",
    "dynamic_pedestrian",
    "fig6_objects",
    "fig6_objects_paper_map",
    "fig6_paper_gradient",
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
    #: seeds behind `ours` (its mean ± sd); 0: exact (no random draw), 1: one run
    n: int = 0

    @property
    def runs(self) -> str:
        """The table's "n" column."""
        return "exact" if self.n == 0 else "1 run" if self.n == 1 else f"{self.n} seeds"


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


def _seeds(seeds: int | Sequence[int]) -> list[int]:
    return [int(seeds)] if isinstance(seeds, int | np.integer) else [int(s) for s in seeds]


def _seed_text(seeds: list[int]) -> str:
    if len(seeds) > 2 and seeds == list(range(seeds[0], seeds[-1] + 1)):
        return f"seeds {seeds[0]}–{seeds[-1]}"
    return f"seed{'s' if len(seeds) > 1 else ''} {', '.join(map(str, seeds))}"


def _stat_row(
    key: str, quantity: str, paper_says: str, stat: Stat, how: str, digits: int = 1, **extra: Any
) -> Row:
    """A row whose figure is a fraction measured over seeds: ours = mean ± sd (%)."""
    return Row(
        key,
        quantity,
        paper_says,
        stat.pct(digits),
        how,
        stat.mean,
        {"sd": stat.sd, "per_seed": list(stat.values), **extra},
        n=stat.n,
    )


def _verdict(stat: Stat, claim: float) -> str:
    """Does a figure measured over seeds reach the paper's `claim`?"""
    reached = stat.count_at_least(claim)
    if stat.mean >= claim:
        word = "holds"
    elif stat.mean + stat.sd >= claim:
        word = "holds within 1 sd"
    else:
        word = "does not hold"
    return f"{word}: ≥ {100 * claim:.0f} % in {reached} of {stat.n} seeds"


def fig4_rows(seeds: int | Sequence[int], *, quick: bool, figures: Path | None = None) -> list[Row]:
    """Fig. 4: static scene, mixed pixels along λ = 2°, the DAF with δ = 1 cm, over `seeds`; the
    main rows with the background 3 m behind the edge, one row per depth gap of `GAPS`."""
    from experiments import filters_paper as fp

    seeds = _seeds(seeds)
    by_gap: dict[float, list[dict[str, Any]]] = {}
    scans = 0
    for gap in GAPS:
        for seed in seeds:
            study = fp.fig4_static_mixed(seed, quick=quick, gap=gap, baselines=False)
            by_gap.setdefault(gap, []).append(study["figures"])
            scans = study["scans"]
    main_figs = by_gap[MAIN_GAP]
    stat = {k: Stat.of(f[k] for f in main_figs) for k in ("mixed_removed", "valid_lost")}
    stat["lambda"] = Stat.of(f["lambda_2deg_removed"] for f in main_figs)
    n_mixed = Stat.of(f["n_mixed"] for f in main_figs)
    how = (
        f"`experiments/filters_paper.py` Fig. 4 scene: scanner level and still, a box edge in the "
        f"λ = 2° direction 3 m ahead, the back wall {MAIN_GAP:g} m behind it, σ = 1 cm, {scans} "
        f"scans, {_seed_text(seeds)}; labels from the beam model's footprint"
    )
    rows = [
        _stat_row(
            "fig4_mixed_removed",
            "Fig. 4: mixed-pixel readings removed (static, δ = 1 cm)",
            "98 %",
            stat["mixed_removed"],
            how
            + f"; {n_mixed.fmt(digits=0)} mixed readings a run; {_verdict(stat['mixed_removed'], 0.98)}",
        ),
        _stat_row(
            "fig4_lambda2_removed",
            "Fig. 4: readings removed in the λ = 2° direction",
            "(the scattered readings there)",
            stat["lambda"],
            "same runs: the beam nearest λ = 2°, every finite reading",
        ),
        _stat_row(
            "fig4_valid_lost",
            "Fig. 4: valid readings lost",
            "not given",
            stat["valid_lost"],
            "same runs (δ = σ: a reading whose nearest neighbour differs by more than the noise σ "
            "is rejected)",
            digits=2,
        ),
    ]
    for gap in GAPS:
        st = Stat.of(f["mixed_removed"] for f in by_gap[gap])
        lost = Stat.of(f["valid_lost"] for f in by_gap[gap])
        rows.append(
            _stat_row(
                f"fig4_gap_{gap:g}m",
                f"Fig. 4 over the depth gap: mixed pixels removed, background {gap:g} m behind the edge",
                "98 % (gap not given)",
                st,
                f"the Fig. 4 scene with the back wall {gap:g} m behind the box's front face, "
                f"{_seed_text(seeds)}; {_verdict(st, 0.98)}; valid lost {lost.pct(2)} — a mixed "
                "pixel lies uniformly between the surfaces, so the shallower the gap the likelier "
                "a neighbour within δ",
                valid_lost=lost.mean,
            )
        )
    if figures is not None:
        from workbench import filters
        from workbench.viz.plots import plot_range_time

        block, _, _ = fp.static_scene(seeds[0], n_scans=scans)
        keep = filters.apply_chain(block, [{"method": "daf", "sigma": 0.01}])
        plot_range_time(
            block,
            figures / "fig4-range-time.png",
            keep=keep,
            title="Fig. 4: static scene, DAF δ = 1 cm — the λ = 2° beam and its neighbours",
        )
    return rows


def fig5_rows(seeds: int | Sequence[int], *, quick: bool, figures: Path | None = None) -> list[Row]:
    """Fig. 5: the turret panning at 16°/s, the DAF with δ = 3 cm, over `seeds`."""
    from experiments import filters_paper as fp

    seeds = _seeds(seeds)
    figs, scans = [], 0
    for seed in seeds:
        study = fp.fig5_turret(seed, quick=quick, baselines=False)
        figs.append(study["figures"])
        scans = study["scans"]
    impulse = Stat.of(f["impulse_removed"] for f in figs)
    lost = Stat.of(f["valid_lost"] for f in figs)
    inner = Stat.of(f["valid_lost_within_60deg"] for f in figs)
    how = (
        f"`experiments/filters_paper.py` Fig. 5 scene: turret panning at 16°/s at tilt −30° over "
        f"boxes of 5–40 cm and a wall, {scans} scans, {_seed_text(seeds)}"
    )
    rows = [
        _stat_row(
            "fig5_impulse_removed",
            "Fig. 5: isolated scattered readings removed (turret rotating, δ = 3 cm)",
            "removed (shown, not counted)",
            impulse,
            how + "; impulse-labelled readings",
        ),
        Row(
            "fig5_valid_lost",
            "Fig. 5: valid readings lost (all beams / |λ| ≤ 60°)",
            "not given",
            f"{lost.pct(2)} / {inner.pct(2)}",
            "same runs; beyond 60° the grazing ground beams' neighbours differ by more than δ",
            lost.mean,
            {
                "sd": lost.sd,
                "per_seed": list(lost.values),
                "valid_lost_within_60deg": inner.mean,
                "valid_lost_within_60deg_sd": inner.sd,
            },
            n=lost.n,
        ),
    ]
    if figures is not None:
        from workbench import filters
        from workbench.scan import Label
        from workbench.viz.plots import plot_range_time

        block, _, _ = fp.turret_scene(seeds[0], n_scans=scans)
        keep = filters.apply_chain(block, [{"method": "daf", "sigma": 0.03}])
        counts = (block.labels == Label.IMPULSE).sum(axis=0)
        inner_beams = np.abs(block.angles) <= np.deg2rad(30.0)
        beams = sorted(
            np.flatnonzero(inner_beams)[
                np.argsort(-counts[inner_beams], kind="stable")[:3]
            ].tolist()
        )
        plot_range_time(
            block,
            figures / "fig5-range-time.png",
            beams=beams,
            keep=keep,
            title="Fig. 5: turret panning at 16°/s, DAF δ = 3 cm — the beams with the most impulses",
        )
    return rows


def dynamic_row(seeds: int | Sequence[int], *, quick: bool) -> Row:
    """The dynamic scene: the velocity term of eq. (10) keeps a walking pedestrian (over seeds)."""
    from experiments import filters_paper as fp

    seeds = _seeds(seeds)
    figs, scans = [], 0
    for seed in seeds:
        study = fp.dynamic_pedestrian(seed, quick=quick, baselines=False)
        figs.append(study["figures"])
        scans = study["scans"]
    keys = [k for k in figs[0] if k.startswith("pedestrian_lost")]
    st = {k: Stat.of(f[k] for f in figs) for k in keys}
    return Row(
        "dynamic_pedestrian",
        "eq. (10) in a dynamic scene: pedestrian readings lost, δ = σ vs δ = σ + (v_t + v_r)·T",
        "the velocity term keeps moving targets (δ = 8 cm in the example)",
        f"{st['pedestrian_lost_without_velocity'].pct()} → "
        f"{st['pedestrian_lost_with_velocity'].pct(2)} (σ = 1 cm); "
        f"{st['pedestrian_lost_sigma3_without'].pct()} → "
        f"{st['pedestrian_lost_sigma3_worked_example'].pct(2)} (σ = 3 cm, δ = 8 cm)",
        f"`experiments/filters_paper.py` dynamic scene: pedestrian at 1 m/s, robot at 0.25 m/s, "
        f"{scans} scans, {_seed_text(seeds)}; valid readings on the pedestrian removed",
        st["pedestrian_lost_with_velocity"].mean,
        {
            **{k: s.mean for k, s in st.items()},
            **{f"{k}_sd": s.sd for k, s in st.items()},
        },
        n=len(seeds),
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


def paper_gradient_row(quantum: float = 0.02, threshold: float = 0.04) -> Row:
    """The paper-mode obstacle test on exact steps: eq. (12) on quantised heights (A = ⌊z/q⌋)
    and eq. (13)'s g > 2 quanta — a 5 cm step is 2 quanta, not an obstacle; 6 cm is 3."""
    from workbench.maps.gradient import gradient, is_obstacle

    out = {}
    for step in (0.04, 0.05, 0.06):
        height = np.zeros((5, 5))
        height[:, 3:] = step
        g = gradient(height, mode="paper", quantum=quantum)
        marked = is_obstacle(g, threshold, mode="paper", quantum=quantum)
        out[step] = (round(float(np.nanmax(g)) / quantum), bool(marked.any()))
    text = "; ".join(
        f"{100 * step:.0f} cm step: g = {q} quanta, {'marked' if m else 'not marked'}"
        for step, (q, m) in out.items()
    )
    return Row(
        "fig6_paper_gradient",
        "eq. (12)–(13) as printed: a step on quantised heights (q = 2 cm) against g > 2 quanta",
        "threshold 2 quanta (= 4 cm); 5 cm claimed",
        text,
        "`workbench.maps.gradient.gradient(..., mode='paper')` and `is_obstacle` on an exact step "
        "of a flat map (A = ⌊z/q⌋ = 0 | 2 | 3): in the paper's own arithmetic a 5 cm step gives "
        "g = 2 quanta and is not marked; a real 5 cm box is marked only when noise lifts its "
        "cells' maximum to 6 cm or the ground's below 0 (Fig. 6 with the paper's map)",
        float(out[0.05][0]),
        {f"{100 * k:.0f}cm": {"quanta": q, "marked": m} for k, (q, m) in out.items()},
    )


def fig6_rows(seeds: int | Sequence[int], *, quick: bool, figures: Path | None = None) -> list[Row]:
    """Fig. 6 over `seeds`: drives at 0.20 and 0.35 m/s at tilt −45° through the DAF (the worked
    example's δ = 8 cm), each mapped twice — the default (metric) map and the paper's map as
    printed (`configs/maps/paper.toml`) — and scored by `workbench.metrics.map_metrics`: objects
    found (any cell / strict), 5 cm discrimination, false cells, RMSE."""
    from workbench.filters import load_chain
    from workbench.metrics import map_metrics, map_truth
    from workbench.pipeline import MapConfig, build_map, load_map_config

    seeds = _seeds(seeds)
    chain = load_chain(FIG6_FILTERS)
    configs = {"metric": MapConfig(), "paper": load_map_config(FIG6_PAPER_MAP)}
    runs: list[dict[str, Any]] = []
    for seed in seeds:
        for speed in FIG6_SPEEDS:
            acq, block = _drive(speed, seed, quick)
            for mode, config in configs.items():
                layers = build_map(block, mount=acq.mount, filters=chain, config=config)
                truth = map_truth(acq.scene, layers, times=block.t)
                score = map_metrics(layers, truth, threshold=config.terrain.threshold)
                score.update(seed=seed, speed=speed, mode=mode, scans=block.n_scans)
                score["obstacles"] = len(layers.obstacles)
                runs.append(score)
                if figures is not None and seed == seeds[0] and mode == "metric":
                    _fig6_figure(
                        acq.scene,
                        layers,
                        truth,
                        figures / f"fig6-drive-{round(100 * speed)}cm_s.png",
                        speed,
                        "DAF δ = 8 cm",
                    )

    def pick(mode: str, speed: float) -> list[dict[str, Any]]:
        return [r for r in runs if r["mode"] == mode and r["speed"] == speed]

    def stat(key: str, mode: str, speed: float | None = None) -> Stat:
        speeds = FIG6_SPEEDS if speed is None else (speed,)
        return Stat.of(r[key] for s in speeds for r in pick(mode, s))

    how = (
        f"simulator yard ({FIG6_SCENE.relative_to(REPO)}) driven along its path at tilt −45°"
        f"{f' (quick: {QUICK_DISTANCE} m from x = {QUICK_START} m)' if quick else ''}, "
        f"{_seed_text(seeds)}, DAF {FIG6_FILTERS.relative_to(REPO)}; map vs the scene's ground "
        "truth by `workbench.metrics.map_metrics`: an object is found (any cell) when a marked "
        "cell (memory ≥ 1) touches its footprint, strictly when ≥ 50 % of its true obstacle "
        "cells (its true step cells) are marked"
    )

    def objects(mode: str) -> str:
        parts = []
        for speed in FIG6_SPEEDS:
            seen = stat("objects_seen", mode, speed)
            parts.append(
                f"{100 * speed:.0f} cm/s: any cell {stat('object_recall', mode, speed).pct()}, "
                f"strict {stat('object_recall_strict', mode, speed).pct()} of {seen.mean:.1f} seen"
            )
        return "; ".join(parts)

    def marked(mode: str) -> str:
        parts = []
        for speed in FIG6_SPEEDS:
            rs = pick(mode, speed)
            counts = []
            for name in ("box-5cm", "box-3cm"):
                recs = [o for r in rs for o in r["objects"] if o["name"] == name and o["seen"]]
                hit = sum(o["found"] for o in recs)
                counts.append(f"{name.split('-')[1]} box marked in {hit}/{len(recs)}")
            parts.append(f"{100 * speed:.0f} cm/s: " + ", ".join(counts))
        return "; ".join(parts)

    def false_cells(mode: str) -> str:
        return "; ".join(
            f"{stat('false_obstacle_fraction', mode, s).pct(3)} "
            f"({stat('false_obstacles', mode, s).fmt(digits=1)} of "
            f"{stat('free_cells', mode, s).mean:.0f} cells) at {100 * s:.0f} cm/s"
            for s in FIG6_SPEEDS
        )

    n = len(seeds)
    recall = {m: stat("object_recall", m) for m in configs}
    strict = {m: stat("object_recall_strict", m) for m in configs}
    return [
        Row(
            "fig6_objects",
            "Fig. 6: obstacles ≥ 5 cm detected while driving at −45°, 20–35 cm/s (default map)",
            "all detected (a), segmented for avoidance (c)",
            objects("metric"),
            how + "; the default map (`configs/maps/default.toml`: g on metric heights > 4 cm)",
            recall["metric"].mean,
            {
                "runs": [r for r in runs if r["mode"] == "metric"],
                "sd": recall["metric"].sd,
                "strict": strict["metric"].mean,
                "strict_sd": strict["metric"].sd,
            },
            n=n,
        ),
        Row(
            "fig6_objects_paper_map",
            "Fig. 6 with the paper's map as printed (quantised g > 2 quanta, last point, unknown = 0)",
            "all detected",
            objects("paper"),
            f"the same drives mapped with `{FIG6_PAPER_MAP.relative_to(REPO)}`",
            recall["paper"].mean,
            {
                "runs": [r for r in runs if r["mode"] == "paper"],
                "sd": recall["paper"].sd,
                "strict": strict["paper"].mean,
                "strict_sd": strict["paper"].sd,
            },
            n=n,
        ),
        paper_gradient_row(),
        Row(
            "fig6_discrimination",
            "5 cm height discrimination (threshold 2 quanta = 4 cm): runs with the box marked",
            "meets 5 cm",
            f"default map — {marked('metric')}; paper's map — {marked('paper')}",
            "same drives: the yard's 5 cm and 3 cm boxes, any marked cell on or next to them, "
            "counted over the seeds that saw them",
            None,
            n=n,
        ),
        Row(
            "fig6_false_cells",
            "false obstacle cells on observed free ground (default map / paper's map)",
            "not given",
            f"{false_cells('metric')} / paper's map: {false_cells('paper')}",
            "same drives: marked cells on observed ground two cells or more from any object or "
            "true step, walker trail left out",
            stat("false_obstacle_fraction", "metric").mean,
            {"sd": stat("false_obstacle_fraction", "metric").sd},
            n=n,
        ),
        Row(
            "fig6_height_rmse",
            "height map error on observed cells off the steps (default map)",
            "|Δz| ≤ 2.2 cm (eq. 4 estimate)",
            "; ".join(
                f"{stat('height_rmse_m', 'metric', s).fmt(100, 2, 'cm')} at {100 * s:.0f} cm/s"
                for s in FIG6_SPEEDS
            ),
            "same drives: map `height` (max per cell) against the true surface on the known "
            "cells off the true steps",
            stat("height_rmse_m", "metric").mean,
            {"sd": stat("height_rmse_m", "metric").sd},
            n=n,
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
    from workbench.manifest import Manifest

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
