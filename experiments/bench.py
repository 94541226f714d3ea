"""`make bench`: every throughput figure of the workbench in one table, against two yardsticks.

Discovers `experiments/bench_*.py` (each exposes `bench(quick=False) -> list[dict]`), runs them,
and measures in the same run Open3D's statistical outlier removal (nb_neighbors=20,
std_ratio=2.0) on a survey-sized cloud as the reference. Each row is shown as a median with its
ratio to the LMS291's data rate (361 beams × 37.5 scans/s at 0.5°) and to that reference.
Writes `bench.json` (machine, date, git commit, every row) for tracking over time.

    python -m experiments.bench [--quick] [--out bench.json] [--dir experiments] [--only daf]
"""

from __future__ import annotations

import argparse
import datetime as _dt
import importlib.util
import json
import math
import os
import platform
import subprocess
import sys
import tempfile
import time
import traceback
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from experiments.benchtools import QUICK_SCANS, SURVEY_SCANS, measure, survey_block
from workbench.io.manifest import jsonable

HERE = Path(__file__).resolve().parent
REPO = HERE.parent

#: the LMS291's reading rate at 0.5°: 361 beams per scan, 37.5 scans/s (two interlaced 75 Hz turns)
SENSOR_READINGS_PER_S = 361 * 37.5
SOR_PARAMS = {"nb_neighbors": 20, "std_ratio": 2.0}
ROW_KEYS = ("name", "value", "unit", "readings_per_s", "repeats", "note")

__all__ = [
    "SENSOR_READINGS_PER_S",
    "discover",
    "format_table",
    "format_versus",
    "main",
    "reference_sor",
    "run_bench",
]


def reference_sor(*, quick: bool = False, repeats: int = 5) -> dict[str, Any]:
    """Open3D statistical outlier removal on the survey cloud: the reference row.

    Timed: numpy → `Vector3dVector` and `remove_statistical_outlier(nb_neighbors=20,
    std_ratio=2.0)` on the world points of every finite reading (computed once, untimed).
    """
    import open3d as o3d

    from workbench.geometry import Mount, scan_to_world

    n_scans = QUICK_SCANS if quick else SURVEY_SCANS
    block = survey_block(n_scans)
    xyz = scan_to_world(block, Mount())
    pts = np.ascontiguousarray(xyz[np.isfinite(block.ranges)])

    def run() -> int:
        cloud = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(pts))
        _, kept = cloud.remove_statistical_outlier(**SOR_PARAMS)
        return len(kept)

    median, _ = measure(run, repeats=repeats)
    return {
        "name": "reference: Open3D statistical outlier removal",
        "value": len(pts) / median,
        "unit": "readings/s",
        "readings_per_s": len(pts) / median,
        "repeats": repeats,
        "note": f"nb_neighbors=20 std_ratio=2.0 on {len(pts)} points ({n_scans} scans x 361 beams survey)",
        "points": len(pts),
        "scans": n_scans,
        "seconds": median,
    }


def discover(directory: Path = HERE, only: str | None = None) -> list[Path]:
    """The `bench_*.py` files of `directory`, sorted; `only` keeps names containing it."""
    found = sorted(Path(directory).glob("bench_*.py"))
    return [p for p in found if only is None or only in p.stem]


def _load(path: Path) -> Any:
    if path.resolve().parent == HERE:
        # the repository's own modules: a package import, so `from experiments.benchtools
        # import measure` and relative imports work
        return importlib.import_module(f"experiments.{path.stem}")
    name = f"_bench_modules.{path.stem}"
    spec = importlib.util.spec_from_file_location(name, path)
    if spec is None or spec.loader is None:
        msg = f"{path}: not a Python module"
        raise ImportError(msg)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module


def _error_row(module: str, message: str) -> dict[str, Any]:
    return {
        "name": f"{module}: FAILED",
        "value": math.nan,
        "unit": "",
        "readings_per_s": None,
        "repeats": 0,
        "note": message,
        "module": module,
        "error": message,
    }


def _check_row(row: Any, module: str) -> dict[str, Any]:
    if not isinstance(row, dict):
        msg = f"row is a {type(row).__name__}, expected a dict with {', '.join(ROW_KEYS)}"
        raise TypeError(msg)
    missing = [k for k in ("name", "value", "unit") if k not in row]
    if missing:
        msg = f"row {row.get('name', row)!r} lacks {', '.join(missing)}"
        raise TypeError(msg)
    value = row["value"]
    if not isinstance(value, int | float) or isinstance(value, bool):
        msg = f"row {row['name']!r}: value must be a number, got {value!r}"
        raise TypeError(msg)
    rps = row.get("readings_per_s")
    if rps is not None and (not isinstance(rps, int | float) or isinstance(rps, bool)):
        msg = f"row {row['name']!r}: readings_per_s must be a number or None, got {rps!r}"
        raise TypeError(msg)
    out = {
        "name": str(row["name"]),
        "value": float(value),
        "unit": str(row["unit"]),
        "readings_per_s": None if rps is None else float(rps),
        "repeats": int(row.get("repeats", 0)),
        "note": str(row.get("note", "")),
        "module": module,
    }
    extra = {k: v for k, v in row.items() if k not in out}
    out.update(extra)
    return out


def run_module(path: Path, *, quick: bool) -> list[dict[str, Any]]:
    """The rows of one bench module; a failure becomes one row carrying the error."""
    module = path.stem
    start = time.perf_counter()
    try:
        rows = _load(path).bench(quick=quick)
        if not isinstance(rows, list | tuple):
            msg = f"bench() returned a {type(rows).__name__}, expected a list of dicts"
            raise TypeError(msg)
        checked = [_check_row(r, module) for r in rows]
    except Exception as err:  # a broken module is reported, never fatal
        tb = traceback.extract_tb(err.__traceback__)
        where = f" ({Path(tb[-1].filename).name}:{tb[-1].lineno})" if tb else ""
        return [_error_row(module, f"{type(err).__name__}: {err}{where}")]
    seconds = time.perf_counter() - start
    for row in checked:
        row["module_seconds"] = round(seconds, 3)
    return checked


#: default per-module time limits (s) when modules run in their own process
TIMEOUT_FULL, TIMEOUT_QUICK = 1200.0, 180.0


def run_module_isolated(path: Path, *, quick: bool, timeout: float) -> list[dict[str, Any]]:
    """`run_module` in a child process with a time limit: a module that hangs or crashes the
    interpreter (a segfault in native code) becomes an error row too."""
    module = path.stem
    with tempfile.TemporaryDirectory() as tmp:
        out = Path(tmp) / "rows.json"
        cmd = [
            sys.executable,
            "-m",
            "experiments.bench",
            "--child",
            str(path),
            "--child-out",
            str(out),
        ]
        if quick:
            cmd.append("--quick")
        try:
            proc = subprocess.run(
                cmd, capture_output=True, text=True, timeout=timeout, cwd=REPO, check=False
            )
        except subprocess.TimeoutExpired:
            return [_error_row(module, f"timed out after {timeout:g} s")]
        if not out.exists():
            tail = (proc.stderr or proc.stdout or "").strip().splitlines()[-1:] or ["no output"]
            return [_error_row(module, f"exit status {proc.returncode}: {tail[0][:200]}")]
        return json.loads(out.read_text())


def _ratio(rps: float | None, base: float | None) -> float | None:
    if rps is None or base is None or not base > 0 or not math.isfinite(rps):
        return None
    return rps / base


def add_ratios(rows: list[dict[str, Any]], sor_rps: float | None) -> list[dict[str, Any]]:
    for row in rows:
        row["x_sensor"] = _ratio(row["readings_per_s"], SENSOR_READINGS_PER_S)
        row["x_sor"] = _ratio(row["readings_per_s"], sor_rps)
    return rows


def _num(value: float | None, unit: str = "") -> str:
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    mag = abs(value)
    if mag >= 1e9:
        text = f"{value / 1e9:.3g} G"
    elif mag >= 1e6:
        text = f"{value / 1e6:.3g} M"
    elif mag >= 1e4:
        text = f"{value / 1e3:.3g} k"
    elif mag >= 100:
        text = f"{value:.0f}"
    else:
        text = f"{value:.3g}"
    return f"{text}{unit}"


def _times(value: float | None) -> str:
    if value is None:
        return "—"
    return f"{value:.3g}×" if value < 1000 else f"{value:,.0f}×"


#: notes longer than this are cut in the printed table (bench.json keeps them whole)
NOTE_WIDTH = 110


def _short(note: str) -> str:
    return note if len(note) <= NOTE_WIDTH else note[: NOTE_WIDTH - 1] + "…"


def format_table(rows: Sequence[dict[str, Any]]) -> str:
    """One Markdown table: name | median | unit | × sensor rate | × Open3D SOR | repeats | note."""
    head = ["name", "median", "unit", "× sensor rate", "× Open3D SOR", "repeats", "note"]
    body = [
        [
            r["name"],
            _num(r["value"]),
            r["unit"],
            _times(r.get("x_sensor")),
            _times(r.get("x_sor")),
            str(r["repeats"]),
            _short(r["note"].replace("|", "/").replace("\n", " ")),
        ]
        for r in rows
    ]
    widths = [
        max(len(h), *(len(b[i]) for b in body)) if body else len(h) for i, h in enumerate(head)
    ]

    def line(cells: Sequence[str]) -> str:
        return "| " + " | ".join(c.ljust(w) for c, w in zip(cells, widths, strict=True)) + " |"

    out = [line(head), "|" + "|".join("-" * (w + 2) for w in widths) + "|"]
    out.extend(line(b) for b in body)
    return "\n".join(out)


def format_versus(rows: Sequence[dict[str, Any]]) -> str:
    """The rows that carry `vs` (their ratio to other rows of the same run, e.g. the maps against
    what a user would write) as a second Markdown table: name | median | × sensor rate | one
    column per compared row | 1-minute load average over the rounds (min–max)."""
    rows = [r for r in rows if isinstance(r.get("vs"), dict)]
    if not rows:
        return ""
    against = list(dict.fromkeys(k for r in rows for k in r["vs"]))
    head = ["name", "median", "× sensor rate", *(f"× {k}" for k in against), "load"]
    body = []
    for r in rows:
        loads = [v[0] for v in r.get("load_average") or [] if v]
        load = f"{min(loads):.1f}–{max(loads):.1f}" if loads else "—"
        body.append(
            [
                r["name"],
                f"{_num(r['value'])} {r['unit']}",
                _times(r.get("x_sensor")),
                *(_times(r["vs"].get(k)) for k in against),
                load,
            ]
        )
    widths = [max(len(h), *(len(b[i]) for b in body)) for i, h in enumerate(head)]

    def line(cells: Sequence[str]) -> str:
        return "| " + " | ".join(c.ljust(w) for c, w in zip(cells, widths, strict=True)) + " |"

    out = [line(head), "|" + "|".join("-" * (w + 2) for w in widths) + "|"]
    out.extend(line(b) for b in body)
    return "\n".join(out)


def _git_commit(repo: Path) -> dict[str, Any]:
    try:
        commit = subprocess.run(
            ["git", "-C", str(repo), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(repo), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            check=True,
        ).stdout.strip()
        return {"commit": commit, "dirty": bool(dirty)}
    except (OSError, subprocess.CalledProcessError):
        return {"commit": None, "dirty": None}


def machine_info() -> dict[str, Any]:
    """CPU, cores, OS and library versions: what a figure in bench.json was measured on."""
    from importlib.metadata import PackageNotFoundError, version

    cpu = platform.processor() or platform.machine()
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    versions = {"python": platform.python_version()}
    for dist in ("numpy", "scipy", "numba", "open3d-cpu", "open3d", "turret-workbench"):
        try:
            versions[dist] = version(dist)
        except PackageNotFoundError:
            continue
    load = os.getloadavg() if hasattr(os, "getloadavg") else None
    return {
        "cpu": cpu,
        "cores": os.cpu_count(),
        "platform": platform.platform(),
        "load_average": list(load) if load else None,
        "versions": versions,
    }


def run_bench(
    *,
    quick: bool = False,
    directory: Path = HERE,
    only: str | None = None,
    progress: Callable[[str], None] | None = None,
    timeout: float | None = None,
) -> dict[str, Any]:
    """Run the reference and every bench module; returns the bench.json document.

    `timeout` (s) runs each module in its own process with that limit (None: the defaults,
    20 min full / 3 min quick); 0 runs them in this process."""
    started = _dt.datetime.now(_dt.UTC)
    try:
        if progress:
            progress("reference: Open3D statistical outlier removal")
        reference = reference_sor(quick=quick)
        reference["module"] = "bench"
    except Exception as err:
        reference = _error_row("reference", f"{type(err).__name__}: {err}")
    sor_rps = reference.get("readings_per_s")
    rows = [reference]
    limit = (TIMEOUT_QUICK if quick else TIMEOUT_FULL) if timeout is None else timeout
    for path in discover(directory, only):
        if progress:
            progress(path.stem)
        if limit > 0:
            rows.extend(run_module_isolated(path, quick=quick, timeout=limit))
        else:
            rows.extend(run_module(path, quick=quick))
    add_ratios(rows, sor_rps)
    return {
        "format": "workbench-bench/1",
        "date": started.isoformat(timespec="seconds"),
        "seconds": round((_dt.datetime.now(_dt.UTC) - started).total_seconds(), 2),
        "quick": quick,
        "git": _git_commit(REPO),
        "machine": machine_info(),
        "sensor_readings_per_s": SENSOR_READINGS_PER_S,
        "reference": {
            k: reference.get(k)
            for k in ("name", "readings_per_s", "note", "points", "scans", "error")
        },
        "rows": rows,
    }


def write_json(path: Path, document: dict[str, Any]) -> Path:
    from workbench.atomic import atomic_path

    path = Path(path)
    with atomic_path(path) as tmp, tmp.open("w") as fh:
        json.dump(jsonable(document), fh, indent=2, allow_nan=False)
        fh.write("\n")
    return path


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--quick", action="store_true", help="small data, few repeats: a smoke run")
    parser.add_argument(
        "--out", type=Path, default=Path("bench.json"), help="JSON output (default bench.json)"
    )
    parser.add_argument("--dir", type=Path, default=HERE, help="where the bench_*.py modules are")
    parser.add_argument("--only", default=None, help="run only modules whose name contains this")
    parser.add_argument(
        "--timeout",
        type=float,
        default=None,
        help="seconds per module, each in its own process (default 1200, quick 180; 0 = all in "
        "this process, no limit)",
    )
    parser.add_argument("--child", type=Path, help=argparse.SUPPRESS)
    parser.add_argument("--child-out", type=Path, help=argparse.SUPPRESS)
    args = parser.parse_args(argv)
    if args.child:  # one module for a parent harness: its rows as JSON
        rows = run_module(args.child, quick=args.quick)
        args.child_out.write_text(json.dumps(jsonable(rows)))
        return 0
    document = run_bench(
        quick=args.quick,
        directory=args.dir,
        only=args.only,
        progress=lambda name: print(f"bench: {name} ...", file=sys.stderr, flush=True),
        timeout=args.timeout,
    )
    print(format_table(document["rows"]))
    versus = format_versus(document["rows"])
    if versus:
        print("\n" + versus)
    ref = document["reference"]
    print(
        f"\nsensor rate = 361 x 37.5 = {SENSOR_READINGS_PER_S:.0f} readings/s; "
        f"Open3D SOR reference = {_num(ref.get('readings_per_s'))} readings/s ({ref.get('note') or ref.get('error')})"
    )
    load = document["machine"].get("load_average")
    if load:
        print(
            f"load average at the start: {' '.join(f'{v:.2f}' for v in load)} ({document['machine']['cores']} cores)"
        )
    failed = [r for r in document["rows"] if "error" in r]
    write_json(args.out, document)
    print(
        f"{args.out}: {len(document['rows'])} rows, {len(failed)} failed, commit {document['git']['commit']}"
    )
    return 0


if __name__ == "__main__":
    sys.exit(main())
