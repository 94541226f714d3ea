"""Write measured tables as the Markdown snippets the manual includes (pymdownx.snippets).

``make bench`` and ``make paper`` run it after their experiment, from the checkout (where
`experiments` imports)::

    PYTHONPATH=. python docs/snippets.py bench bench.json docs/generated/bench.md
    PYTHONPATH=. python docs/snippets.py paper runs/paper docs/generated/paper.md

Each snippet names the day, the commit and the machine of its run, so a figure in the manual
always says when and where it was measured.
"""

from __future__ import annotations

import datetime as _dt
import json
import subprocess
import sys
from pathlib import Path
from typing import Any

from experiments.bench import format_table, format_versus, machine_info


def _machine(machine: dict[str, Any]) -> str:
    load = machine.get("load_average")
    load_text = " / ".join(f"{v:.1f}" for v in load) if load else "unknown"
    return (
        f"{machine.get('cpu', 'an unknown CPU')} ({machine.get('cores', '?')} cores, load average "
        f"{load_text} at the start)"
    )


def _commit(git: dict[str, Any]) -> str:
    return (git.get("commit") or "unknown")[:7] + (" (dirty tree)" if git.get("dirty") else "")


def _git_here() -> dict[str, Any]:
    def run(*args: str) -> str:
        return subprocess.run(["git", *args], capture_output=True, text=True, check=True).stdout

    try:
        return {
            "commit": run("rev-parse", "HEAD").strip(),
            "dirty": bool(run("status", "--porcelain", "--untracked-files=no").strip()),
        }
    except (OSError, subprocess.CalledProcessError):
        return {}


def bench_snippet(document: dict[str, Any]) -> str:
    """The tables `experiments.bench` prints, under one line saying when and where."""
    if document.get("quick"):
        kind = "a `--quick` smoke run (small data, few repeats: not figures to quote)"
    else:
        kind = "a full `make bench` run"
    lines = [
        f"Measured {document.get('date', 'on an unknown date')} at commit "
        f"`{_commit(document.get('git') or {})}`, {kind}, on "
        f"{_machine(document.get('machine') or {})}, in {document.get('seconds', '?')} s. "
        "Written by `make bench` (`docs/snippets.py`); run it again to refresh this table.",
        "",
        format_table(document["rows"]),
    ]
    versus = format_versus(document["rows"])
    if versus:
        lines += ["", versus]
    ref = document.get("reference") or {}
    note = ref.get("note") or ref.get("error") or "not measured"
    lines += ["", f"The Open3D SOR reference: {note}."]
    return "\n".join(lines) + "\n"


def paper_snippet(run: Path) -> str:
    """The table of `experiments.paper` (``RUN/paper.md`` without its title), under one line
    saying when (the run's manifest), at which commit and on what machine."""
    data = json.loads((run / "paper.json").read_text())
    started = json.loads((run / "manifest.json").read_text()).get("started")
    when = _dt.datetime.fromtimestamp(started, _dt.UTC) if started else None
    table = (run / "paper.md").read_text().split("\n| ", 1)[1]
    seeds = data.get("seeds") or []
    quick = " `--quick`" if data.get("quick") else ""
    head = (
        f"Measured {when.isoformat(timespec='seconds') if when else 'on an unknown date'} at "
        f"commit `{_commit(_git_here())}` on {_machine(machine_info())} by{quick} `make paper`, "
        f"seeds {', '.join(map(str, seeds))}, in {data.get('seconds', 0):.0f} s "
        "(`docs/snippets.py`; run `make paper` again to refresh this table)."
    )
    return f"{head}\n\n| {table}"


def main(argv: list[str]) -> int:
    if len(argv) != 3 or argv[0] not in {"bench", "paper"}:
        print(
            "usage: python docs/snippets.py bench BENCH_JSON OUT_MD | paper PAPER_DIR OUT_MD",
            file=sys.stderr,
        )
        return 2
    kind, source, target = argv[0], Path(argv[1]), Path(argv[2])
    if kind == "bench":
        text = bench_snippet(json.loads(source.read_text()))
    else:
        text = paper_snippet(source)
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(text)
    print(f"{kind}: {target} from {source}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
