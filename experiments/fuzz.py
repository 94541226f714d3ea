"""The reader fuzzer (issue 26, items 1-5): seeds of every format the workbench reads, mutated
(truncations, byte flips, inflated header counts), each fed to the reader a user's command calls.

    python -m experiments.fuzz [--cases 300] [--seed 26] [--formats pcd,las,...] [--out FILE]

Every outcome is counted as one of: a **result** (the reader returned), a **clear error** (a
`WorkbenchError` whose message names the file), an **unclear error** (a `WorkbenchError` that
does not name the file), a **traceback** (any other exception: a bug), a **hang** (no answer
within `--case-timeout` seconds) or a **signal** (the process died: SIGABRT, SIGSEGV). The cases
of one format run in one worker process (`--worker`), which reports each case as a JSON line;
a hang or a death is pinned on the case that started last, and a new worker resumes after it.
The worker's address space is capped (`--memory-mb`), so a reader that would allocate from a
lying header fails (a traceback, MemoryError) instead of taking the machine. `make faults` runs
this with more cases; tests/e2e/test_fuzz_readers.py with a few hundred per format.
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import selectors
import subprocess
import sys
import tempfile
import time
import traceback
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
OUTCOMES = ("result", "clear", "unclear", "traceback", "hang", "signal")


# -- seeds ---------------------------------------------------------------------------------------
def _block(n_scans: int = 6, n_beams: int = 91, seed: int = 0) -> Any:
    from workbench.scan import ScanBlock

    gen = np.random.default_rng(seed)
    return ScanBlock(
        t=np.arange(n_scans) / 37.5,
        ranges=gen.uniform(0.5, 20.0, (n_scans, n_beams)),
        angles=np.deg2rad(np.linspace(-90.0, 90.0, n_beams)),
        pan=np.zeros(n_scans),
        tilt=np.deg2rad(np.linspace(-45, -40, n_scans)),
        meta={"sensor": "fuzz"},
    )


def _cloud(n: int = 200, seed: int = 0) -> dict[str, np.ndarray]:
    gen = np.random.default_rng(seed)
    return {
        "x": gen.uniform(-5, 5, n),
        "y": gen.uniform(-5, 5, n),
        "z": gen.uniform(0, 2, n),
        "time": np.linspace(0.0, 1.0, n),
        "intensity": gen.integers(0, 255, n).astype(np.uint16),
        "red": gen.integers(0, 255, n).astype(np.uint8),
        "green": gen.integers(0, 255, n).astype(np.uint8),
        "blue": gen.integers(0, 255, n).astype(np.uint8),
    }


def _seed_clouds(d: Path) -> dict[str, list[Path]]:
    from workbench.io.cloud_readers import write_e57
    from workbench.io.las import write_las
    from workbench.io.pcd import write_pcd
    from workbench.io.ply import write_ply

    cloud = _cloud()
    out: dict[str, list[Path]] = {"pcd": [], "ply": [], "las": [], "laz": [], "e57": [], "xyz": []}
    for data in ("ascii", "binary", "binary_compressed"):
        out["pcd"].append(write_pcd(d / f"seed-{data}.pcd", cloud, data=data))
    out["ply"].append(write_ply(d / "seed.ply", cloud))
    ascii_ply = d / "seed-ascii.ply"
    ascii_ply.write_text(
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
        "property float z\nend_header\n0 0 0\n1 0 0\n0 1 1\n"
    )
    out["ply"].append(ascii_ply)
    out["las"].append(write_las(d / "seed.las", cloud))
    out["laz"].append(write_las(d / "seed.laz", cloud))
    out["e57"].append(write_e57(d / "seed.e57", cloud))
    xyz = d / "seed.xyz"
    np.savetxt(xyz, np.column_stack([cloud["x"], cloud["y"], cloud["z"]])[:40], fmt="%.4f")
    csv = d / "seed.csv"
    csv.write_text(
        "x[m],y[m],z[m],time\n" + "".join(f"{k},{k / 2},{k / 3},{k}\n" for k in range(30))
    )
    out["xyz"] += [xyz, csv]
    return out


def _seed_recordings(d: Path) -> dict[str, list[Path]]:
    from drivers.importers import save_3dtk_scan
    from drivers.recording.writer import Recorder
    from workbench.rangelog import save_range_log

    block = _block()
    out: dict[str, list[Path]] = {}
    out["npz"] = [save_range_log(d / "seed.npz", block)]
    out["npz"].append(save_range_log(d / "seed-stored.npz", block, compress=False))
    mcap = d / "seed.mcap"
    with Recorder(mcap, chunk_size=4096) as rec:
        for k in range(block.n_scans):
            rec.write(block.scans(slice(k, k + 1)))
    out["mcap"] = [mcap]
    out["3dtk"] = [save_3dtk_scan(d / "scan000.3d", block)]
    carmen = d / "seed.log"
    lines = []
    for k in range(5):
        ranges = " ".join(f"{1 + 0.01 * j:.2f}" for j in range(181))
        lines.append(
            f"FLASER 181 {ranges} 0 0 0 0 0 0 {100 + 0.1 * k:.3f} host {100 + 0.1 * k:.3f}"
        )
    carmen.write_text("\n".join(lines) + "\n")
    out["carmen"] = [carmen]
    return out


def _seed_maps(d: Path) -> dict[str, list[Path]]:
    from workbench.io.mapfile import save_map
    from workbench.maps.layers import MapLayers

    gen = np.random.default_rng(3)
    layers = MapLayers(
        origin=np.array([-2.0, -3.0]),
        cell=0.1,
        quantum=0.01,
        layers={"height": gen.normal(0, 0.1, (12, 9)).astype(np.float32)},
        obstacles=[],
        meta={"source": "fuzz"},
    )
    return {"map": [save_map(d / "seed.map.npz", layers)]}


def _seed_bags(d: Path) -> dict[str, list[Path]]:
    from rosbags.typesys import Stores, get_typestore

    out: dict[str, list[Path]] = {"bag": []}
    for ros1 in (True, False):
        ts = get_typestore(Stores.ROS1_NOETIC if ros1 else Stores.ROS2_HUMBLE)
        T = ts.types["builtin_interfaces/msg/Time"]
        H = ts.types["std_msgs/msg/Header"]
        LS = ts.types["sensor_msgs/msg/LaserScan"]
        if ros1:
            from rosbags.rosbag1 import Writer

            path = d / "seed.bag"
            writer, ser = Writer(path), ts.serialize_ros1
        else:
            from rosbags.rosbag2 import Writer

            path = d / "seed_ros2"
            writer, ser = Writer(path, version=8), ts.serialize_cdr
        with writer:
            c = writer.add_connection("/scan", "sensor_msgs/msg/LaserScan", typestore=ts)
            for k in range(4):
                t = 100.0 + 0.1 * k
                stamp = T(sec=int(t), nanosec=round((t % 1) * 1e9))
                head = H(seq=0, stamp=stamp, frame_id="l") if ros1 else H(stamp=stamp, frame_id="l")
                msg = LS(
                    header=head, angle_min=-1.5, angle_max=1.5, angle_increment=0.1,
                    time_increment=1e-4, scan_time=0.02, range_min=0.1, range_max=80.0,
                    ranges=np.linspace(1, 2, 31).astype(np.float32), intensities=np.zeros(0, np.float32),
                )  # fmt: skip
                writer.write(c, int(t * 1e9), ser(msg, "sensor_msgs/msg/LaserScan"))
        if ros1:
            out["bag"].append(path)
        else:
            out["bag"] += sorted(path.glob("*.db3"))
    return out


def _seed_toml(d: Path) -> dict[str, list[Path]]:
    out = []
    for name in ("filters/paper-static.toml", "robot/morcs1.toml", "scenes/room.toml"):
        src = ROOT / "configs" / name
        dst = d / f"seed-{src.parent.name}-{src.name}"
        dst.write_bytes(src.read_bytes())
        out.append(dst)
    return {"toml": out}


SEEDERS = (_seed_clouds, _seed_recordings, _seed_maps, _seed_bags, _seed_toml)


def make_seeds(d: Path) -> dict[str, list[Path]]:
    seeds: dict[str, list[Path]] = {}
    for seeder in SEEDERS:
        seeds.update(seeder(d))
    return seeds


# -- the readers a command calls -------------------------------------------------------------------
def _read_toml_kind(path: Path) -> Any:
    if "filters" in path.name:
        from workbench.filters.chainfiles import load_chain

        return load_chain(path)
    if "robot" in path.name:
        from drivers.robot_config import load_robot_config

        return load_robot_config(path)
    from drivers.sim.scene import load_scene

    return load_scene(path)


def _reader(kind: str) -> Callable[[Path], Any]:
    if kind in ("pcd", "ply", "las", "laz", "e57", "xyz"):
        from workbench.io.cloud_readers import read_cloud

        return read_cloud
    if kind in ("npz", "mcap", "bag"):
        from drivers.recording.reader import read_recording

        return lambda p: sum(b.n_scans for b in read_recording(p))
    if kind == "map":
        from workbench.io.mapfile import load_map

        return load_map
    if kind == "3dtk":
        from drivers.importers import load_3dtk_scan

        return lambda p: load_3dtk_scan(p, pose=False)
    if kind == "carmen":
        from drivers.importers import load_carmen_log

        return load_carmen_log
    if kind == "toml":
        return _read_toml_kind
    msg = f"unknown format {kind!r}"
    raise KeyError(msg)


# -- mutations -------------------------------------------------------------------------------------
_NUMBER = __import__("re").compile(rb"(?<![0-9.])[0-9]{1,9}(?![0-9.])")


_ASSIGNMENT = __import__("re").compile(rb"(?m)^[A-Za-z_][A-Za-z0-9_.]* *= *(.+)$")
_VALUES = (b'["a", 1]', b"{}", b"{ a = 1 }", b'"x"', b"1e400", b"-1", b"true", b"[]", b"nan", b"0")


def mutate(data: bytes, gen: np.random.Generator) -> tuple[str, bytes]:
    """One mutation of `data`: a truncation, 1-8 flipped bytes, an inflated or negative number
    in the text part of the header, or an inflated binary count (u32/u64 at a random offset)."""
    kind = int(gen.integers(0, 6))
    n = len(data)
    if kind == 5:  # a TOML value of another type (a list where a string goes: a dict key)
        values = list(_ASSIGNMENT.finditer(data))
        if values:
            m = values[int(gen.integers(0, len(values)))]
            new = _VALUES[int(gen.integers(0, len(_VALUES)))]
            label = f"value@{m.start(1)}={new.decode()}"
            return label, data[: m.start(1)] + new + data[m.end(1) :]
        kind = 1
    if n == 0 or kind == 0:
        cut = int(gen.integers(0, max(n, 1)))
        return f"truncate@{cut}", data[:cut]
    buf = bytearray(data)
    if kind == 1:
        spots = gen.integers(0, n, int(gen.integers(1, 9)))
        for at in spots:
            buf[at] = int(gen.integers(0, 256))
        return f"flip@{int(spots[0])}x{len(spots)}", bytes(buf)
    if kind == 2:
        head = data[: min(n, 4096)]
        numbers = list(_NUMBER.finditer(head))
        if numbers:
            m = numbers[int(gen.integers(0, len(numbers)))]
            new = [b"999999999999", b"-5", b"4294967295", b"0", b"inf", b"1e30"][
                int(gen.integers(0, 6))
            ]
            return f"number@{m.start()}={new.decode()}", data[: m.start()] + new + data[m.end() :]
    at = int(gen.integers(0, max(n - 8, 1)))
    width = 4 if kind == 3 else 8
    value = [2**31 - 1, 2**32 - 1, 2**63 - 1, 10**9][int(gen.integers(0, 4))]
    packed = (value % 2 ** (8 * width)).to_bytes(width, "little")
    buf[at : at + width] = packed[: len(buf) - at]
    return f"count@{at}={value}", bytes(buf)


def _mutated_path(seed: Path, work: Path, index: int) -> tuple[Path, Path]:
    """(the path the reader gets, the file that carries the mutation): a ROS 2 `.db3` keeps
    its directory's metadata.yaml beside it; every other format is one file."""
    case_dir = work / f"case{index:05d}"
    case_dir.mkdir(parents=True, exist_ok=True)
    target = case_dir / seed.name
    return target, target


# -- the worker: one process runs one format's cases -----------------------------------------------
def _names_file(message: str, path: Path) -> bool:
    return str(path) in message or path.name in message


def _classify(err: BaseException, path: Path) -> tuple[str, str]:
    from workbench.errors import WorkbenchError

    text = f"{type(err).__name__}: {err}"
    if isinstance(err, WorkbenchError):
        return ("clear" if _names_file(str(err), path) else "unclear"), text
    if isinstance(err, OSError) and err.filename is not None:
        return "clear", text  # the CLI prints an OSError carrying its file name as one line
    return "traceback", text


def worker(kind: str, seeds: list[Path], work: Path, cases: int, seed: int, start: int) -> None:
    report = os.fdopen(os.dup(1), "w")  # the reports; what libraries print goes to stderr
    os.dup2(2, 1)
    sys.stdout = sys.stderr
    read = _reader(kind)
    gen = np.random.default_rng([seed, sum(kind.encode())])
    plans = []
    for index in range(cases):
        src = seeds[index % len(seeds)]
        label, data = mutate(src.read_bytes(), gen)
        plans.append((index, src, label, data))
    for index, src, label, data in plans[start:]:
        path, carrier = _mutated_path(src, work, index)
        carrier.write_bytes(data)
        if src.suffix == ".db3":
            for extra in src.parent.glob("metadata.yaml"):
                (path.parent / extra.name).write_bytes(extra.read_bytes())
        print(
            json.dumps({"start": index, "seed": src.name, "mutation": label}),
            file=report,
            flush=True,
        )
        try:
            read(path)
        except BaseException as err:  # PanicException of lazrs is a BaseException
            outcome, text = _classify(err, path)
            detail = (
                text if outcome != "traceback" else f"{text} | " + traceback.format_exc(limit=-4)
            )
        else:
            outcome, detail = "result", ""
        rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        done = {"done": index, "outcome": outcome, "detail": detail[:600], "rss_kb": rss}
        print(json.dumps(done), file=report, flush=True)


# -- the driver ----------------------------------------------------------------------------------
@dataclass
class Counts:
    format: str
    cases: int = 0
    result: int = 0
    clear: int = 0
    unclear: int = 0
    traceback: int = 0
    hang: int = 0
    signal: int = 0
    peak_mb: float = 0.0
    examples: list[dict[str, str]] = field(default_factory=list)


def _limit_memory(mb: int) -> Callable[[], None]:
    def apply() -> None:
        limit = mb * 1024 * 1024
        resource.setrlimit(resource.RLIMIT_AS, (limit, limit))

    return apply


def run_format(
    kind: str,
    seeds: list[Path],
    work: Path,
    *,
    cases: int,
    seed: int,
    case_timeout: float,
    memory_mb: int,
) -> Counts:
    counts = Counts(kind)
    env = {
        **os.environ,
        "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")]),
    }
    start = 0
    while start < cases:
        argv = [sys.executable, "-m", "experiments.fuzz", "--worker", kind, "--work", str(work)]
        argv += ["--cases", str(cases), "--seed", str(seed), "--start", str(start)]
        argv += ["--seeds", json.dumps([str(s) for s in seeds])]
        proc = subprocess.Popen(
            argv,
            stdout=subprocess.PIPE,
            stderr=subprocess.DEVNULL,
            env=env,
            cwd=ROOT,
            preexec_fn=_limit_memory(memory_mb),
        )
        assert proc.stdout is not None
        sel = selectors.DefaultSelector()
        sel.register(proc.stdout, selectors.EVENT_READ)
        current: dict[str, Any] | None = None
        buffer = b""
        deadline = time.monotonic() + case_timeout * 4  # the worker's imports and seeds
        while True:
            left = deadline - time.monotonic()
            if left <= 0 or not sel.select(left):
                proc.kill()
                proc.wait()
                if current is None:  # no case started: the worker itself is broken
                    msg = f"the {kind} fuzz worker started no case within {case_timeout * 4:g} s"
                    raise RuntimeError(msg)
                counts.hang += 1
                counts.cases += 1
                counts.examples.append({"outcome": "hang", **current})
                start = current["start"] + 1
                break
            chunk = os.read(proc.stdout.fileno(), 65536)
            if not chunk:  # the worker ended
                code = proc.wait()
                if current is not None:  # died inside a case
                    counts.signal += 1
                    counts.cases += 1
                    counts.examples.append({"outcome": f"signal ({code})", **current})
                    start = current["start"] + 1
                else:
                    start = cases
                break
            buffer += chunk
            *lines, buffer = buffer.split(b"\n")
            for line in lines:
                rec = json.loads(line)
                if "start" in rec:
                    current = rec
                    deadline = time.monotonic() + case_timeout
                    continue
                assert current is not None
                counts.cases += 1
                outcome = rec["outcome"]
                setattr(counts, outcome, getattr(counts, outcome) + 1)
                counts.peak_mb = max(counts.peak_mb, rec["rss_kb"] / 1024)
                if outcome in ("traceback", "unclear"):
                    counts.examples.append({"outcome": outcome, **current, "detail": rec["detail"]})
                current = None
        sel.close()
        proc.stdout.close()
    return counts


def campaign(
    *,
    cases: int,
    seed: int,
    formats: list[str] | None = None,
    case_timeout: float = 60.0,
    memory_mb: int = 3072,
    work: Path | None = None,
) -> list[Counts]:
    with tempfile.TemporaryDirectory(prefix="fuzz-") as tmp:
        root = Path(work or tmp)
        seed_dir = root / "seeds"
        seed_dir.mkdir(parents=True, exist_ok=True)
        seeds = make_seeds(seed_dir)
        rows = []
        for kind in formats or list(seeds):
            rows.append(
                run_format(
                    kind,
                    seeds[kind],
                    root / kind,
                    cases=cases,
                    seed=seed,
                    case_timeout=case_timeout,
                    memory_mb=memory_mb,
                )
            )
        return rows


def format_table(rows: list[Counts]) -> str:
    head = f"{'format':8} {'cases':>6} {'results':>8} {'clear':>6} {'unclear':>8} {'tracebacks':>10} {'hangs':>6} {'signals':>8} {'peak MB':>8}"
    lines = [head, "-" * len(head)]
    for r in [*rows, _total(rows)]:
        lines.append(
            f"{r.format:8} {r.cases:6d} {r.result:8d} {r.clear:6d} {r.unclear:8d} "
            f"{r.traceback:10d} {r.hang:6d} {r.signal:8d} {r.peak_mb:8.0f}"
        )
    return "\n".join(lines)


def _total(rows: list[Counts]) -> Counts:
    total = Counts("all")
    for r in rows:
        for name in ("cases", *OUTCOMES):
            setattr(total, name, getattr(total, name) + getattr(r, name))
        total.peak_mb = max(total.peak_mb, r.peak_mb)
    return total


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cases", type=int, default=300, help="mutations per format")
    ap.add_argument("--seed", type=int, default=26)
    ap.add_argument("--formats", default="", help="comma-separated (default: all)")
    ap.add_argument("--case-timeout", type=float, default=60.0)
    ap.add_argument("--memory-mb", type=int, default=3072)
    ap.add_argument("--out", type=Path, default=None)
    ap.add_argument("--worker", default="", help=argparse.SUPPRESS)
    ap.add_argument("--work", type=Path, default=None, help=argparse.SUPPRESS)
    ap.add_argument("--start", type=int, default=0, help=argparse.SUPPRESS)
    ap.add_argument("--seeds", default="[]", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.worker:
        seeds = [Path(s) for s in json.loads(args.seeds)]
        worker(args.worker, seeds, args.work, args.cases, args.seed, args.start)
        return 0
    formats = [f for f in args.formats.split(",") if f] or None
    rows = campaign(
        cases=args.cases,
        seed=args.seed,
        formats=formats,
        case_timeout=args.case_timeout,
        memory_mb=args.memory_mb,
    )
    if args.out is not None:
        args.out.parent.mkdir(parents=True, exist_ok=True)
        args.out.write_text(json.dumps([asdict(r) for r in rows], indent=1))
    print(format_table(rows))
    for r in rows:
        for ex in r.examples[:5]:
            print(
                f"  {r.format}: {ex['outcome']} {ex['seed']} {ex['mutation']}: {ex.get('detail', '')[:300]}"
            )
    bad = sum(r.traceback + r.hang + r.signal + r.unclear for r in rows)
    return 1 if bad else 0


if __name__ == "__main__":
    sys.exit(main())
