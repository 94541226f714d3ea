"""Filter throughput: the DAF batch and streaming, every baseline on the same survey, and the
DAF against Open3D's statistical outlier removal on that survey, as a ratio from one run.

Rows for `make bench` (experiments/bench.py). Every figure is a median over ≥ 5 repeats on one
process; numpy runs these kernels on one core (Open3D may use more: see the notes).

    python -m experiments.bench_filters [--quick]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Any

import numpy as np

from experiments.benchtools import measure, survey_block
from workbench import filters
from workbench.filters import _daf_kernels
from workbench.filters.daf import DynamicAdaptiveFilter, daf, daf_reference
from workbench.geometry import Mount
from workbench.scan import ScanBlock

HERE = Path(__file__).resolve().parent
REPO = HERE.parent

__all__ = ["bench", "main"]

#: the baselines as compared in experiments/filter_scores.py (speckle over the full range)
BASELINE_PARAMS: dict[str, dict[str, Any]] = {
    "cas": {},
    "median": {},
    "temporal-median": {},
    "shadow": {},
    "speckle": {"max_range": 81.9},
    "sor": {},
    "ror": {},
    "none": {},
}


def _row(name: str, value: float, unit: str, rps: float | None, repeats: int, note: str) -> dict:
    return {
        "name": name,
        "value": float(value),
        "unit": unit,
        "readings_per_s": None if rps is None else float(rps),
        "repeats": repeats,
        "note": note,
    }


def _big_image(n_scans: int, survey: ScanBlock) -> np.ndarray:
    reps = -(-n_scans // survey.n_scans)
    return np.ascontiguousarray(np.tile(survey.ranges, (reps, 1))[:n_scans])


def bench(quick: bool = False) -> list[dict[str, Any]]:
    repeats = 5
    mount = Mount()
    survey = survey_block(100 if quick else 704)
    readings = survey.ranges.size
    rows: list[dict[str, Any]] = []

    # the compiled kernels: first call (compile, or load from numba's cache), not in any rate
    compile_s = _daf_kernels.compile_all()
    rows.append(
        _row(
            "daf kernels: compile / load",
            compile_s,
            "s",
            None,
            1,
            "numba, cache=True: the first call of a process (excluded from every rate: warm-up)",
        )
    )

    # DAF batch on a large range image (the survey tiled): readings/s on one core
    n_big = 2_000 if quick else 28_000
    image = _big_image(n_big, survey)
    seconds, _ = measure(lambda: daf(image, sigma=0.03), repeats=repeats)
    seconds_ref, _ = measure(lambda: daf_reference(image, sigma=0.03), repeats=repeats)
    rows.append(
        _row(
            "daf batch",
            image.size / seconds,
            "readings/s",
            image.size / seconds,
            repeats,
            f"daf(sigma=0.03) on {n_big} x 361 ({image.size / 1e6:.1f} M readings), compiled "
            f"kernel, one core; {seconds_ref / seconds:.1f}x the numpy reference "
            f"({image.size / seconds_ref / 1e6:.0f} M/s); target >= 200 M/s",
        )
    )
    table = filters.SigmaTable(edges=(0.0, 2.0, 4.0, 8.0, 81.92), sigma=(0.01, 0.012, 0.015, 0.025))
    seconds, _ = measure(
        lambda: daf(image, sigma=table, v_target=1.0, v_robot=0.25), repeats=repeats
    )
    rows.append(
        _row(
            "daf batch, σ(ρ) table + velocity term",
            image.size / seconds,
            "readings/s",
            image.size / seconds,
            repeats,
            f"4-band sigma table, v_target 1, v_robot 0.25 on {image.size / 1e6:.1f} M readings",
        )
    )

    # DAF streaming: one 361-beam scan per push (the live case), one-scan delay
    n_stream = 500 if quick else 4_000
    scans = [survey.scans(i % survey.n_scans) for i in range(n_stream)]
    scans = [s.replace(t=np.array([k / 37.5])) for k, s in enumerate(scans)]

    def stream_all() -> int:
        f = DynamicAdaptiveFilter(sigma=0.03)
        n = 0
        for s in scans:
            out = f.push(s)
            n += 0 if out is None else out.n_scans
        out = f.flush()
        return n + (0 if out is None else out.n_scans)

    seconds, _ = measure(stream_all, repeats=repeats)
    rows.append(
        _row(
            "daf streaming",
            n_stream / seconds,
            "scans/s",
            n_stream * 361 / seconds,
            repeats,
            f"DynamicAdaptiveFilter.push of {n_stream} single scans of 361 beams + flush; target >= 20,000 scans/s",
        )
    )

    # every filter's batch form on the same survey
    spec = filters.get("daf")
    seconds_daf, _ = measure(
        lambda: spec.batch(survey, {"sigma": 0.03}, mount=mount), repeats=repeats
    )
    rows.append(
        _row(
            "filter daf (survey)",
            readings / seconds_daf,
            "readings/s",
            readings / seconds_daf,
            repeats,
            f"registry batch on the bench survey ({survey.n_scans} x 361)",
        )
    )
    seconds_of: dict[str, float] = {}
    for name, params in BASELINE_PARAMS.items():
        spec = filters.get(name)
        seconds, _ = measure(
            lambda s=spec, p=params: s.batch(survey, p, mount=mount), repeats=repeats
        )
        seconds_of[name] = seconds
        rows.append(
            _row(
                f"filter {name} (survey)",
                readings / seconds,
                "readings/s",
                readings / seconds,
                repeats,
                f"registry batch, defaults{' ' + str(params) if params else ''}, same survey"
                + ("; includes the world transform" if spec.uses_mount else "")
                + (" and Open3D" if name in ("sor", "ror") else ""),
            )
        )

    # the ratio, in one run: DAF on the ranges vs Open3D SOR on the same survey's cloud
    ratio = seconds_of["sor"] / seconds_daf
    rows.append(
        _row(
            "daf vs Open3D SOR (same survey)",
            ratio,
            "x faster",
            None,
            repeats,
            f"sor {seconds_of['sor'] * 1e3:.1f} ms / daf {seconds_daf * 1e3:.2f} ms per survey "
            f"({readings} readings); sor = world transform + Open3D remove_statistical_outlier(20, 2.0)",
        )
    )
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args(argv)
    rows = bench(quick=args.quick)
    width = max(len(r["name"]) for r in rows)
    for r in rows:
        rps = (
            ""
            if r["readings_per_s"] is None
            else f"  ({r['readings_per_s'] / 1e6:8.2f} M readings/s)"
        )
        print(f"{r['name']:<{width}}  {r['value']:>14,.1f} {r['unit']:<11}{rps}  {r['note']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
