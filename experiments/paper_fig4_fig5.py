"""The paper's filter figures in `experiments.paper`: Fig. 4 (mixed pixels, static), Fig. 5
(impulses, the turret panning) and the dynamic scene (a pedestrian), over seeds, on the labelled
scenes of `experiments.filter_scores`."""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from experiments.filter_scores import GAPS
from experiments.paper_rows import Row, _seed_text, _seeds, _stat_row, _verdict
from experiments.seeds import Stat

__all__ = ["MAIN_GAP", "dynamic_row", "fig4_rows", "fig5_rows"]


#: Fig. 4's main rows: the background 3 m behind the edge (the scene of filter_scores)
MAIN_GAP = 3.0


def fig4_rows(seeds: int | Sequence[int], *, quick: bool, figures: Path | None = None) -> list[Row]:
    """Fig. 4: static scene, mixed pixels along λ = 2°, the DAF with δ = 1 cm, over `seeds`; the
    main rows with the background 3 m behind the edge, one row per depth gap of `GAPS`."""
    from experiments import filter_scores as fp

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
        f"`experiments/filter_scores.py` Fig. 4 scene: scanner level and still, a box edge in the "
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
    from experiments import filter_scores as fp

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
        f"`experiments/filter_scores.py` Fig. 5 scene: turret panning at 16°/s at tilt −30° over "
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
    from experiments import filter_scores as fp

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
        f"`experiments/filter_scores.py` dynamic scene: pedestrian at 1 m/s, robot at 0.25 m/s, "
        f"{scans} scans, {_seed_text(seeds)}; valid readings on the pedestrian removed",
        st["pedestrian_lost_with_velocity"].mean,
        {
            **{k: s.mean for k, s in st.items()},
            **{f"{k}_sd": s.sd for k, s in st.items()},
        },
        n=len(seeds),
    )
