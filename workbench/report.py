"""The run report: one self-contained HTML file (images embedded as data URIs) with the run's
configuration, renders and plots (paper Fig. 4/5 style, maps), metrics tables, and a link to
every output listed in the run's manifests.
"""

from __future__ import annotations

import base64
import html
import json
import logging
import tempfile
import warnings
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["write_report"]

log = logging.getLogger(__name__)

CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:0 auto;max-width:1180px;
padding:1.2rem 1.6rem;color:#222;background:#fafafa}
h1{font-size:1.6rem;margin:.2rem 0 .4rem}h2{font-size:1.25rem;margin-top:2rem;border-bottom:1px solid #ccc}
h3{font-size:1.05rem;margin:1.2rem 0 .4rem}
table{border-collapse:collapse;margin:.4rem 0 1rem;font-size:.88rem;background:#fff}
td,th{border:1px solid #ddd;padding:.22rem .55rem;text-align:left;vertical-align:top}
th{background:#f0f0f0}td.num{text-align:right;font-variant-numeric:tabular-nums}
figure{display:inline-block;margin:.4rem .6rem .8rem 0;vertical-align:top;background:#fff;
border:1px solid #ddd;padding:.3rem}figure img{max-width:540px;height:auto;display:block}
figcaption{font-size:.82rem;color:#555;max-width:540px;margin-top:.2rem}
code,pre{font-family:ui-monospace,Menlo,Consolas,monospace;font-size:.82rem}
pre{background:#fff;border:1px solid #ddd;padding:.5rem;overflow:auto;max-height:22rem}
.muted{color:#777}.metrics{display:flex;flex-wrap:wrap;gap:0 1.4rem;align-items:flex-start}
"""


def _data_uri(path: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii")


def _esc(value: Any) -> str:
    return html.escape(str(value), quote=True)


def _flatten(d: Any, prefix: str = "") -> list[tuple[str, Any]]:
    rows: list[tuple[str, Any]] = []
    if isinstance(d, dict):
        for k, v in d.items():
            rows += _flatten(v, f"{prefix}.{k}" if prefix else str(k))
    elif isinstance(d, list) and d and all(isinstance(v, int | float | str | bool) for v in d):
        rows.append((prefix, ", ".join(str(v) for v in d)))
    elif isinstance(d, list):
        rows.append((prefix, f"[{len(d)} items]"))
    else:
        rows.append((prefix, d))
    return rows


def _fmt(v: Any) -> tuple[str, bool]:
    if isinstance(v, bool) or v is None:
        return _esc(v), False
    if isinstance(v, float):
        return (f"{v:.4g}" if abs(v) < 1e6 else f"{v:.6g}"), True
    if isinstance(v, int):
        return str(v), True
    return _esc(v), False


def _table(rows: list[tuple[str, Any]], head: tuple[str, str] = ("key", "value")) -> str:
    if not rows:
        return '<p class="muted">none</p>'
    out = [f"<table><tr><th>{_esc(head[0])}</th><th>{_esc(head[1])}</th></tr>"]
    for k, v in rows:
        text, num = _fmt(v)
        out.append(f"<tr><td>{_esc(k)}</td><td{' class=num' if num else ''}>{text}</td></tr>")
    out.append("</table>")
    return "".join(out)


def _metrics_tables(results: dict[str, Any]) -> str:
    """A table per result group; groups of {method: {metric: number}} become a grid."""
    parts = []
    for group, value in results.items():
        if not isinstance(value, dict):
            continue
        inner = [v for v in value.values() if isinstance(v, dict)]
        if (
            inner
            and len(inner) == len(value)
            and all(
                all(isinstance(x, int | float) and not isinstance(x, bool) for x in v.values())
                for v in inner
            )
        ):
            cols = sorted({k for v in inner for k in v})
            head = "".join(f"<th>{_esc(c)}</th>" for c in cols)
            body = []
            for name, row in value.items():
                cells = "".join(
                    f"<td class=num>{_fmt(row[c])[0]}</td>" if c in row else "<td></td>"
                    for c in cols
                )
                body.append(f"<tr><td>{_esc(name)}</td>{cells}</tr>")
            parts.append(
                f"<h3>{_esc(group)}</h3><table><tr><th></th>{head}</tr>{''.join(body)}</table>"
            )
        else:
            parts.append(f"<h3>{_esc(group)}</h3>{_table(_flatten(value))}")
    return "".join(parts)


class _Figures:
    """Makes figures into a scratch folder and keeps (caption, path) for embedding."""

    def __init__(self, scratch: Path) -> None:
        self.scratch = scratch
        self.items: list[tuple[str, Path]] = []
        self.failures: list[str] = []

    def add(self, caption: str, make: Any, name: str) -> None:
        import time

        path = self.scratch / f"{len(self.items):02d}-{name}.png"
        start = time.monotonic()
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                make(path)
        except Exception as err:  # a figure that cannot be drawn must not lose the report
            log.warning("report: figure %r failed: %s", caption, err)
            self.failures.append(f"{caption}: {err}")
            return
        log.info("report: %s in %.1f s", name, time.monotonic() - start)
        self.items.append((caption, path))


def _subsample(cloud: dict[str, np.ndarray], max_points: int) -> dict[str, np.ndarray]:
    n = np.shape(cloud["x"])[0]
    if n <= max_points:
        return cloud
    idx = np.linspace(0, n - 1, max_points).astype(np.int64)
    return {k: np.asarray(v)[idx] for k, v in cloud.items()}


def _filtered_log(run_dir: Path) -> Any:
    from workbench.io.rangelog import load_range_log

    for p in sorted(run_dir.glob("filtered*.npz")):
        try:
            block = load_range_log(p)
        except ValueError:
            continue
        if block.keep is not None:
            return p, block
    return None, None


def _section_figures(run: Any, figs: _Figures, size: tuple[int, int], max_points: int) -> None:
    from workbench.viz.plots import plot_height_map, plot_obstacle_map, plot_range_time
    from workbench.viz.renders import render_cloud, render_map

    cloud = run.load_cloud()
    filtered_path, filtered = _filtered_log(run.run_dir)
    if cloud is not None:
        if filtered is not None and "scan" in cloud and "beam" in cloud:
            keep_grid = filtered.keep
            s, b = np.asarray(cloud["scan"]), np.asarray(cloud["beam"])
            ok = (s < keep_grid.shape[0]) & (b < keep_grid.shape[1])
            if ok.all():
                cloud = dict(cloud, keep=keep_grid[s, b].astype(np.uint8))
        small = _subsample(cloud, max_points)
        figs.add(
            "Cloud coloured by height (iso view)",
            lambda p: render_cloud(small, p, color="height", view="iso", size=size),
            "cloud-height",
        )
        labels = np.asarray(small.get("label", np.full(1, 255)))
        if "keep" in small and (np.asarray(small["keep"]) == 0).any():
            figs.add(
                "Filter decision: kept and removed readings"
                + (
                    " by their true class (removed points drawn larger)"
                    if (labels != 255).any()
                    else ""
                ),
                lambda p: render_cloud(small, p, color="keep", view="iso", size=size),
                "cloud-keep",
            )
        elif (labels != 255).any():
            figs.add(
                "Ground-truth labels of the readings (artifacts drawn larger)",
                lambda p: render_cloud(small, p, color="label", view="iso", size=size),
                "cloud-label",
            )
        if "class" in small:
            figs.add(
                "Points by obstacle-map class (eq. 13 memory of their cell)",
                lambda p: render_cloud(small, p, color="class", view="top", size=size),
                "cloud-class",
            )
    block = filtered if filtered is not None else run.load_block()
    if block is not None:
        caption = "Range over time in chosen beams (paper Fig. 4/5 style)"
        if filtered is not None:
            caption += f", before and after the filter of {filtered_path.name}"
        figs.add(caption, lambda p: plot_range_time(block, p), "range-time")
    layers = run.load_map()
    if layers is not None:
        figs.add(
            "Height map, top view (obstacles red)",
            lambda p: render_map(layers, p, view="top", size=size),
            "map-top",
        )
        figs.add(
            "Height map as a terrain surface",
            lambda p: render_map(layers, p, view="iso", size=size),
            "map-iso",
        )
        figs.add(
            "Height map with obstacle outlines (north up)",
            lambda p: plot_height_map(layers, p),
            "height-map",
        )
        if "memory" in layers.layers:
            figs.add(
                "Obstacle memory (eq. 13) with obstacle ids",
                lambda p: plot_obstacle_map(layers, p),
                "obstacle-map",
            )


def _sections(run_dir: Path) -> list[Path]:
    """The run directory itself and every sub-folder with its own manifest (a demo's steps)."""
    dirs = [run_dir]
    dirs += sorted(p for p in run_dir.iterdir() if p.is_dir() and (p / "manifest.json").exists())
    return dirs


def write_report(
    run_dir: str | Path,
    *,
    out: str | Path | None = None,
    size: tuple[int, int] = (960, 720),
    max_points: int = 200_000,
) -> Path:
    """Write RUN_DIR/report.html (or `out`) and return its path.

    One HTML file, no external resources: figures are PNG data URIs; every output in the
    manifests of RUN_DIR and its step folders is linked by its path relative to the report.
    The manifest of RUN_DIR records the report.
    """
    from workbench.io.runs import find_run
    from workbench.manifest import Manifest

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        msg = f"{run_dir}: not a run directory"
        raise FileNotFoundError(msg)
    out = Path(out) if out is not None else run_dir / "report.html"
    body: list[str] = []
    toc: list[str] = []
    with tempfile.TemporaryDirectory(prefix="report-") as scratch:
        for k, sec in enumerate(_sections(run_dir)):
            run = find_run(sec)
            title = "run" if sec == run_dir else sec.name
            anchor = f"s{k}"
            toc.append(f'<li><a href="#{anchor}">{_esc(title)}</a></li>')
            m = run.manifest
            parts = [f'<h2 id="{anchor}">{_esc(title)}</h2>']
            if m:
                parts.append(
                    f"<p>command <code>{_esc(m.get('command', '?'))}</code>"
                    + (
                        f" — <code>{_esc(' '.join(m.get('argv', [])))}</code>"
                        if m.get("argv")
                        else ""
                    )
                    + "</p>"
                )
            figs = _Figures(Path(scratch) / anchor)
            figs.scratch.mkdir()
            _section_figures(run, figs, size, max_points)
            if figs.items:
                parts.append("<h3>Figures</h3>")
                for caption, path in figs.items:
                    parts.append(
                        f'<figure><img src="{_data_uri(path)}" alt="{_esc(caption)}">'
                        f"<figcaption>{_esc(caption)}</figcaption></figure>"
                    )
            for failure in figs.failures:
                parts.append(f'<p class="muted">figure not drawn: {_esc(failure)}</p>')
            if m.get("results"):
                parts.append("<h3>Metrics and results</h3>")
                parts.append(_metrics_tables(m["results"]))
            config_rows = _flatten(
                {
                    "inputs": m.get("inputs", {}),
                    "config": m.get("config", {}),
                    "seeds": m.get("seeds", {}),
                }
            )
            if config_rows:
                parts.append("<h3>Configuration</h3>" + _table(config_rows))
            outputs = m.get("outputs", {})
            if outputs:
                rows = []
                for rel, info in sorted(outputs.items()):
                    target = (sec / rel).resolve()
                    if info.get("kind") == "report":
                        continue  # the report itself (or an older one)
                    try:
                        href = target.relative_to(out.parent.resolve()).as_posix()
                    except ValueError:
                        href = target.as_uri()
                    exists = target.exists()
                    link = (
                        f'<a href="{_esc(href)}">{_esc(rel)}</a>'
                        if exists
                        else f"{_esc(rel)} (missing)"
                    )
                    desc = _esc(info.get("format") or info.get("kind", ""))
                    size_kb = info.get("bytes", 0) / 1024
                    rows.append(
                        f"<tr><td>{link}</td><td>{desc}</td><td class=num>{size_kb:.1f} kB</td>"
                        f"<td><code>{_esc(str(info.get('sha256', ''))[:16])}</code></td></tr>"
                    )
                parts.append(
                    "<h3>Outputs</h3><table><tr><th>file</th><th>kind / format</th><th>size</th>"
                    f"<th>sha256</th></tr>{''.join(rows)}</table>"
                )
            if m.get("versions"):
                parts.append("<h3>Versions</h3>" + _table(_flatten(m["versions"])))
            body.append("".join(parts))
    title = f"Turret workbench report — {run_dir.resolve().name}"
    doc = (
        '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
        f"<title>{_esc(title)}</title><style>{CSS}</style></head><body>"
        f'<h1>{_esc(title)}</h1><p class="muted">{_esc(run_dir.resolve())}</p>'
        f"<ul>{''.join(toc)}</ul>{''.join(body)}</body></html>\n"
    )
    from workbench.atomic import write_text_atomic

    write_text_atomic(out, doc)
    manifest = Manifest(run_dir, "report")
    manifest.add_output(out, "report")
    manifest.write()
    return out


def _json(value: Any) -> str:  # pragma: no cover - debugging aid
    return json.dumps(value, indent=1, default=str)
