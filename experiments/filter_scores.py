"""Every filter scored on labelled synthetic range images: the paper's filter results (PAPER §4).

Three seeded scenes (ground plane, boxes, a walking cylinder) measured by the project's
simulator: its ray caster (`drivers.sim.raycast`, Open3D, pedestrians at each ray's own time)
and its LMS291 beam model (`drivers.sim.beam`: a footprint of 7 sub-rays whose straddling of a
depth edge gives a mixed pixel, "a random value between" the near and the far surface, PAPER
§3.3), with the LMS291's 0.5° interlaced beam timing and the error figures these studies assume
(`beam_model`: σ = 1 cm range noise, 0.5 % impulses, 0.5 % dropouts, the cm quantum):

1. **Fig. 4** — static robot and target, δ = 1 cm: a box edge exactly in the λ = 2° direction;
   the paper says the DAF removes 98 % of the mixed-pixel readings.
2. **Fig. 5** — the turret panning at 16°/s over boxes on flat ground, δ = 3 cm: isolated
   scattered readings (impulses) are removed.
3. **Dynamic** — a pedestrian walking at 1 m/s, the robot driving at 0.25 m/s: the fraction of
   the pedestrian's valid readings lost without and with the velocity term of eq. (10).

Every filter of the registry is scored on the same data (`workbench.metrics`). If the project's
simulator (`drivers/sim`) provides a source, `simulated_variant()` scores the DAF on it too.

    python -m experiments.filter_scores [--quick] [--seed N | --seeds 0-9] [--json out.json]

Fig. 4 also runs with the background 0.5, 1 and 3 m behind the edge (`GAPS`; `--seeds` runs
every gap): the mixed pixels of a shallow edge lie close to both surfaces, so more of them have a
neighbour within δ. The scenes: `experiments.paper_scenes`. `sor_duplicates` measures Open3D SOR on the static scene's exact copies.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from experiments.paper_scenes import (
    GAPS,
    PERIOD,
    SIGMA,
    Box,
    Scene,
    Walker,
    beam_model,
    dynamic_scene,
    static_scene,
    turret_scene,
)
from workbench import filters
from workbench.geometry import Mount
from workbench.metrics import format_comparison, reading_metrics
from workbench.resources import CONFIG_DIR
from workbench.scan import Label

__all__ = [
    "BASELINES",
    "GAPS",
    "PERIOD",
    "SIGMA",
    "Box",
    "Scene",
    "Walker",
    "beam_model",
    "dynamic_pedestrian",
    "dynamic_scene",
    "fig4_static_mixed",
    "fig5_turret",
    "main",
    "over_seeds",
    "run_all",
    "simulated_variant",
    "sor_duplicates",
    "static_scene",
    "turret_scene",
]

#: every baseline on the same data (registry defaults, with the ROS speckle filter's max_range
#: lifted to the LMS291's range: its 2 m default would exempt almost every reading)
BASELINES: dict[str, list[dict[str, Any]]] = {
    "cas": [{"method": "cas"}],
    "median": [{"method": "median"}],
    "temporal-median": [{"method": "temporal-median"}],
    "shadow": [{"method": "shadow"}],
    "speckle": [{"method": "speckle", "max_range": 81.9}],
    "sor": [{"method": "sor"}],
    "ror": [{"method": "ror"}],
    "none": [{"method": "none"}],
}


# -- scoring -------------------------------------------------------------------------------------------


def _score(block, obstacle, chains: dict[str, list[dict[str, Any]]]) -> dict[str, dict[str, Any]]:
    finite = np.isfinite(block.ranges)
    out = {}
    for name, chain in chains.items():
        keep = filters.apply_chain(block, chain, mount=Mount())
        out[name] = reading_metrics(block.labels, keep, valid_mask=finite, obstacle_mask=obstacle)
        out[name]["_keep"] = keep
    return out


def sor_duplicates(block, obstacle, results: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """Open3D SOR (registry defaults: 20 neighbours, std_ratio 2) as it is and on the block's
    de-duplicated points (`workbench.study.dedup`): the share of valid readings whose world point
    has an exact copy, what SOR loses of those and of the rest, and the de-duplicated SOR's
    scores (added to `results` as ``"sor (de-duplicated)"``)."""
    from workbench.filters._cloud import world_points
    from workbench.filters.sor import SorParams
    from workbench.study.dedup import dedup_keep, duplicate_fraction, duplicates

    finite = np.isfinite(block.ranges)
    keep = dedup_keep(block, "sor", SorParams(), mount=Mount())
    m = reading_metrics(block.labels, keep, valid_mask=finite, obstacle_mask=obstacle)
    m["_keep"] = keep
    results["sor (de-duplicated)"] = m
    points, flat = world_points(block, Mount())
    dup = np.zeros(block.ranges.size, bool)
    dup[flat] = duplicates(points)
    dup = dup.reshape(block.ranges.shape)
    valid = block.labels == Label.VALID
    plain = results["sor"]["_keep"] if "sor" in results else None
    out = {
        "valid_duplicated": duplicate_fraction(block, Mount(), valid),
        "dedup_valid_lost": m["valid_lost"],
        "dedup_mixed_removed": m["mixed_removed"],
        "dedup_impulse_removed": m["impulse_removed"],
    }
    if plain is not None:
        out["valid_lost"] = results["sor"]["valid_lost"]
        out["mixed_removed"] = results["sor"]["mixed_removed"]
        out["impulse_removed"] = results["sor"]["impulse_removed"]
        for part, sel in (("duplicated", valid & dup), ("unique", valid & ~dup)):
            out[f"valid_lost_{part}"] = float((~plain[sel]).mean()) if sel.any() else math.nan
    return out


def _public(results: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    return {n: {k: v for k, v in m.items() if not k.startswith("_")} for n, m in results.items()}


def fig4_static_mixed(
    seed: int = 0, *, quick: bool = False, gap: float = 3.0, baselines: bool = True
) -> dict[str, Any]:
    """Fig. 4: the DAF with δ = 1 cm on a static scene with mixed pixels along λ = 2°, the
    background `gap` metres behind the edge; `baselines=False` scores the DAF only (and skips the
    quieter-sensor variant)."""
    block, obstacle, _ = static_scene(seed, n_scans=120 if quick else 400, gap=gap)
    chains = {"daf δ=1cm": [{"method": "daf", "sigma": 0.01}], **(BASELINES if baselines else {})}
    results = _score(block, obstacle, chains)
    beam = int(np.argmin(np.abs(block.angles - np.deg2rad(2.0))))
    along = np.isfinite(block.ranges[:, beam])
    daf_keep = results["daf δ=1cm"]["_keep"]
    figures = {
        "mixed_removed": results["daf δ=1cm"]["mixed_removed"],
        "valid_lost": results["daf δ=1cm"]["valid_lost"],
        "n_mixed": results["daf δ=1cm"]["n_mixed"],
        "lambda_2deg_removed": float((~daf_keep[along, beam]).mean()),
        "mixed_beams": sorted({int(j) for j in np.nonzero(block.labels == Label.MIXED)[1]}),
    }
    figures["gap_m"] = gap
    if baselines:
        # sensitivity: the same δ = 1 cm on a quieter sensor (σ = 5 mm, the LMS200's mm figure)
        quiet, quiet_obstacle, _ = static_scene(seed, n_scans=block.n_scans, sigma=0.005, gap=gap)
        q = _score(quiet, quiet_obstacle, {"daf": [{"method": "daf", "sigma": 0.01}]})["daf"]
        figures["noise_5mm_mixed_removed"] = q["mixed_removed"]
        figures["noise_5mm_valid_lost"] = q["valid_lost"]
        # Open3D SOR and the exact copies a static cm-quantised scene is full of
        sor = sor_duplicates(block, obstacle, results)
        figures.update({f"sor_{k}": v for k, v in sor.items()})
    return {
        "name": "fig4",
        "claim": "static, δ = 1 cm: the DAF removes ≥ 98 % of the mixed-pixel readings (λ = 2°)",
        "figures": figures,
        "metrics": _public(results),
        "table": format_comparison(_public(results)),
        "scans": block.n_scans,
    }


def fig5_turret(seed: int = 0, *, quick: bool = False, baselines: bool = True) -> dict[str, Any]:
    """Fig. 5: the turret panning at 16°/s; the DAF with δ = 3 cm (and δ = 1 cm for contrast);
    `baselines=False` scores the DAF only."""
    block, obstacle, _ = turret_scene(seed, n_scans=90 if quick else 190)
    chains = {
        "daf δ=3cm": [{"method": "daf", "sigma": 0.03}],
        "daf δ=1cm": [{"method": "daf", "sigma": 0.01}],
        **(BASELINES if baselines else {}),
    }
    results = _score(block, obstacle, chains)
    m = results["daf δ=3cm"]
    figures = {
        k: m[k]
        for k in (
            "impulse_removed",
            "mixed_removed",
            "valid_lost",
            "valid_lost_obstacle",
            "valid_lost_ground",
        )
    }
    figures["valid_lost_delta_1cm"] = results["daf δ=1cm"]["valid_lost"]
    # grazing beams (|λ| > 60°, ground beyond 3 m at 75°+) have neighbours that differ by more
    # than δ; the sector in front is where the map is made
    inner = np.abs(block.angles) <= np.deg2rad(60.0)
    valid = block.labels == Label.VALID
    keep = results["daf δ=3cm"]["_keep"]
    figures["valid_lost_within_60deg"] = float((~keep[:, inner][valid[:, inner]]).mean())
    return {
        "name": "fig5",
        "claim": "turret rotating, δ = 3 cm: isolated scattered readings are removed",
        "figures": figures,
        "metrics": _public(results),
        "table": format_comparison(_public(results)),
        "scans": block.n_scans,
    }


def dynamic_pedestrian(
    seed: int = 0, *, quick: bool = False, baselines: bool = True
) -> dict[str, Any]:
    """A pedestrian at 1 m/s, the robot at 0.25 m/s: the pedestrian's valid readings lost by the
    DAF without the velocity term (δ = σ) and with it (eq. 10), for σ = 1 cm and 3 cm;
    `baselines=False` scores the DAF variants only."""
    block, obstacle, owner = dynamic_scene(seed, n_scans=60 if quick else 100)
    walker = owner == 1  # valid readings on the pedestrian
    variants = {
        "daf σ=1cm, no velocity term (δ=1cm)": [{"method": "daf", "sigma": 0.01}],
        "daf σ=1cm + (1.0+0.25 m/s)·40 ms (δ=6cm)": [
            {"method": "daf", "sigma": 0.01, "v_target": 1.0, "v_robot": 0.25}
        ],
        "daf σ=1cm, v_robot from poses": [
            {"method": "daf", "sigma": 0.01, "v_target": 1.0, "v_robot": "pose"}
        ],
        "daf σ=3cm, no velocity term (δ=3cm)": [{"method": "daf", "sigma": 0.03}],
        "daf σ=3cm worked example (δ=8cm)": [
            {"method": "daf", "sigma": 0.03, "v_target": 1.0, "v_robot": 0.25}
        ],
    }
    results = _score(block, obstacle, {**variants, **(BASELINES if baselines else {})})
    lost = {
        name: float((~m["_keep"][walker]).mean()) if walker.any() else float("nan")
        for name, m in results.items()
    }
    for name, m in results.items():
        m["pedestrian_lost"] = lost[name]
    names = list(variants)
    figures = {
        "pedestrian_readings": int(walker.sum()),
        "pedestrian_lost_without_velocity": lost[names[0]],
        "pedestrian_lost_with_velocity": lost[names[1]],
        "pedestrian_lost_pose_speed": lost[names[2]],
        "pedestrian_lost_sigma3_without": lost[names[3]],
        "pedestrian_lost_sigma3_worked_example": lost[names[4]],
        "impulse_removed_without_velocity": results[names[0]]["impulse_removed"],
        "impulse_removed_with_velocity": results[names[1]]["impulse_removed"],
    }
    rows = [f"{'filter':<44} {'pedestrian lost':>15} {'valid lost':>10} {'impulse removed':>15}"]
    for name, m in results.items():
        rows.append(
            f"{name:<44} {100 * lost[name]:14.2f}% {100 * m['valid_lost']:9.2f}% "
            f"{100 * m['impulse_removed']:14.2f}%"
        )
    return {
        "name": "dynamic",
        "claim": "pedestrian 1 m/s, robot 0.25 m/s: the velocity term keeps the pedestrian",
        "figures": figures,
        "metrics": _public(results),
        "table": "\n".join(rows),
        "scans": block.n_scans,
    }


def simulated_variant(seed: int = 0, *, quick: bool = False) -> dict[str, Any]:
    """The filters on the project simulator's labelled yard drive (`drivers/sim`, the paper's
    tilt −45° drive at 0.30 m/s past boxes of 3–40 cm, a ramp, a ditch, a post and a walker),
    with the obstacle split from the simulator's object ids."""
    from drivers import acquire

    run = acquire.Acquisition.drive(
        CONFIG_DIR / "scenes" / "yard.toml",
        seconds=8.0 if quick else None,
        seed=seed,
        truth_fields=("true_range", "object_id"),
    )
    block = run.run(via="inprocess")
    object_id = run.truth("object_id")
    flags = np.array([False, *(bool(getattr(o, "obstacle", True)) for o in run.scene.objects)])
    obstacle = (object_id >= 1) & flags[np.clip(object_id, 0, len(flags) - 1)]
    if block.labels is None:
        return None
    obstacle &= block.labels == Label.VALID
    chains = {
        "daf δ=1cm": [{"method": "daf", "sigma": 0.01}],
        "daf δ=3cm": [{"method": "daf", "sigma": 0.03}],
        "daf worked example (δ=8cm)": [
            {"method": "daf", "sigma": 0.03, "v_target": 1.0, "v_robot": 0.25}
        ],
        "daf σ=3cm, v_robot from poses": [{"method": "daf", "sigma": 0.03, "v_robot": "pose"}],
        **BASELINES,
    }
    results = _score(block, obstacle, chains)
    keys = (
        "mixed_removed",
        "impulse_removed",
        "valid_lost",
        "valid_lost_obstacle",
        "valid_lost_ground",
    )
    figures = {f"δ=3cm {k}": results["daf δ=3cm"][k] for k in keys}
    figures.update({f"δ=8cm {k}": results["daf worked example (δ=8cm)"][k] for k in keys})
    return {
        "name": "simulated",
        "claim": "the same filters on the simulator's labelled yard drive (tilt −45°, 0.30 m/s)",
        "figures": figures,
        "metrics": _public(results),
        "table": format_comparison(_public(results)),
        "scans": block.n_scans,
    }


def run_all(*, seed: int = 0, quick: bool = False) -> list[dict[str, Any]]:
    """Every study, in the paper's order, then the simulated yard drive."""
    return [
        fig4_static_mixed(seed, quick=quick),
        fig5_turret(seed, quick=quick),
        dynamic_pedestrian(seed, quick=quick),
        simulated_variant(seed, quick=quick),
    ]


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return "—" if not math.isfinite(value) else f"{100 * value:.2f} %"
    return str(value)


def over_seeds(seeds: list[int], *, quick: bool = False) -> dict[str, dict[str, Any]]:
    """Every study's numeric figures over `seeds` (DAF only, Fig. 4 at every gap of `GAPS`):
    ``{study: {figure: Stat}}`` (`experiments.seeds.Stat`: mean ± sd)."""
    from experiments.seeds import Stat

    runs: dict[str, list[dict[str, Any]]] = {}
    for seed in seeds:
        for gap in GAPS:
            study = fig4_static_mixed(seed, quick=quick, gap=gap, baselines=False)
            runs.setdefault(f"fig4 gap {gap:g} m", []).append(study["figures"])
        runs.setdefault("fig5", []).append(
            fig5_turret(seed, quick=quick, baselines=False)["figures"]
        )
        runs.setdefault("dynamic", []).append(
            dynamic_pedestrian(seed, quick=quick, baselines=False)["figures"]
        )
    out: dict[str, dict[str, Any]] = {}
    for name, figs in runs.items():
        keys = [k for k, v in figs[0].items() if isinstance(v, float | int) and k != "gap_m"]
        out[name] = {k: Stat.of(f[k] for f in figs) for k in keys}
    return out


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer scans (a few seconds)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument(
        "--seeds",
        help="e.g. 0-9: the DAF figures as mean ± sd over these seeds (Fig. 4 at every depth gap)",
    )
    parser.add_argument("--json", type=Path, help="write the figures and metrics as JSON")
    args = parser.parse_args(argv)
    if args.seeds:
        from experiments.seeds import parse_seeds

        seeds = parse_seeds(args.seeds)
        print(f"seeds: {', '.join(map(str, seeds))}")
        stats = over_seeds(seeds, quick=args.quick)
        for name, figs in stats.items():
            print(f"\n== {name} (mean ± sd over {len(seeds)} seeds)")
            for key, st in figs.items():
                counts = key.startswith(("n_", "pedestrian_readings"))
                text = st.fmt(digits=1) if counts else st.pct(2)
                print(f"   {key:<40} {text}")
        if args.json:
            doc = {n: {k: dataclasses.asdict(v) for k, v in f.items()} for n, f in stats.items()}
            args.json.write_text(json.dumps({"seeds": seeds, "studies": doc}, indent=2))
        return 0
    studies = run_all(seed=args.seed, quick=args.quick)
    for study in studies:
        print(f"\n== {study['name']}: {study['claim']}  ({study['scans']} scans, seed {args.seed})")
        for key, value in study["figures"].items():
            print(f"   {key:<40} {_fmt(value)}")
        print()
        print(study["table"])
    if args.json:
        args.json.write_text(json.dumps(studies, indent=2, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
