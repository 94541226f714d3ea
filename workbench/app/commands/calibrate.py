"""`workbench calibrate`: σ(ρ) per range band from a static recording (PAPER §4, eq. 10)."""

from __future__ import annotations

import argparse
import itertools
from pathlib import Path

from workbench.io.rundirs import add_force_argument

#: the sensor counts as static below these spreads over the recording
PAN_TILT_TOLERANCE_DEG = 0.01
POSITION_TOLERANCE_M = 0.01


def register(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "calibrate",
        help="estimate σ(ρ) per range band from a static recording (the DAF's σ table)",
        description="Estimate the range noise σ(ρ) per range band from a recording made with "
        "the robot and the turret still: per beam the spread of its readings over time "
        "(MAD-clipped, so mixed pixels and impulses do not count; corrected for the range "
        "quantum), per band the median over the beams. Writes the TOML the DAF reads "
        '(--param sigma=FILE, or sigma = "FILE" in a config). Warns about every band whose σ '
        "is at or below the quantisation floor (quantum/√12; 0 for continuous data) or that "
        "has too few readings; --strict refuses to write the table then.",
    )
    p.add_argument("--input", "-i", required=True, help="static range log (.npz) or source URL")
    p.add_argument("--out", "-o", type=Path, required=True, help="σ table to write (.toml)")
    p.add_argument(
        "--bands",
        help="band edges in metres, comma-separated (default 0,1,2,4,8,16,32,81.92)",
    )
    p.add_argument(
        "--quantum",
        default="auto",
        help="range quantum in metres (0.01 cm mode, 0.001 mm mode, 0 none); default: detect",
    )
    p.add_argument("--min-samples", type=int, default=10, help="readings a beam needs (10)")
    p.add_argument(
        "--min-band-samples",
        type=int,
        default=None,
        help="readings a band needs before its σ is trusted (default 100)",
    )
    p.add_argument(
        "--strict",
        action="store_true",
        help="refuse (exit 2, nothing written) when a band's σ is at or below the quantisation "
        "floor or has too few readings, instead of warning",
    )
    p.add_argument("--plot", type=Path, help="also draw σ against range into this PNG")
    p.add_argument(
        "--allow-motion",
        action="store_true",
        help="accept a recording in which the turret or the robot moves (not recommended)",
    )
    add_force_argument(p, what="the σ table and the plot")
    p.set_defaults(run=run)


def _edges(text: str | None) -> tuple[float, ...]:
    from workbench.app.commands import CommandError
    from workbench.survey.calibrate import DEFAULT_EDGES

    if text is None:
        return DEFAULT_EDGES
    try:
        edges = tuple(float(v) for v in text.split(",") if v.strip())
    except ValueError as err:
        msg = f"--bands {text!r}: expected comma-separated metres, e.g. 0,2,5,10,80"
        raise CommandError(msg) from err
    if len(edges) < 2 or any(b <= a for a, b in itertools.pairwise(edges)) or edges[0] < 0:
        msg = f"--bands {text!r}: need at least two edges, >= 0 and strictly increasing"
        raise CommandError(msg)
    return edges


def _write_atomic(path: Path, text: str) -> None:
    from workbench.atomic import write_text_atomic

    write_text_atomic(path, text)


def plot_calibration(cal, path: Path, *, title: str) -> None:
    """σ of every beam against its median range, and the band table, as a PNG."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    import numpy as np

    fig, ax = plt.subplots(figsize=(7, 4), dpi=120)
    ok = np.isfinite(cal.beam_sigma)
    ax.scatter(cal.beam_range[ok], 1000 * cal.beam_sigma[ok], s=6, alpha=0.5, label="beams")
    edges = np.asarray(cal.table.edges)
    hi = min(edges[-1], np.nanmax(cal.beam_range) * 1.2 if ok.any() else edges[-1])
    steps = np.append(cal.table.sigma, cal.table.sigma[-1])
    ax.step(np.minimum(edges, hi), 1000 * steps, where="post", color="C3", lw=2, label="σ(ρ) table")
    ax.set_xlim(0, hi)
    ax.set_ylim(
        0, max(1.0, 1000 * np.nanpercentile(cal.beam_sigma[ok], 98) * 1.3) if ok.any() else 1
    )
    ax.set_xlabel("range ρ [m]")
    ax.set_ylabel("σ [mm]")
    ax.set_title(title, fontsize=9)
    ax.grid(alpha=0.3)
    ax.legend()
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path)
    plt.close(fig)


def run(args: argparse.Namespace) -> int:
    import sys

    import numpy as np

    from workbench.app.commands import CommandError
    from workbench.app.commands.filter import read_log
    from workbench.io.rundirs import check_file
    from workbench.survey.calibrate import (
        MIN_BAND_SAMPLES,
        calibration_warnings,
        estimate_sigma,
        format_sigma_toml,
        static_spread,
    )

    check_file(args.out, force=args.force)
    check_file(args.plot, force=args.force)
    edges = _edges(args.bands)
    if args.quantum == "auto":
        quantum = None
    else:
        try:
            quantum = float(args.quantum)
        except ValueError as err:
            msg = f"--quantum {args.quantum!r}: expected metres or 'auto'"
            raise CommandError(msg) from err
    block = read_log(args.input)
    spread = static_spread((block.pan, block.tilt, block.pose))
    moving = []
    if np.rad2deg(spread["pan"]) > PAN_TILT_TOLERANCE_DEG:
        moving.append(f"pan moves {np.rad2deg(spread['pan']):.3f}°")
    if np.rad2deg(spread["tilt"]) > PAN_TILT_TOLERANCE_DEG:
        moving.append(f"tilt moves {np.rad2deg(spread['tilt']):.3f}°")
    if spread["position"] > POSITION_TOLERANCE_M:
        moving.append(f"the robot moves {spread['position']:.3f} m")
    if moving and not args.allow_motion:
        msg = (
            f"{args.input} is not a static recording ({', '.join(moving)}): σ(ρ) needs the "
            "robot and the turret still (or pass --allow-motion)"
        )
        raise CommandError(msg)
    cal = estimate_sigma(block.ranges, edges=edges, quantum=quantum, min_samples=args.min_samples)
    min_band = MIN_BAND_SAMPLES if args.min_band_samples is None else args.min_band_samples
    warnings = calibration_warnings(cal, min_band_samples=min_band)
    for text in warnings:
        print(f"workbench calibrate: warning: {text}", file=sys.stderr)
    if warnings and args.strict:
        msg = (
            f"{args.input}: {len(warnings)} band(s) of the σ table cannot be trusted (see the "
            f"warnings); {args.out} not written (--strict)"
        )
        raise CommandError(msg)
    _write_atomic(args.out, format_sigma_toml(cal, source=str(args.input), warnings=warnings))
    print(
        f"{args.out}: σ(ρ) from {block.n_scans} scans x {block.n_beams} beams, quantum {cal.quantum} m"
    )
    print(f"{'band [m]':>16}  {'beams':>5}  {'readings':>8}  {'σ [mm]':>7}")
    for k in range(cal.table.n_bands):
        lo, hi = cal.table.edges[k], cal.table.edges[k + 1]
        n = cal.beams_per_band[k]
        note = "" if n else "  (no beams: nearest band's value)"
        print(
            f"{lo:7.2f} – {hi:6.2f}  {n:5d}  {cal.samples_per_band[k]:8d}  "
            f"{1000 * cal.table.sigma[k]:7.2f}{note}"
        )
    if args.plot:
        plot_calibration(cal, args.plot, title=f"σ(ρ) from {Path(str(args.input)).name}")
        print(f"{args.plot}: plot")
    return 0
