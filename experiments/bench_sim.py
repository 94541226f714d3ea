"""Benchmarks of the simulator: ray-cast LMS291 beams per second (with their footprint sub-rays)
on one core, and the ratio to real time of a survey and a drive of the yard, in-process (one
core) and through the virtual LMS291 on a pty with the real client, and `workbench survey` /
`workbench drive` as commands (target: >= 20x real time through the pty).

Run alone: ``.venv/bin/python -m experiments.bench_sim [--quick]``.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

from drivers.acquire import Acquisition, load_plan
from drivers.lms2xx.timing import beam_layout
from drivers.sim.beam import footprint_pattern
from drivers.sim.scene import load_scene
from drivers.sim.simulated import SimSource
from drivers.turret import VirtualTurret
from workbench.resources import CONFIG_DIR

SENSOR_READINGS_PER_S = 361 * 37.5
REPO = Path(__file__).resolve().parent.parent
YARD = CONFIG_DIR / "scenes" / "yard.toml"
REPEATS = 5


def bench_beams(quick: bool) -> dict:
    """SimSource.measure over whole mirror turns, a turret sweeping tilt, one thread."""
    scene = load_scene(YARD)
    scene.build()
    lay = beam_layout(180.0, 0.5)
    turret = VirtualTurret(tilt=np.radians(-50.0))
    turret.move_to(tilt=np.radians(15.0))
    n_scans = 40 if quick else 300
    order = np.argsort(lay.turn, kind="stable")
    t = np.arange(n_scans) * lay.scan_period
    times = (t[:, None] + lay.beam_time[order][None, :]).ravel()
    angles = np.tile(lay.angles[order], n_scans)
    k = len(footprint_pattern(1)[1])
    runs = []
    for rep in range(REPEATS):
        src = SimSource(scene, turret=turret, seed=rep, nthreads=1, keep_truth=False)
        t0 = time.process_time()  # CPU time of this (single-threaded) work: fair on a busy host
        src.measure(times, angles)
        runs.append(times.size / (time.process_time() - t0))
    rate = float(statistics.median(runs))
    return {
        "name": f"simulated LMS291 beams ({k} sub-rays each, yard, one core, CPU time)",
        "value": rate,
        "unit": "beams/s",
        "readings_per_s": rate,
        "repeats": REPEATS,
        "note": f"{rate * k / 1e6:.2f} M sub-rays/s; {rate / SENSOR_READINGS_PER_S:.0f}x the "
        f"sensor's {SENSOR_READINGS_PER_S:.0f} readings/s",
    }


def _load() -> str:
    """The host's load average (1, 5, 15 min), for the notes: a shared 2-core host."""
    if not hasattr(os, "getloadavg"):
        return "load n/a"
    return "load " + " ".join(f"{v:.1f}" for v in os.getloadavg())


def _run_ratio(make, via: str, repeats: int) -> tuple[float, float, float, float, int]:
    """Median (ratio to real time, readings/s, wall-clock ratio, CPU-time ratio, scans).
    In-process runs on one thread and is timed in CPU time (the host is shared); the pty run
    has the device's threads and the client's, and is timed on the wall clock."""
    ratios, rates, walls, cpus = [], [], [], []
    n_scans = 0
    for rep in range(repeats):
        acq = make(rep)
        acq.scene.build()
        c0, w0 = time.process_time(), time.perf_counter()
        block = acq.run(via)
        cpu, wall = time.process_time() - c0, time.perf_counter() - w0
        elapsed = cpu if via == "inprocess" else wall
        n_scans = block.n_scans
        data = block.n_scans * acq.layout.scan_period
        ratios.append(data / elapsed)
        rates.append(block.ranges.size / elapsed)
        walls.append(data / wall)
        cpus.append(data / cpu)
    return (
        float(statistics.median(ratios)),
        float(statistics.median(rates)),
        float(statistics.median(walls)),
        float(statistics.median(cpus)),
        n_scans,
    )


def bench_acquisition(quick: bool, kind: str, via: str) -> dict:
    plan = load_plan(CONFIG_DIR / "plans" / "full.toml")
    seconds = 4.0 if quick else None
    nthreads = 1 if via == "inprocess" else 0

    def make(rep: int) -> Acquisition:
        if kind == "survey":
            return Acquisition.survey(YARD, plan, seed=rep, seconds=seconds, nthreads=nthreads)
        return Acquisition.drive(YARD, seed=rep, seconds=seconds, nthreads=nthreads)

    repeats = REPEATS if via == "inprocess" or quick else 3
    ratio, rate, wall, cpu, n_scans = _run_ratio(make, via, repeats)
    what = (
        "full survey (3 stops, tilt -50 ... 15 deg)"
        if kind == "survey"
        else "drive (13 m at 0.30 m/s)"
    )
    return {
        "name": f"{kind} of the yard, {via}" + (" (one core)" if via == "inprocess" else ""),
        "value": ratio,
        "unit": "x real time",
        "readings_per_s": rate,
        "repeats": repeats,
        "note": f"{what}: {n_scans} scans; "
        + (
            f"CPU time ({wall:.1f}x on the wall clock of this host)"
            if via == "inprocess"
            else "virtual LMS291 on a pty, real client, unpaced; wall clock "
            f"({cpu:.1f}x in CPU time of all threads); median of {repeats}; {_load()}"
        ),
    }


def bench_command(kind: str, repeats: int = 3) -> dict:
    """`workbench survey` / `workbench drive` as a user runs them (the default --via pty, a
    fresh process): the scan time they cover over the command's wall time (start-up, the
    acquisition, writing the run directory), and the acquisition's own ratio (manifest)."""
    ratios, acquisition = [], []
    n_scans = 0
    for _ in range(repeats):
        with tempfile.TemporaryDirectory() as tmp:
            out = Path(tmp) / "run"
            cmd = [sys.executable, "-m", "workbench.app.cli", "-q", kind, "--out", str(out)]
            w0 = time.perf_counter()
            subprocess.run(cmd, check=True, capture_output=True, cwd=REPO)
            wall = time.perf_counter() - w0
            results = json.loads((out / "manifest.json").read_text())["results"][kind]
            n_scans = int(results["scans"])
            ratios.append(results["data_seconds"] / wall)
            acquisition.append(results["realtime_ratio"])
    ratio = float(statistics.median(ratios))
    return {
        "name": f"workbench {kind} (CLI, through the pty)",
        "value": ratio,
        "unit": "x real time",
        "readings_per_s": ratio * SENSOR_READINGS_PER_S,
        "repeats": repeats,
        "note": f"{n_scans} scans; scan time / command wall time (process start-up and outputs "
        f"included); the acquisition alone {statistics.median(acquisition):.1f}x (manifest); "
        f"median of {repeats}; {_load()}",
    }


def bench(quick: bool = False) -> list[dict]:
    out = [bench_beams(quick)]
    for kind in ("survey", "drive"):
        out.append(bench_acquisition(quick, kind, "inprocess"))
    if not quick:
        for kind in ("survey", "drive"):
            out.append(bench_acquisition(quick, kind, "pty"))
        for kind in ("survey", "drive"):
            out.append(bench_command(kind))
    return out


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true")
    args = parser.parse_args()
    rows = bench(quick=args.quick)
    width = max(len(r["name"]) for r in rows)
    for r in rows:
        print(f"{r['name']:<{width}}  {r['value']:>12,.1f} {r['unit']:<12} {r['note']}")


if __name__ == "__main__":
    main()
