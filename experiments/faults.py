"""The fault campaign (issue 17, item 6): inject the faults of the issue's table and count what
survived and what was lost, through the code a user runs.

    python -m experiments.faults [--quick] [--out runs/faults/faults.json]   (make faults)

Rows:
- **garbling 0.9 % / 5 %**: 10⁵ LMS291 B0 telegrams (a smooth room profile with noise, real-time
  indices) corrupted by the virtual device's own fault injector (bit flips, lost and stray
  bytes, 2–8 byte bursts) and fed in random chunks through the client's parser and scan
  assembler. Survived: every intact scan delivered and every corrupted one held back. Lost:
  an intact scan missing, or a corrupted one delivered (its CRC matched: the CRC's blind spots).
- **kill -9 of record**: `workbench record` from the virtual LMS291 (real time, 75 Hz), killed at
  a random moment, then `workbench replay`. Survived: the recording replays. Lost: it does not,
  or more than 1 s of scans before the kill is missing (host receive times).
- **kill -9 of export / map**: `workbench export CLOUD --method poisson`, `export RUN --format
  all`, `workbench map --force` over an existing run, killed at a random moment. Survived: no file
  under a final name unless complete (the run directory entirely one run's: its hashes match),
  and the next run cleans up. Lost: a partial or mixed output.
- **bit flips in recordings**: one random bit flipped in an MCAP recording of several chunks,
  then `workbench replay`. Survived: replay exits 0 or 2 (a clear error) and keeps every scan
  outside the damaged chunk. Lost: the scans beyond the damaged chunk that replay dropped.
- **hostile input** (a second table): mutated files of every format the workbench reads
  (truncations, byte flips, inflated header counts, TOML values of the wrong type) through the
  reader each command calls (`experiments/fuzz.py`): cases, results, clear errors naming the
  file, tracebacks, hangs, signals (each must be 0) and peak memory, per format.
- **telegram fuzzer**: random bytes and mutated telegrams into the parser and the decoder for
  `--fuzz-seconds` (60). Crashes: any exception other than the driver's typed errors, or a
  buffer beyond one frame. CRC-passing mutations are counted (what the CRC lets through).

Every command runs as a subprocess of this interpreter (`python -m workbench.app.cli`), so the
campaign measures whatever the tree has. The table is printed and written as JSON.
"""

from __future__ import annotations

import argparse
import json
import os
import signal
import subprocess
import sys
import tempfile
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
SCAN_PERIOD = 1 / 75  # LMS291 at 0.5°: 361 values per scan, 75 scans/s in 1° interlace


@dataclass
class Row:
    fault: str
    injected: int = 0
    survived: int = 0
    lost: int = 0
    crashes: int = 0
    note: str = ""
    details: dict[str, Any] = field(default_factory=dict)


# --- helpers ----------------------------------------------------------------------------------


def _env() -> dict[str, str]:
    path = os.environ.get("PYTHONPATH", "")
    return {**os.environ, "PYTHONPATH": f"{ROOT}{os.pathsep}{path}" if path else str(ROOT)}


def _workbench(*argv: str, **kw: Any) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-m", "workbench.app.cli", "-q", *argv],
        env=_env(),
        stdout=kw.pop("stdout", subprocess.DEVNULL),
        stderr=kw.pop("stderr", subprocess.PIPE),
        text=True,
        **kw,
    )


def _run(*argv: str, timeout: float = 600) -> tuple[int, str]:
    proc = _workbench(*argv)
    try:
        _, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        proc.kill()
        _, err = proc.communicate()
        return -9, f"timeout after {timeout} s"
    return proc.returncode, err or ""


def _crashed(rc: int, err: str) -> bool:
    """A traceback, a signal, or an exit status other than 0 (done) and 2 (a clear error)."""
    return rc not in (0, 2) or "Traceback" in err


def _profile(n_scans: int, seed: int) -> np.ndarray:
    """(n_scans, 361) cm words of a room seen by an LMS291: smooth walls, a box, noise."""
    gen = np.random.default_rng(seed)
    ang = np.deg2rad(np.linspace(-90, 90, 361))
    base = 400 + 150 * np.cos(2 * ang) + 60 * (np.abs(ang - 0.3) < 0.1)
    return np.clip(np.round(base + gen.normal(0, 1.5, (n_scans, 361))), 1, 8000).astype(np.uint16)


# --- garbling ---------------------------------------------------------------------------------


@dataclass
class _Counters:
    garbled: int = 0
    truncated: int = 0
    noise_bursts: int = 0
    naks_sent: int = 0
    injected_naks: int = 0


def garbling(rate: float, n: int, seed: int) -> Row:
    """`n` telegrams garbled at `rate` through the device's injector, parser and assembler."""
    from drivers.lms2xx import protocol as P
    from drivers.lms2xx.assembler import ScanAssembler
    from drivers.lms2xx.faults import FaultInjector

    words = _profile(n, seed)
    counts = _Counters()
    inject = FaultInjector(counts, seed=seed, garble_rate=rate)
    parser = P.TelegramParser(events=False)
    assembler = ScanAssembler(scan_index_origin=0)
    gen = np.random.default_rng([seed, 2])
    delivered: dict[int, bool] = {}  # scan index -> its words are the ones sent
    crashes = 0
    pending = bytearray()

    def drain(data: bytes) -> None:
        nonlocal crashes
        try:
            tels = parser.feed(data)
        except Exception:  # the parser raises nothing, whatever arrives
            crashes += 1
            return
        for tel in tels:
            if not isinstance(tel, P.Telegram) or tel.command != P.Reply.MEASUREMENT:
                continue
            try:
                block = assembler.push(tel, host_time=0.0)
            except Exception:
                crashes += 1
                continue
            if block is None:
                continue
            idx = int(block.meta["scan_index"])
            ok = 0 <= idx < n and np.array_equal(block.codes[0], words[idx])
            delivered[idx] = delivered.get(idx, True) and ok

    for i in range(n):
        tel = P.encode_measurement(words[i], scan_index=i, telegram_index=i)
        pending += inject.corrupt(tel, i)
        if len(pending) > 16384 or i == n - 1:  # the UART's reads: random chunk sizes
            data = bytes(pending)
            pending.clear()
            cuts = np.sort(gen.integers(0, len(data), 4))
            for a, b in zip([0, *cuts], [*cuts, len(data)], strict=True):
                drain(data[a:b])
    try:
        parser.flush()
    except Exception:
        crashes += 1
    bad = set(inject.garbled_scans)
    intact = n - len(bad)
    wrong = sum(1 for idx, ok in delivered.items() if not ok)
    passed = sum(1 for idx in bad if delivered.get(idx))  # corrupted, delivered, words right
    missing = sum(1 for i in range(n) if i not in bad and i not in delivered)
    held_back = sum(1 for idx in bad if idx not in delivered)
    return Row(
        fault=f"garbling {100 * rate:g} % of {n} telegrams",
        injected=len(bad),
        survived=held_back + passed + (intact - missing),
        lost=missing + wrong,
        crashes=crashes,
        note=f"{wrong} corrupted scans delivered (CRC passed), {missing} intact scans missing",
        details={
            "telegrams": n,
            "garbled": len(bad),
            "held_back": held_back,
            "corrupted_but_words_intact": passed,
            "corrupted_delivered": wrong,
            "intact_missing": missing,
            "rejected_by_assembler": int(assembler.counters.rejected),
            "parser": parser.counters.as_dict(),
        },
    )


# --- kill -9 ----------------------------------------------------------------------------------


def kill_record(trials: int, seed: int, work: Path) -> Row:
    """`workbench record` from the virtual LMS291 (on a pty, paced at 75 Hz), kill -9 at a
    random moment, `workbench replay`; the gap is the kill time minus the host receive time of
    the last scan replayed."""
    from drivers.lms2xx.serve import VirtualLMS291
    from drivers.recording import read_recording

    gen = np.random.default_rng(seed)
    row = Row(fault=f"kill -9 of record ({trials}x)")
    worst, scans = 0.0, []
    with VirtualLMS291(paced=True, seed=seed) as dev:
        path = dev.serve_pty()
        for k in range(trials):
            out = work / f"rec{k}.mcap"
            argv = ("record", "--port", path, "--baud", "500000", "--out", str(out))
            proc = _workbench(*argv, "--count", "1000000")
            time.sleep(float(gen.uniform(4.0, 9.0)))
            killed_at = time.time()
            proc.send_signal(signal.SIGKILL)
            proc.wait()
            row.injected += 1
            rc, err = _run("replay", str(out), "--out", str(work / f"rec{k}.npz"))
            row.crashes += _crashed(rc, err)
            if rc != 0:
                row.lost += 1
                row.details.setdefault("failed", []).append(err.strip()[-200:])
                continue
            blocks = list(read_recording(out))
            scans.append(sum(b.n_scans for b in blocks))
            gap = killed_at - max(float(b.meta.get("host_time", 0.0)) for b in blocks)
            worst = max(worst, gap)
            if gap > 1.0 + 0.25:  # the 1 s flush, and the time it takes a kill to land
                row.lost += 1
            else:
                row.survived += 1
    row.details.update({"worst_gap_s": round(worst, 3), "scans_replayed": scans})
    row.note = f"worst gap before the kill {worst:.2f} s (bound 1 s); scans replayed {scans}"
    return row


def _complete_or_absent(path: Path) -> bool:
    """A file under a final name is complete (it loads); absent is fine too."""
    if not path.exists():
        return True
    from workbench.io.registry import load

    try:
        load(path)
    except Exception:
        return False
    return True


def _one_run(run_dir: Path) -> bool:
    """A run directory is entirely one run's: every hash in its manifest matches."""
    from workbench.io.manifest import file_sha256

    try:
        manifest = json.loads((run_dir / "manifest.json").read_text())
        return all(
            file_sha256(run_dir / rel) == info["sha256"]
            for rel, info in manifest["outputs"].items()
        )
    except (OSError, ValueError, KeyError, TypeError):
        return False


def _leftovers(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if ".staging-" in p.name or ".tmp" in p.name)


def kill_outputs(trials: int, seed: int, work: Path) -> list[Row]:
    """kill -9 of `export --method poisson`, `export --format all` and `map --force`."""
    gen = np.random.default_rng(seed)
    drive = work / "drive"  # a short simulated drive of the yard: scans.npz and cloud.ply
    rc, err = _run("drive", "--seconds", "8", "--via", "inprocess", "--no-map", "--out", str(drive))
    if rc != 0:
        return [Row(fault="kill -9 of map/export", crashes=1, note=f"setup failed: {err[-200:]}")]
    log, cloud = drive / "scans.npz", drive / "cloud.ply"
    run = work / "run"
    rc, err = _run("map", "-i", str(log), "-o", str(run), "--filter", "none")
    if rc != 0:
        return [Row(fault="kill -9 of map/export", crashes=1, note=f"setup failed: {err[-200:]}")]
    rows = []
    cases = {
        "export --method poisson": lambda k: (
            ["export", str(cloud), "--method", "poisson", "--out", str(work / f"mesh{k}.ply")],
            lambda: _complete_or_absent(work / f"mesh{k}.ply"),
            work,
        ),
        "export --format all": lambda k: (
            ["export", str(run), "--format", "all", "--out", str(work / f"bundle{k}")],
            lambda: not (work / f"bundle{k}").exists() or _one_run(work / f"bundle{k}"),
            work,
        ),
        "map --force": lambda k: (
            ["map", "-i", str(log), "-o", str(run), "--filter", "none", "--force"],
            lambda: _one_run(run),
            work,
        ),
    }
    for name, case in cases.items():
        row = Row(fault=f"kill -9 of {name} ({trials}x)")
        landed = 0
        argv, _, _ = case("-clean")  # how long one run takes, start-up included
        start = time.perf_counter()
        _run(*argv)
        duration = time.perf_counter() - start
        for k in range(trials):
            argv, check, folder = case(k)
            proc = _workbench(*argv)
            try:  # anywhere from the imports to the rename into place
                proc.wait(timeout=float(gen.uniform(0.2, 1.0)) * duration)
            except subprocess.TimeoutExpired:
                proc.send_signal(signal.SIGKILL)
                proc.wait()
                landed += 1
            row.injected += 1
            ok = check()
            # the next run into the same place works and cleans what the killed one left
            rerun = [a for a in argv if a != "--force"] + ["--force"]
            rc, err = _run(*rerun)
            if _crashed(rc, err):
                row.crashes += 1
            ok = ok and rc == 0 and check() and not _leftovers(folder)
            row.survived += ok
            row.lost += not ok
        row.details = {
            "kills_mid_run": landed,
            "finished_first": trials - landed,
            "run_seconds": round(duration, 2),
        }
        row.note = (
            f"{landed} kills within a {duration:.0f} s run; no partial or mixed output under "
            "a final name; the next run cleans up"
        )
        rows.append(row)
    return rows


# --- bit flips --------------------------------------------------------------------------------


def bitflips(trials: int, seed: int, work: Path) -> Row:
    """One random bit flipped in an MCAP recording of several chunks, then replay."""
    from drivers.recording import Recorder, read_recording
    from workbench.scan import ScanBlock

    gen = np.random.default_rng(seed)
    words = _profile(600, seed)
    clean = work / "clean.mcap"
    ang = np.deg2rad(np.linspace(-90, 90, 361))
    with Recorder(clean, chunk_size=16 * 1024, joint_states=False) as rec:
        for i in range(words.shape[0]):
            rec.write(
                ScanBlock(
                    t=np.array([i * SCAN_PERIOD]),
                    ranges=words[i : i + 1] / 100.0,
                    angles=ang,
                    pan=np.zeros(1),
                    tilt=np.zeros(1),
                    meta={"host_time": 1e9 + i * SCAN_PERIOD},
                )
            )
    total = sum(b.n_scans for b in read_recording(clean))
    data = clean.read_bytes()
    row = Row(fault=f"one bit flipped in a recording ({trials}x)")
    recovered = []
    for k in range(trials):
        pos = int(gen.integers(len(data)))
        flipped = bytearray(data)
        flipped[pos] ^= 1 << int(gen.integers(8))
        bad = work / f"flip{k}.mcap"
        bad.write_bytes(bytes(flipped))
        rc, err = _run("replay", str(bad), "--out", str(work / f"flip{k}.npz"))
        row.injected += 1
        row.crashes += _crashed(rc, err)
        got = 0
        if rc == 0:
            from workbench.rangelog import load_range_log

            got = load_range_log(work / f"flip{k}.npz").n_scans
        recovered.append(got)
        # one 16 kB chunk holds about 40 scans: losing more than two chunks' worth is a loss
        if got >= total - 80:
            row.survived += 1
        else:
            row.lost += 1
    row.details = {"scans": total, "bytes": len(data), "recovered": recovered}
    row.note = (
        f"{total} scans in {len(data)} bytes; recovered min {min(recovered)}, "
        f"median {int(np.median(recovered))}"
    )
    return row


# --- fuzzer -----------------------------------------------------------------------------------


def fuzz(seconds: float, seed: int) -> Row:
    """Random bytes and mutated telegrams into the parser and the decoder for `seconds`."""
    from drivers.lms2xx import protocol as P
    from drivers.lms2xx.errors import DriverError

    gen = np.random.default_rng(seed)
    words = _profile(64, seed)
    good = [P.encode_measurement(w, scan_index=i, telegram_index=i) for i, w in enumerate(words)]
    originals = set(good)
    parser = P.TelegramParser(events=True)
    row = Row(fault=f"telegram fuzzer ({seconds:g} s)")
    crc_passed = decoded = 0
    worst_buffer = 0
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        for _ in range(200):
            kind = int(gen.integers(3))
            if kind == 0:
                data = gen.integers(0, 256, int(gen.integers(1, 2000)), dtype=np.uint8).tobytes()
            else:
                b = bytearray(good[int(gen.integers(len(good)))])
                for _ in range(int(gen.integers(1, 4))):
                    pos = int(gen.integers(len(b)))
                    if kind == 1:
                        b[pos] ^= 1 << int(gen.integers(8))
                    else:
                        b[pos : pos + 2] = gen.integers(0, 256, 2, dtype=np.uint8).tobytes()
                data = bytes(b)
            row.injected += 1
            try:
                items = parser.feed(data)
                worst_buffer = max(worst_buffer, parser.buffered)
                for tel in items:
                    if not isinstance(tel, P.Telegram):
                        continue
                    if kind and tel.raw not in originals:
                        crc_passed += 1
                    if tel.command == P.Reply.MEASUREMENT:
                        try:
                            P.decode_measurement(tel)
                            decoded += 1
                        except DriverError:
                            pass
                row.survived += 1
            except DriverError:
                row.survived += 1
            except Exception as exc:  # an untyped exception is a crash
                row.crashes += 1
                row.details.setdefault("examples", []).append(repr(exc)[:200])
            if worst_buffer > P.MAX_FRAME:
                row.crashes += 1
    parser.flush()
    row.details.update(
        {"crc_passing_mutations": crc_passed, "decoded": decoded, "max_buffer": worst_buffer}
    )
    row.note = (
        f"{crc_passed} mutated frames passed the CRC; buffer at most {worst_buffer} bytes "
        f"(one frame: {P.MAX_FRAME})"
    )
    return row


# --- the campaign -----------------------------------------------------------------------------


def campaign(
    *, quick: bool = False, seed: int = 0, fuzz_seconds: float | None = None, work: Path
) -> list[Row]:
    n = 2_000 if quick else 100_000
    kills = 2 if quick else 6
    rows = [garbling(0.009, n, seed), garbling(0.05, n, seed + 1)]
    rows.append(kill_record(1 if quick else 6, seed, work))
    rows += kill_outputs(kills, seed, work)
    rows.append(bitflips(4 if quick else 30, seed, work))
    rows.append(fuzz(fuzz_seconds if fuzz_seconds is not None else (3.0 if quick else 60.0), seed))
    return rows


def reader_campaign(cases: int, seed: int, work: Path) -> list[Any]:
    """Hostile input (issue 26): `cases` mutations (truncations, byte flips, inflated counts,
    TOML values of the wrong type) of seeds of every format through the reader a command calls:
    cases, results, clear errors naming the file, tracebacks, hangs, signals, peak memory."""
    from experiments.fuzz import campaign as fuzz_campaign

    return fuzz_campaign(cases=cases, seed=seed + 26, work=work)


def format_table(rows: list[Row]) -> str:
    head = f"{'fault':44s} {'injected':>9s} {'survived':>9s} {'lost':>6s} {'crashes':>8s}  note"
    lines = [head, "-" * len(head)]
    for r in rows:
        lines.append(
            f"{r.fault:44s} {r.injected:9d} {r.survived:9d} {r.lost:6d} {r.crashes:8d}  {r.note}"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(
        prog="python -m experiments.faults", description=__doc__.split("\n\n")[0]
    )
    p.add_argument("--quick", action="store_true", help="small counts (a smoke run, ~1 min)")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--fuzz-seconds", type=float, default=None, help="fuzzer time (default 60)")
    p.add_argument(
        "--out", type=Path, default=Path("runs/faults/faults.json"), help="JSON table to write"
    )
    p.add_argument("--force", action="store_true", help="replace --out if it exists")
    p.add_argument(
        "--reader-cases",
        type=int,
        default=None,
        help="mutated inputs per reader format (default 1000, --quick 100)",
    )
    args = p.parse_args(argv)
    if args.reader_cases is None:
        args.reader_cases = 100 if args.quick else 1000
    from workbench.atomic import write_text_atomic
    from workbench.io.rundirs import OutputExistsError, check_file

    try:
        check_file(args.out, force=args.force)
    except OutputExistsError as err:
        print(f"faults: error: {err}", file=sys.stderr)
        return 2
    start = time.perf_counter()
    with tempfile.TemporaryDirectory(prefix="faults-") as tmp:
        rows = campaign(
            quick=args.quick, seed=args.seed, fuzz_seconds=args.fuzz_seconds, work=Path(tmp)
        )
        readers = reader_campaign(args.reader_cases, args.seed, Path(tmp) / "readers")
    table = format_table(rows)
    print(table)
    from experiments import fuzz as reader_fuzz

    print("\nhostile input: mutated files through every reader (experiments/fuzz.py)")
    print(reader_fuzz.format_table(readers))
    lost, crashes = sum(r.lost for r in rows), sum(r.crashes for r in rows)
    bad = sum(r.traceback + r.hang + r.signal + r.unclear for r in readers)
    print(
        f"\n{len(rows)} fault kinds in {time.perf_counter() - start:.0f} s: {lost} lost, {crashes} crashes; "
        f"{sum(r.cases for r in readers)} mutated inputs: {bad} tracebacks, hangs, signals or errors not naming the file"
    )
    doc = {
        "rows": [asdict(r) for r in rows],
        "readers": [asdict(r) for r in readers],
        "lost": lost,
        "crashes": crashes,
        "reader_failures": bad,
        "quick": args.quick,
    }
    write_text_atomic(args.out, json.dumps(doc, indent=2, default=str) + "\n")
    print(f"{args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
