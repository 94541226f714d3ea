"""The report page: the sections' parts in order (summary, key figures, interactive 3D,
details) in one self-contained HTML file, recorded in the run's manifest."""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

from workbench.errors import MissingFileError
from workbench.report.details import _details
from workbench.report.figures import _figure_html, _Figures, _recorded_renders, _section_figures
from workbench.report.formatting import _bytes, _esc
from workbench.report.interactive import _interactive
from workbench.report.sections import _load_section, _note, _section_dirs
from workbench.report.summary import _summary

__all__ = ["CSS", "write_report"]

CSS = """
body{font-family:system-ui,-apple-system,"Segoe UI",Roboto,sans-serif;margin:0 auto;max-width:1180px;
padding:1.2rem 1.6rem;color:#222;background:#fafafa}
h1{font-size:1.6rem;margin:.2rem 0 .2rem}h2{font-size:1.25rem;margin-top:2rem;border-bottom:1px solid #ccc}
h3{font-size:1.05rem;margin:1.2rem 0 .4rem}
table{border-collapse:collapse;margin:.4rem 0 1rem;font-size:.88rem;background:#fff}
td,th{border:1px solid #ddd;padding:.22rem .55rem;text-align:left;vertical-align:top}
th{background:#f0f0f0}td.num{text-align:right;font-variant-numeric:tabular-nums}
figure{display:inline-block;margin:.4rem .6rem .8rem 0;vertical-align:top;background:#fff;
border:1px solid #ddd;padding:.3rem}figure img{max-width:540px;height:auto;display:block}
figcaption{font-size:.82rem;color:#555;max-width:540px;margin-top:.2rem}
figure.wide{display:block;max-width:none}figure.wide figcaption{max-width:none}
code,pre{font-family:ui-monospace,Menlo,Consolas,monospace;font-size:.82rem}
pre{background:#fff;border:1px solid #ddd;padding:.5rem;overflow:auto;max-height:22rem}
.muted{color:#777}.metrics{display:flex;flex-wrap:wrap;gap:0 1.4rem;align-items:flex-start}
.lead{font-size:1.02rem;margin:.3rem 0 .8rem}
.summary{background:#fff;border:1px solid #ccc;border-left:4px solid #2a7;padding:.4rem 1rem .2rem;
margin:.8rem 0 1.2rem}.summary h2{margin-top:.6rem;border:none}
.bad{color:#b22}.good{color:#176}
details{margin:.3rem 0 .6rem}summary{cursor:pointer;color:#345;font-size:.92rem}
nav ul{margin:.2rem 0;padding-left:1.2rem;columns:3}
"""


def write_report(
    run_dir: str | Path,
    *,
    out: str | Path | None = None,
    size: tuple[int, int] = (960, 720),
    max_points: int = 60_000,
    interactive: bool = True,
    default_mount: Any = None,
) -> Path:
    """Write RUN_DIR/report.html (or `out`) and return its path.

    One HTML file, no external resources: figures are PNG data URIs, plotly.js is inlined once
    for the interactive 3D views; every output in the manifests of RUN_DIR and its step folders
    is linked by its path relative to the report. `max_points` bounds the points of the
    interactive cloud (a uniform subsample, its count stated); the PNG renders use every point.
    Progress goes to stderr (`workbench.io.progress`). The manifest of RUN_DIR records the report.
    `default_mount(source)` gives the mount of a range log that carries none (the app's robot).
    """
    from workbench.atomic import write_text_atomic
    from workbench.io.manifest import Manifest
    from workbench.io.rundirs import final_path

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        msg = f"{run_dir}: not a run directory"
        raise MissingFileError(msg)
    out = Path(out) if out is not None else run_dir / "report.html"
    start = time.monotonic()
    dirs = _section_dirs(run_dir)
    _note(f"report: {len(dirs)} section(s) of {run_dir} …")
    with tempfile.TemporaryDirectory(prefix="report-") as scratch:
        sections = [_load_section(d, run_dir, k, default_mount) for k, d in enumerate(dirs)]
        for sec in sections:
            renders = _recorded_renders(sec.dir, sec.manifest)
            figs = _Figures(Path(scratch) / sec.anchor, sec.title, renders)
            figs.scratch.mkdir()
            _section_figures(sec, figs, size)
            sec.figures, sec.failures = figs.items, figs.failures
        summary = _summary(run_dir, sections)
        key = [(sec, f) for sec in sections for f in sec.figures if f.key]
        key_html = ""
        if key:
            key_html = "<h2 id=figures>Key figures</h2>" + "".join(
                _figure_html(f, sec.title) for sec, f in key
            )
        live = _interactive(sections, max_points) if interactive else ""
        details = "".join(_details(sec, out) for sec in sections)
        toc = "".join(f'<li><a href="#{s.anchor}">{_esc(s.title)}</a></li>' for s in sections)
        shown = final_path(run_dir).resolve()  # a demo writes its report while it stages
        title = f"Turret workbench report — {shown.name}"
        doc = (
            '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
            '<meta name="viewport" content="width=device-width, initial-scale=1">'
            f"<title>{_esc(title)}</title><style>{CSS}</style></head><body>"
            f'<h1>{_esc(title)}</h1><p class="muted">{_esc(shown)}</p>'
            f"{summary}{key_html}{live}"
            f'<h2 id="details">Details</h2><nav><ul>{toc}</ul></nav>{details}</body></html>\n'
        )
    write_text_atomic(out, doc)
    manifest = Manifest(run_dir, "report")
    manifest.add_output(out, "report")
    manifest.write()
    _note(f"report: {out} ({_bytes(out.stat().st_size)}) in {time.monotonic() - start:.1f} s")
    return out
