"""Map throughput and memory: a range log end to end through the DAF, the per-beam geometry, the
height map, terrain and obstacle memory (offline and one scan per push, compiled and numpy
reference), beside what a user would write on the same drive (plain numpy; Open3D per scan +
numpy; a bare-numpy floor); the kernels' compile time; the height map's point rate; and the memory
of a simulated one-hour drive (bounded by the area seen, not the duration).

Rows for `make bench` (experiments/bench.py); medians over ≥ 5 rounds in one process, the
pipelines taking turns within each round so that their ratios share the machine's load (the
1-minute load average of every round is in the notes and in `load_average`; `vs` holds each
pipeline's ratio to the users' rows). The drive is analytic (flat ground seen at tilt −45°,
5 mm range noise, per-beam times of the 0.5° interlaced LMS291), so the figures do not depend on
the simulator.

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
from experiments.benchtools import measure
from workbench.geometry import Mount, ground_ranges
from workbench.maps import HeightMap, MapConfig, MapPipeline, TerrainConfig
from workbench.scan import ScanBlock

HERE = Path(__file__).resolve().parent
REPO = HERE.parent

__all__ = [
    "bench",
    "drive_block",
    "main",
    "measure_interleaved",
    "numpy_floor",
    "user_numpy_map",
    "user_open3d_map",
]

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
        held = pipe._mapper.nbytes if pipe._mapper is not None else 0
        out.append((pipe.height_map.nbytes + pipe.memory.nbytes + held) / 1e6)
    return out


# -- what a user would write (the rows our maps are compared with) ------------------------------

#: the users' obstacle test: a Sobel step of 4 cm per cell (the same 2 quanta as eq. 12)
USER_STEP = 0.04


def _user_grid_sobel(world: np.ndarray, cell: float) -> np.ndarray:
    """The users' map: a max-height grid over the cloud's bounding box (``np.maximum.at``),
    the Sobel gradient magnitude and a threshold. Returns the obstacle mask."""
    from scipy import ndimage

    m = np.floor(world[:, 0] / cell).astype(np.int64)
    n = np.floor(world[:, 1] / cell).astype(np.int64)
    m -= m.min()
    n -= n.min()
    grid = np.full((int(m.max()) + 1, int(n.max()) + 1), -np.inf)
    np.maximum.at(grid, (m, n), world[:, 2])
    grid[np.isinf(grid)] = np.nan
    g = np.hypot(ndimage.sobel(grid, 0), ndimage.sobel(grid, 1)) / 8.0
    with np.errstate(invalid="ignore"):
        return g > USER_STEP


def user_numpy_map(block: ScanBlock, mount: Mount, cell: float = 0.03) -> np.ndarray:
    """A user's plain numpy map: eq. (1)–(3) for every reading with each scan's pan and tilt
    (broadcast, trigonometry per scan), eq. (5) with each scan's pose matrix (a batched ``@``),
    no deskew, no filter; then `_user_grid_sobel`."""
    from workbench.geometry import pose_matrix

    rho = block.ranges
    lam = block.angles[None, :]
    gp, gh = -block.tilt[:, None], block.pan[:, None]
    cl, sl, cp, sp, ch, sh = (
        np.cos(lam),
        np.sin(lam),
        np.cos(gp),
        np.sin(gp),
        np.cos(gh),
        np.sin(gh),
    )
    pts = np.empty((*rho.shape, 3))
    pts[..., 0] = rho * (cl * cp * ch - sl * sh) + mount.d2 * cp * ch + mount.d1 * sp * ch
    pts[..., 1] = rho * (cl * cp * sh + sl * ch) + mount.d2 * cp * sh + mount.d1 * sp * sh
    pts[..., 2] = -rho * cl * sp - mount.d2 * sp + mount.d1 * cp + mount.d0
    pose = pose_matrix(block.poses())
    world = pts @ pose[:, :3, :3].transpose(0, 2, 1) + pose[:, None, :3, 3]
    return _user_grid_sobel(world[np.isfinite(rho)], cell)


def _turret_matrices(pan: np.ndarray, tilt: np.ndarray, mount: Mount) -> np.ndarray:
    """Eq. (2) for every scan at once, (n, 4, 4): Trans(0,0,d0)·Rot(z,pan)·Rot(y,−tilt)·
    Trans(d2,0,d1), as `geometry.tilt_to_robot_matrix` per scan."""
    cp, sp = np.cos(-tilt), np.sin(-tilt)
    ch, sh = np.cos(pan), np.sin(pan)
    out = np.zeros((pan.size, 4, 4))
    out[:, 0, 0], out[:, 0, 1], out[:, 0, 2] = ch * cp, -sh, ch * sp
    out[:, 1, 0], out[:, 1, 1], out[:, 1, 2] = sh * cp, ch, sh * sp
    out[:, 2, 0], out[:, 2, 2] = -sp, cp
    out[:, :3, 3] = out[:, :3, :3] @ np.array([mount.d2, 0.0, mount.d1])
    out[:, 2, 3] += mount.d0
    out[:, 3, 3] = 1.0
    return out


def user_open3d_map(
    block: ScanBlock, mount: Mount, cell: float = 0.03, *, batched: bool = False
) -> np.ndarray:
    """A user's Open3D map: per scan, the scan-plane points into a `PointCloud`, one
    ``transform`` by the scan's 4 × 4 (pose · eq. 2), back to numpy; then `_user_grid_sobel`.

    The 4 × 4s come from `geometry.pose_matrix` and `geometry.tilt_to_robot_matrix` in the loop
    (as a user writes it), or with `batched` all at once before it (a tuned user)."""
    import open3d as o3d

    from workbench.geometry import pose_matrix, tilt_to_robot_matrix

    cl, sl = np.cos(block.angles), np.sin(block.angles)
    poses = block.poses()
    if batched:
        transforms = pose_matrix(poses) @ _turret_matrices(block.pan, block.tilt, mount)
    parts = []
    for i in range(block.n_scans):
        rho = block.ranges[i]
        ok = np.isfinite(rho)
        plane = np.zeros((int(ok.sum()), 3))
        plane[:, 0] = rho[ok] * cl[ok]
        plane[:, 1] = rho[ok] * sl[ok]
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(plane))
        if batched:
            cloud.transform(transforms[i])
        else:
            cloud.transform(
                pose_matrix(poses[i]) @ tilt_to_robot_matrix(block.pan[i], block.tilt[i], mount)
            )
        parts.append(np.asarray(cloud.points))
    return _user_grid_sobel(np.concatenate(parts), cell)


def numpy_floor(block: ScanBlock, mount: Mount, cell: float = 0.03) -> np.ndarray:
    """The least any numpy map does (a floor, not a map): per-scan × per-beam coefficients
    (trigonometry once per scan, a level robot), x, y, z as one multiply-add each over the
    ranges, the cell index, one scatter of z (last write wins: no max), one 3 × 3 max filter."""
    from scipy import ndimage

    rho = block.ranges
    pose = block.poses()
    cl, sl = np.cos(block.angles)[None, :], np.sin(block.angles)[None, :]
    gp, gh, th = -block.tilt[:, None], block.pan[:, None], pose[:, 3:4]
    cp, sp = np.cos(gp), np.sin(gp)
    ch, sh, ct, st = np.cos(gh), np.sin(gh), np.cos(th), np.sin(th)
    # world = R(θ)·(ρ·u + v) + p with u the beam direction, v the offsets of eq. (3)
    ux, uy = cl * cp * ch - sl * sh, cl * cp * sh + sl * ch
    vx, vy = mount.d2 * cp * ch + mount.d1 * sp * ch, mount.d2 * cp * sh + mount.d1 * sp * sh
    x = rho * (ct * ux - st * uy) + (ct * vx - st * vy + pose[:, 0:1])
    y = rho * (st * ux + ct * uy) + (st * vx + ct * vy + pose[:, 1:2])
    z = rho * (-cl * sp) + (mount.d1 * cp - mount.d2 * sp + mount.d0 + pose[:, 2:3])
    ok = np.isfinite(rho)
    m = np.floor(x[ok] / cell).astype(np.int64)
    n = np.floor(y[ok] / cell).astype(np.int64)
    m -= m.min()
    n -= n.min()
    width = int(n.max()) + 1
    grid = np.zeros((int(m.max()) + 1, width))
    grid.ravel()[m * width + n] = z[ok]
    return ndimage.maximum_filter(grid, size=3)


def measure_interleaved(
    fns: dict[str, Any], repeats: int
) -> tuple[dict[str, float], list[list[float]]]:
    """Median seconds of each of `fns` over `repeats` rounds, the functions taking turns within
    each round (after one untimed round), with the 1-minute load average of every round: the
    ratios between rows are then measured under the same load."""
    import os
    import statistics
    import time

    for fn in fns.values():
        fn()
    times: dict[str, list[float]] = {name: [] for name in fns}
    loads = []
    for _ in range(repeats):
        for name, fn in fns.items():
            start = time.perf_counter()
            fn()
            times[name].append(time.perf_counter() - start)
        loads.append(list(os.getloadavg()))
    return {name: statistics.median(v) for name, v in times.items()}, loads


#: `workbench map` in a child that prints the wall-clock time of its first `MapPipeline.push`
_FIRST_SCAN = """
import sys, time
from workbench.maps import pipeline
push = pipeline.MapPipeline.push
def first(self, block):
    print("FIRST", time.time(), flush=True)
    pipeline.MapPipeline.push = push
    return push(self, block)
pipeline.MapPipeline.push = first
from workbench.app.cli import main
sys.exit(main(sys.argv[1:]))
"""


def compile_seconds() -> tuple[float, float, float]:
    """(cold, cached, first map) seconds: the `compile_all` of the maps' kernels, offline and
    live, and of the DAF's (`maps._kernels.compile_all`, `filters._daf_kernels.compile_all`) in
    fresh processes, first with an empty numba cache directory (compiling: what ``make install``
    does once, `workbench.app.kernels`), then with the cache it wrote (loading); and the set-up a
    user then waits for: from starting ``workbench map`` on a range log to its first scan."""
    import os
    import subprocess
    import tempfile
    import time

    from workbench.rangelog import save_range_log

    code = (
        "from workbench.maps import _kernels as k; "
        "from workbench.filters import _daf_kernels as dk; "
        "print(k.compile_all() + dk.compile_all())"
    )
    out = []
    with tempfile.TemporaryDirectory() as cache:
        env = {**os.environ, "NUMBA_CACHE_DIR": cache, "PYTHONPATH": str(REPO)}
        for _ in range(2):
            proc = subprocess.run(
                [sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True
            )
            out.append(float(proc.stdout.strip().splitlines()[-1]))
        # the install step (every kernel `prepare` makes ready, the LMS2xx parser's too)
        step = [sys.executable, "-m", "workbench.app.kernels"]
        subprocess.run(step, capture_output=True, text=True, env=env, check=True)
        log = save_range_log(Path(cache) / "drive.npz", drive_block(200))
        args = ["map", "-i", str(log), "-o", str(Path(cache) / "run")]
        started = time.time()
        proc = subprocess.run(
            [sys.executable, "-c", _FIRST_SCAN, *args],
            capture_output=True, text=True, env=env, check=True,
        )  # fmt: skip
        first = next(line for line in proc.stdout.splitlines() if line.startswith("FIRST"))
        out.append(float(first.split()[1]) - started)
    return out[0], out[1], out[2]


def bench(quick: bool = False) -> list[dict[str, Any]]:
    import os

    repeats = 5
    n_scans = 300 if quick else 1500
    block = drive_block(n_scans)
    scans = list(block)
    mount = Mount()
    rows = []
    cold, cached, first = compile_seconds()
    rows.append(
        _row(
            "maps kernels: compile (first call, then cached)",
            cold,
            "s",
            None,
            1,
            f"numba, cache=True (the maps' kernels and the streaming DAF's): {cold:.1f} s "
            "compiling in a fresh process with an empty cache (make install does it once: "
            f"python -m workbench.app.kernels), {cached:.2f} s loading the cache in the next; "
            "excluded from every rate below",
        )
    )
    rows.append(
        _row(
            "first workbench map after the install: set-up before its first scan",
            first,
            "s",
            None,
            1,
            "wall clock from starting `workbench map -i LOG` (a fresh process, the cache the "
            "install step wrote) to its first MapPipeline.push: interpreter, imports, the "
            "kernels loaded (target <= 2 s)",
        )
    )

    def offline(kernels: bool, config: MapConfig | None = None):
        def run() -> None:
            pipe = MapPipeline(None, config, DAF, kernels=kernels)
            pipe.push(block)
            pipe.finish()

        return run

    def live(kernels: bool):
        def run() -> None:
            pipe = MapPipeline(None, None, DAF, kernels=kernels)
            for scan in scans:
                pipe.push(scan)
            pipe.finish()

        return run

    coarse = MapConfig(terrain=TerrainConfig(update_period=0.2))
    fns = {
        "offline": offline(True),
        "live": live(True),
        "coarse": offline(True, coarse),
        "numpy offline": offline(False),
        "numpy live": live(False),
        "user numpy": lambda: user_numpy_map(block, mount),
        "user open3d": lambda: user_open3d_map(block, mount),
        "user open3d batched": lambda: user_open3d_map(block, mount, batched=True),
        "floor": lambda: numpy_floor(block, mount),
    }
    sec, loads = measure_interleaved(fns, repeats)
    rate = {name: n_scans / s for name, s in sec.items()}
    load_note = "load " + ", ".join(f"{v[0]:.1f}" for v in loads)

    def vs(name: str) -> dict[str, float]:
        return {
            "user numpy": rate[name] / rate["user numpy"],
            "Open3D + numpy": rate[name] / rate["user open3d"],
            "Open3D + numpy, batched 4x4": rate[name] / rate["user open3d batched"],
            "numpy floor": rate[name] / rate["floor"],
        }

    def ratios(name: str) -> str:
        return ", ".join(f"{v:.2f}× {k}" for k, v in vs(name).items())

    described = [
        ("offline", "maps end to end, offline (DAF + geometry + maps)",
         f"{n_scans} scans of 361 beams as one block: DAF, per-beam deskew, eq. (7), (12), (13) "
         "every 0.04 s of data, final analysis; compiled kernels"),
        ("live", "maps end to end, live (one scan per push)",
         f"the same log pushed scan by scan, the same map bit for bit; "
         f"{rate['live'] / rate['offline']:.2f}× offline (target >= 2/3)"),
        ("coarse", "maps end to end, offline, terrain every 0.2 s",
         "update_period = 0.2 s (5 Hz map updates) instead of 0.04 s"),
        ("numpy offline", "maps end to end, offline, numpy reference path",
         "MapPipeline(kernels=False): the lexsort, tick replay, neighbour index and closed-form "
         "memory the kernels replace (WORKBENCH_MAPS_KERNELS=0)"),
        ("numpy live", "maps end to end, live, numpy reference path",
         f"kernels=False, one scan per push; {rate['numpy live'] / rate['numpy offline']:.2f}× "
         "its offline"),
        ("user numpy", "user's plain numpy map (transform all, max-grid, Sobel, threshold)",
         "eq. (1)–(5) broadcast per scan (no deskew, no filter), np.maximum.at grid, "
         "scipy Sobel, > 4 cm"),
        ("user open3d", "user's Open3D transform per scan + numpy grid and Sobel",
         "per scan: pose_matrix · tilt_to_robot_matrix, a PointCloud of the scan plane, "
         "transform, np.asarray; then the same grid and Sobel"),
        ("user open3d batched", "user's Open3D transform per scan, 4x4s batched, + numpy grid",
         "as above with every scan's 4x4 computed at once before the loop (a tuned user)"),
        ("floor", "bare numpy passes over the same arrays (a floor for numpy)",
         "coefficients per scan x per beam, 3 multiply-adds, cell index, one scatter "
         "(no max), one 3x3 filter: less than any map"),
    ]  # fmt: skip
    for key, name, note in described:
        row = _row(
            name,
            rate[key],
            "scans/s",
            rate[key] * BEAMS,
            repeats,
            f"{note}; {ratios(key)}; {load_note}",
        )
        row["vs"] = vs(key)
        row["load_average"] = loads
        rows.append(row)

    from workbench.filters import apply_chain
    from workbench.geometry import scan_to_world

    def height_map_only() -> None:
        keep = apply_chain(block, DAF, mount=mount)
        hm = HeightMap()
        for a in range(0, n_scans, 256):
            part = block.scans(slice(a, a + 256))
            xyz = scan_to_world(part, mount)
            ok = keep[a : a + 256] & np.isfinite(part.ranges)
            hm.add_points(xyz[ok], part.beam_times()[ok])

    sec1, _ = measure(height_map_only, repeats=repeats)
    rows.append(
        _row(
            "DAF + geometry + height map (no terrain, numpy)",
            n_scans / sec1,
            "scans/s",
            n_scans * BEAMS / sec1,
            repeats,
            "DAF batch, scan_to_world and HeightMap.add_points in blocks of 256 scans; "
            f"load {os.getloadavg()[0]:.1f}",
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

        sec1, _ = measure(add, repeats=repeats)
        rows.append(
            _row(
                f"height map add_points ({aggregate})",
                n_pts / sec1,
                "points/s",
                n_pts / sec1,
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
            f"height map + obstacle memory tiles + the pipeline's ring buffers and scratch after "
            f"each sixth of the drive (circle of 4 m "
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
