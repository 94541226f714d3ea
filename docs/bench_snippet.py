"""Write the benchmark tables of a `bench.json` as the Markdown snippet the manual includes.

`make bench` runs it after `experiments.bench`: ``PYTHONPATH=. python docs/bench_snippet.py
bench.json docs/generated/bench.md`` (from the checkout, where `experiments` imports). The snippet names the day, the commit and the machine of the run, so a
figure on the Benchmarks page always says when and where it was measured.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Any

from experiments.bench import format_table, format_versus


def snippet(document: dict[str, Any]) -> str:
    git = document.get("git") or {}
    commit = (git.get("commit") or "unknown")[:7] + (" (dirty tree)" if git.get("dirty") else "")
    machine = document.get("machine") or {}
    load = machine.get("load_average")
    load_text = " / ".join(f"{v:.1f}" for v in load) if load else "unknown"
    kind = (
        "a `--quick` smoke run (small data, few repeats: not figures to quote)"
        if document.get("quick")
        else "a full `make bench` run"
    )
    lines = [
        f"Measured {document.get('date', 'unknown date')} at commit `{commit}`, {kind}, on "
        f"{machine.get('cpu', 'an unknown CPU')} ({machine.get('cores', '?')} cores, load average "
        f"{load_text} at the start), in {document.get('seconds', '?')} s. Written by "
        "`make bench` (`docs/bench_snippet.py`); run it again to refresh this table.",
        "",
        format_table(document["rows"]),
    ]
    versus = format_versus(document["rows"])
    if versus:
        lines += ["", versus]
    ref = document.get("reference") or {}
    lines += [
        "",
        f"The Open3D SOR reference: {ref.get('note') or ref.get('error') or 'not measured'}.",
    ]
    return "\n".join(lines) + "\n"


def main(argv: list[str]) -> int:
    if len(argv) != 2:
        print("usage: python docs/bench_snippet.py BENCH_JSON SNIPPET_MD", file=sys.stderr)
        return 2
    source, target = Path(argv[0]), Path(argv[1])
    document = json.loads(source.read_text())
    target.parent.mkdir(parents=True, exist_ok=True)
    target.write_text(snippet(document))
    print(f"bench: {target} from {source}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
