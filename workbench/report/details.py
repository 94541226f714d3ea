"""The details of a section: its command, all its figures, results tables, and collapsed the
configuration, the outputs (linked by their path relative to the report) and the manifest."""

from __future__ import annotations

import json
from pathlib import Path

from workbench.report.figures import _figure_html
from workbench.report.formatting import _bytes, _esc, _flatten, _metrics_tables, _table
from workbench.report.sections import _Section


def _outputs_table(sec: _Section, out: Path) -> str:
    rows = []
    for rel, info in sorted(sec.manifest.get("outputs", {}).items()):
        target = (sec.dir / rel).resolve()
        if info.get("kind") == "report":
            continue  # the report itself (or an older one)
        try:
            href = target.relative_to(out.parent.resolve()).as_posix()
        except ValueError:
            href = target.as_uri()
        link = (
            f'<a href="{_esc(href)}">{_esc(rel)}</a>'
            if target.exists()
            else f"{_esc(rel)} (missing)"
        )
        desc = _esc(info.get("format") or info.get("kind", ""))
        size = _bytes(info.get("bytes", 0))
        sha = _esc(str(info.get("sha256", ""))[:16])
        rows.append(
            f"<tr><td>{link}</td><td>{desc}</td><td class=num>{size}</td><td><code>{sha}</code></td></tr>"
        )
    if not rows:
        return ""
    return (
        f"<details><summary>Outputs ({len(rows)} files)</summary><table><tr><th>file</th>"
        f"<th>kind / format</th><th>size</th><th>sha256</th></tr>{''.join(rows)}</table></details>"
    )


def _details(sec: _Section, out: Path) -> str:
    m = sec.manifest
    parts = [f'<h2 id="{sec.anchor}">{_esc(sec.title)}</h2>']
    if m:
        argv = " ".join(m.get("argv", [])[1:])
        parts.append(
            f"<p>command <code>{_esc(m.get('command', '?'))}</code>"
            + (f" — <code>workbench {_esc(argv)}</code>" if argv else "")
            + "</p>"
        )
    rest = [f for f in sec.figures if not f.key]
    key = [f for f in sec.figures if f.key]
    if rest or key:
        parts.append("<h3>Figures</h3>")
        if key:
            parts.append(
                '<p class="muted">'
                + _esc(", ".join(f.caption for f in key))
                + ": among the key figures above</p>"
            )
        parts.extend(_figure_html(f) for f in rest)
    for failure in sec.failures:
        parts.append(f'<p class="muted">figure not drawn: {_esc(failure)}</p>')
    if m.get("results"):
        tables = _metrics_tables(m["results"])
        if sec.title == "run" and m.get("results", {}).get("steps"):
            parts.append(  # a demo's results repeat its steps' (below): collapsed
                "<details><summary>Results of every step, as the run recorded them</summary>"
                f"{tables}</details>"
            )
        else:
            parts.append("<h3>Results</h3>" + tables)
    config_rows = _flatten(
        {"inputs": m.get("inputs", {}), "config": m.get("config", {}), "seeds": m.get("seeds", {})}
    )
    if config_rows:
        parts.append(
            f"<details><summary>Configuration, inputs and seeds ({len(config_rows)} keys)"
            f"</summary>{_table(config_rows)}</details>"
        )
    parts.append(_outputs_table(sec, out))
    if m.get("versions"):
        parts.append(
            "<details><summary>Versions</summary>" + _table(_flatten(m["versions"])) + "</details>"
        )
    if m:
        text = json.dumps(m, indent=1, sort_keys=True)
        parts.append(
            f"<details><summary>manifest.json ({_bytes(len(text))})</summary>"
            f"<pre>{_esc(text)}</pre></details>"
        )
    return "".join(parts)
