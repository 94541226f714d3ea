"""Map throughput and memory: a range log end to end through the DAF, the per-beam geometry, the
height map, terrain and obstacle memory (offline and one scan per push); the height map's point
rate; and the memory of a simulated one-hour drive (bounded by the area seen, not the duration).

Rows for `make bench` (experiments/bench.py); medians over ≥ 5 repeats, one process (numpy on
one core). The drive is analytic (flat ground seen at tilt −45°, 5 mm range noise, per-beam times
of the 0.5° interlaced LMS291), so the figures do not depend on the simulator.

    python -m experiments.bench_maps [--quick]
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from drivers.lms2xx.timing import beam_layout
from experiments.bench import measure
from workbench.geometry import Mount, ground_ranges
from workbench.heightmap import HeightMap
from workbench.pipeline import MapConfig, MapPipeline, TerrainConfig, build_map
from workbench.scan import ScanBlock

HERE = Path(__file__).resolve().parent
REPO = HERE.parent

__all__ = ["bench", "drive_block", "main"]

BEAMS = 361
DAF = [{"method": "daf", "sigma": 0.02, "v_target": 1.0, "v_robot": 0.25}]


def drive_block(
    n_scans: int,
    *,
    speed: float = 0.25,
    loop_radius: float | None = None,
    t0: float = 0.0,
    seed: int = 0,
    mount: Mount | None = None,
) -> ScanBlock:
    """An analytic drive: flat ground at tilt −45°, straight along x or around a circle."""
    mount = mount or Mount()
    gen = np.random.default_rng(seed)
    layout = beam_layout(180.0, 0.5)
    t = t0 + np.arange(n_scans) * layout.scan_period
    tilt = math.radians(-45.0)
    rho = ground_ranges(layout.angles, tilt, mount)
    rho = np.where(rho <= 30.0, rho, np.nan)
    ranges = rho[None, :] + gen.normal(0.0, 0.005, (n_scans, BEAMS))
    pose = np.zeros((n_scans, 6))
    s = speed * t
    if loop_radius is None:
        pose[:, 0] = s
    else:
        a = s / loop_radius
        pose[:, 0] = loop_radius * np.sin(a)
        pose[:, 1] = loop_radius * (1 - np.cos(a))
        pose[:, 3] = np.angle(np.exp(1j * a))
    return ScanBlock(
        t=t,
        ranges=ranges,
        angles=layout.angles,
        pan=np.zeros(n_scans),
        tilt=np.full(n_scans, tilt),
        beam_time=layout.beam_time,
        pose=pose,
        meta={"sensor": "analytic drive", "seed": seed},
    )


def _row(name: str, value: float, unit: str, rps: float | None, repeats: int, note: str) -> dict:
    return {
        "name": name,
        "value": float(value),
        "unit": unit,
        "readings_per_s": None if rps is None else float(rps),
        "repeats": int(repeats),
        "note": note,
    }


def _memory_drive(minutes: float, checkpoints: int, *, loop_radius: float | None) -> list[float]:
    """MB held by the height map and the obstacle memory after each of `checkpoints` equal
    parts of a `minutes`-long drive (fed in blocks of 1,000 scans)."""
    layout = beam_layout(180.0, 0.5)
    n_total = round(minutes * 60 / layout.scan_period)
    marks = np.linspace(0, n_total, checkpoints + 1).astype(int)[1:]
    pipe = MapPipeline(None, MapConfig(), "none")
    out = []
    done = 0
    for mark in marks:
        while done < mark:
            n = min(1000, mark - done)
            pipe.push(
                drive_block(n, loop_radius=loop_radius, t0=done * layout.scan_period, seed=done)
            )
            done += n
        out.append((pipe.height_map.nbytes + pipe.memory.nbytes) / 1e6)
    return out


def bench(quick: bool = False) -> list[dict[str, Any]]:
    repeats = 5
    n_scans = 300 if quick else 1500
    block = drive_block(n_scans)
    rows = []

    sec, _ = measure(lambda: build_map(block, filters=DAF), repeats=repeats)
    rows.append(
        _row(
            "maps end to end, offline (DAF + geometry + maps)",
            n_scans / sec,
            "scans/s",
            n_scans * BEAMS / sec,
            repeats,
            f"{n_scans} scans of 361 beams as one block; ticks of 0.04 s (the paper's cycle), "
            "per-beam deskew, height map, eq. (12) and (13) per tick; target >= 5,000",
        )
    )

    scans = list(block)

    def streaming() -> None:
        pipe = MapPipeline(None, None, DAF)
        for scan in scans:
            pipe.push(scan)
        pipe.finish()

    sec, _ = measure(streaming, repeats=repeats)
    rows.append(
        _row(
            "maps end to end, live (one scan per push)",
            n_scans / sec,
            "scans/s",
            n_scans * BEAMS / sec,
            repeats,
            "the same log pushed scan by scan: identical map; adds the per-push overhead",
        )
    )

    coarse = MapConfig(terrain=TerrainConfig(update_period=0.2))
    sec, _ = measure(lambda: build_map(block, filters=DAF, config=coarse), repeats=repeats)
    rows.append(
        _row(
            "maps end to end, offline, terrain every 0.2 s",
            n_scans / sec,
            "scans/s",
            n_scans * BEAMS / sec,
            repeats,
            "update_period = 0.2 s (5 Hz map updates) instead of 0.04 s",
        )
    )

    from workbench.filters import apply_chain
    from workbench.geometry import scan_to_world

    mount = Mount()

    def height_map_only() -> None:
        keep = apply_chain(block, DAF, mount=mount)
        hm = HeightMap()
        for a in range(0, n_scans, 256):
            part = block.scans(slice(a, a + 256))
            xyz = scan_to_world(part, mount)
            ok = keep[a : a + 256] & np.isfinite(part.ranges)
            hm.add_points(xyz[ok], part.beam_times()[ok])

    sec, _ = measure(height_map_only, repeats=repeats)
    rows.append(
        _row(
            "DAF + geometry + height map (no terrain)",
            n_scans / sec,
            "scans/s",
            n_scans * BEAMS / sec,
            repeats,
            "DAF batch, scan_to_world and HeightMap.add_points in blocks of 256 scans",
        )
    )

    gen = np.random.default_rng(1)
    n_pts = 256 * BEAMS
    xyz = np.column_stack(
        [gen.uniform(0, 4, n_pts), gen.uniform(-2.5, 2.5, n_pts), gen.normal(0, 0.01, n_pts)]
    )
    times = np.sort(gen.uniform(0, 256 / 37.5, n_pts))
    for aggregate in ("max", "mean", "last"):

        def add(aggregate: str = aggregate) -> None:
            HeightMap(aggregate=aggregate).add_points(xyz, times)

        sec, _ = measure(add, repeats=repeats)
        rows.append(
            _row(
                f"height map add_points ({aggregate})",
                n_pts / sec,
                "points/s",
                n_pts / sec,
                repeats,
                f"{n_pts} points (256 scans) over 4 m x 5 m into a fresh tiled map",
            )
        )

    minutes = 2.0 if quick else 60.0
    loop = _memory_drive(minutes, 6, loop_radius=4.0)
    rows.append(
        _row(
            f"maps memory, {minutes:g} min loop drive",
            loop[-1],
            "MB",
            None,
            1,
            f"height map + obstacle memory tiles after each sixth of the drive (circle of 4 m "
            f"radius at 0.25 m/s, 100 s a lap): {', '.join(f'{v:.1f}' for v in loop)} MB "
            "— flat after the first lap: bounded by the area seen, not the duration",
        )
    )
    straight = _memory_drive(minutes / 6, 3, loop_radius=None)
    metres = 0.25 * minutes / 6 * 60
    rows.append(
        _row(
            f"maps memory, {metres:.0f} m straight drive",
            straight[-1],
            "MB",
            None,
            1,
            f"after each third: {', '.join(f'{v:.1f}' for v in straight)} MB — grows with the "
            "new ground (tile pools double as they grow)",
        )
    )
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="small sizes, a few seconds")
    args = parser.parse_args(argv)
    rows = bench(quick=args.quick)
    width = max(len(r["name"]) for r in rows)
    for r in rows:
        print(f"{r['name']:<{width}}  {r['value']:>14,.1f} {r['unit']:<9} {r['note']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
