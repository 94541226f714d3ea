"""The comparative study's pictures and page: removed-versus-lost curves per filter and for every
filter at once (matplotlib, imported lazily), and one self-contained HTML report."""

from __future__ import annotations

import base64
import dataclasses
import html
import json
from pathlib import Path
from typing import Any

from workbench.atomic import write_text_atomic
from workbench.io.manifest import jsonable
from workbench.study.cells import ARTIFACTS
from workbench.study.config import CompareConfig
from workbench.study.tables import PARETO_AXES, _finite, _mean

__all__ = ["plot_overview", "plot_pareto", "plot_sweeps", "write_report"]

#: the Pareto plots' axis labels
_AXIS_LABEL = {
    "valid_lost": "valid readings lost (fraction, symlog)",
    "valid_lost_obstacle": "obstacle readings lost (fraction, symlog)",
    "artefacts_removed": "artefacts removed (mixed + impulse + garbled, fraction)",
}


def _figure(width: float, height: float) -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height), dpi=100, layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def _save(fig: Any, path: Path) -> Path:
    tmp = path.with_name(f".{path.name}.tmp")
    fig.savefig(tmp, format="png", metadata={"Software": None})
    tmp.replace(path)
    return path


def plot_sweeps(results: list[dict[str, Any]], folder: Path) -> list[Path]:
    """One figure per filter curve: removed-vs-lost along its parameter sweep, one curve per
    artifact class, averaged over the drives (faint: each artifact level on its own)."""
    from matplotlib import colormaps

    ok = [r for r in results if "error" not in r]
    colours = {a: colormaps["tab10"](i) for i, a in enumerate(ARTIFACTS)}
    levels = list(dict.fromkeys(r["artifacts"] for r in ok))
    paths = []

    def point(rows: list[dict[str, Any]], key: str) -> tuple[float, float]:
        return _mean([r["valid_lost"] for r in rows]), _mean([r[key] for r in rows])

    # dropouts have no range: every filter "removes" them, a flat line at 1 that says nothing
    plotted = [a for a in ARTIFACTS if a != "dropout"]
    for curve in dict.fromkeys(r["filter"] for r in ok):
        rows = [r for r in ok if r["filter"] == curve]
        settings = list(dict.fromkeys(r["label"] for r in rows))
        param = rows[0]["param"]
        fig = _figure(6.4, 4.8)
        ax = fig.add_subplot()
        for art in plotted:
            key = f"{art}_removed"
            if not any(_finite(r.get(key)) for r in rows):
                continue
            for level in levels if len(levels) > 1 else ():
                pts = [
                    point([r for r in rows if r["label"] == s and r["artifacts"] == level], key)
                    for s in settings
                ]
                ax.plot(*zip(*pts, strict=True), color=colours[art], alpha=0.3, lw=1, marker=".")
            pts = [point([r for r in rows if r["label"] == s], key) for s in settings]
            ax.plot(*zip(*pts, strict=True), color=colours[art], lw=2, marker="o", label=art)
            if param:
                for s, (x, y) in zip(settings, pts, strict=True):
                    if _finite(x) and _finite(y):
                        ax.annotate(
                            s[len(curve) :].strip() if "," in param else s.split("=", 1)[-1],
                            (x, y),
                            fontsize=7,
                            xytext=(3, 3),
                            textcoords="offset points",
                        )
        ax.set_xscale("symlog", linthresh=1e-3)
        ax.set_xlim(left=0)
        ax.set_ylim(-0.02, 1.02)
        ax.set_xlabel("valid readings lost (fraction, symlog)")
        ax.set_ylabel("artifact readings removed (fraction)")
        sweep = f"sweep of {param}" if param else "one setting"
        ax.set_title(
            f"{curve}: removed vs lost, {sweep}\n"
            "(bold: mean over drives; faint: per artifact level)",
            fontsize=10,
        )
        ax.grid(alpha=0.3)
        if ax.get_legend_handles_labels()[0]:
            ax.legend(fontsize=8, loc="lower right")
        paths.append(_save(fig, folder / f"sweep_{_slug(curve)}.png"))
    return paths


def _slug(text: str) -> str:
    return "".join(c if c.isalnum() or c in "-_" else "_" for c in text)


def _front_line(ax: Any, xs: list[float], ys: list[float], **kw: Any) -> None:
    """The Pareto front as a staircase (cost up, benefit up) through its points."""
    pts = sorted((x, y) for x, y in zip(xs, ys, strict=True))
    if pts:
        ax.step(*zip(*pts, strict=True), where="post", **kw)


def _pareto_axes(ax: Any, cost: str, benefit: str) -> None:
    ax.set_xscale("symlog", linthresh=1e-3)
    ax.set_xlim(left=0)
    ax.set_ylim(-0.02, 1.02)
    ax.set_xlabel(_AXIS_LABEL[cost])
    ax.set_ylabel(_AXIS_LABEL[benefit])
    ax.grid(alpha=0.3)


def plot_pareto(summary: list[dict[str, Any]], folder: Path) -> list[Path]:
    """Per filter family (`pareto_<family>.png`): every setting's artefacts removed against its
    valid readings lost (left) and its obstacle readings lost (right), means over the drives,
    the family's Pareto front marked (filled, joined); and `pareto_fronts.png`: every family's
    front on the same axes, the front over all families dashed black."""
    from matplotlib import colormaps

    paths = []
    families = list(dict.fromkeys(r["family"] for r in summary))
    axes_items = list(PARETO_AXES.items())
    cmap = colormaps["tab10"]
    for family in families:
        rows = [r for r in summary if r["family"] == family]
        curves = list(dict.fromkeys(r["filter"] for r in rows))
        fig = _figure(12.0, 5.2)
        for k, (axis, (cost, benefit)) in enumerate(axes_items):
            ax = fig.add_subplot(1, len(axes_items), k + 1)
            for i, curve in enumerate(curves):
                mine = [r for r in rows if r["filter"] == curve]
                on = [r for r in mine if r.get(f"pareto_{axis}")]
                off = [r for r in mine if not r.get(f"pareto_{axis}")]
                colour = cmap(i % 10)
                ax.scatter(
                    [r[cost] for r in on],
                    [r[benefit] for r in on],
                    s=40,
                    color=colour,
                    zorder=3,
                    label=f"{curve} (filled: on the front)" if i == 0 else curve,
                )
                ax.scatter(
                    [r[cost] for r in off],
                    [r[benefit] for r in off],
                    s=28,
                    facecolors="none",
                    edgecolors=colour,
                    zorder=3,
                )
            front = [r for r in rows if r.get(f"pareto_{axis}")]
            _front_line(
                ax,
                [r[cost] for r in front],
                [r[benefit] for r in front],
                color="black",
                lw=1.0,
                label="Pareto front",
            )
            for r in front:  # label the front only: the settings worth choosing
                if _finite(r[cost]) and _finite(r[benefit]):
                    text = r["label"][len(r["filter"]) :].strip()
                    if len(curves) > 1 or not text:
                        text = f"{r['filter']} {text}".strip()
                    ax.annotate(
                        text,
                        (r[cost], r[benefit]),
                        fontsize=6,
                        xytext=(4, -3),
                        textcoords="offset points",
                        rotation=-20,
                    )
            _pareto_axes(ax, cost, benefit)
            ys = [r[benefit] for r in rows if _finite(r[benefit])]
            if ys:
                ax.set_ylim(max(-0.02, min(ys) - 0.05), 1.01)
            ax.set_title(
                f"{family}: artefacts removed vs {'valid' if axis == 'valid' else 'obstacle'} "
                "readings lost (means over the drives)",
                fontsize=9,
            )
            if k == 0:
                ax.legend(fontsize=7, loc="lower right")
        paths.append(_save(fig, folder / f"pareto_{_slug(family)}.png"))
    fig = _figure(12.0, 5.0)
    for k, (axis, (cost, benefit)) in enumerate(axes_items):
        ax = fig.add_subplot(1, len(axes_items), k + 1)
        for i, family in enumerate(families):
            on = [r for r in summary if r["family"] == family and r.get(f"pareto_{axis}")]
            xs, ys = [r[cost] for r in on], [r[benefit] for r in on]
            ax.scatter(xs, ys, s=20, color=cmap(i % 10), label=family, zorder=3)
            _front_line(ax, xs, ys, color=cmap(i % 10), lw=1.2)
        best = [r for r in summary if r.get(f"pareto_{axis}_all")]
        _front_line(
            ax,
            [r[cost] for r in best],
            [r[benefit] for r in best],
            color="black",
            ls="--",
            lw=1.0,
            label="front over all",
        )
        _pareto_axes(ax, cost, benefit)
        ax.set_title(f"Pareto fronts per family ({axis} readings lost)", fontsize=10)
        if k == 0:
            ax.legend(fontsize=7, loc="lower right")
    paths.append(_save(fig, folder / "pareto_fronts.png"))
    return paths


def plot_overview(summary: list[dict[str, Any]], path: Path) -> Path:
    """Every filter curve: mixed-pixel and impulse removal against the valid loss (means)."""
    from matplotlib import colormaps

    cmap = colormaps["tab10"]
    fig = _figure(11.0, 4.6)
    curves = list(dict.fromkeys(r["filter"] for r in summary))
    for k, art in enumerate(("mixed", "impulse")):
        ax = fig.add_subplot(1, 2, k + 1)
        for i, curve in enumerate(curves):
            rows = [r for r in summary if r["filter"] == curve]
            xs = [r["valid_lost"] for r in rows]
            ys = [r[f"{art}_removed"] for r in rows]
            ax.plot(xs, ys, marker="o", color=cmap(i % 10), label=curve, lw=1.5)
        ax.set_xscale("symlog", linthresh=1e-3)
        ax.set_xlim(left=0)
        ax.set_ylim(-0.02, 1.02)
        ax.set_xlabel("valid readings lost (symlog)")
        ax.set_ylabel(f"{art} readings removed")
        ax.set_title(f"{art}: every filter's sweep (mean over drives)", fontsize=10)
        ax.grid(alpha=0.3)
    fig.axes[0].legend(fontsize=7, loc="lower right")
    return _save(fig, path)


def write_report(
    out: Path,
    *,
    config: CompareConfig,
    summary_md: str,
    figures: list[Path],
    meta: dict[str, Any],
    pareto_md: str = "",
) -> Path:
    """A self-contained HTML page: the configuration, the summary table, the Pareto-optimal
    settings per family, their trade-off plots and every other figure inline."""

    def html_table(md: str) -> str:
        table = ["<table>"]
        for i, line in enumerate(md.splitlines()):
            if i == 1:
                continue
            cells = [html.escape(c.strip()) for c in line.strip().strip("|").split("|")]
            tag = "th" if i == 0 else "td"
            table.append("<tr>" + "".join(f"<{tag}>{c}</{tag}>" for c in cells) + "</tr>")
        table.append("</table>")
        return "".join(table)

    def inline(figs: list[Path]) -> str:
        imgs = []
        for fig in figs:
            data = base64.b64encode(Path(fig).read_bytes()).decode()
            name = html.escape(Path(fig).name)
            imgs.append(
                f'<figure><img alt="{name}" src="data:image/png;base64,{data}">'
                f"<figcaption>{name}</figcaption></figure>"
            )
        return "".join(imgs)

    pareto_figs = [f for f in figures if Path(f).name.startswith("pareto_")]
    other_figs = [f for f in figures if f not in pareto_figs]
    pareto = ""
    if pareto_md or pareto_figs:
        pareto = (
            "<h2>Trade-offs: artefacts removed against readings lost, per filter family</h2>\n"
            "<p>Means over the drives. A setting is on its family's Pareto front (●) when no "
            "other setting of the family removes at least as many artefacts (mixed, impulse, "
            "garbled readings) for no more lost readings, one of them strictly; "
            "“(all)”: also on the front over every family. Left: valid readings lost; right: "
            "readings on obstacles lost.</p>\n"
            + (html_table(pareto_md) if pareto_md else "")
            + inline(pareto_figs)
        )
    imgs = []
    for fig in other_figs:
        data = base64.b64encode(Path(fig).read_bytes()).decode()
        name = html.escape(Path(fig).name)
        imgs.append(
            f'<figure><img alt="{name}" src="data:image/png;base64,{data}">'
            f"<figcaption>{name}</figcaption></figure>"
        )
    cfg = html.escape(json.dumps(jsonable(dataclasses.asdict(config)), indent=1))
    doc = f"""<!DOCTYPE html>
<html lang="en"><head><meta charset="utf-8"><title>workbench compare</title>
<style>body{{font-family:sans-serif;margin:2em;max-width:1400px}}
table{{border-collapse:collapse;font-size:13px}}
td,th{{border:1px solid #ccc;padding:3px 6px;text-align:right}}
td:first-child,th:first-child{{text-align:left}}
figure{{display:inline-block;margin:1em}}img{{max-width:640px}}
pre{{background:#f6f6f6;padding:1em;font-size:12px}}</style>
</head><body>
<h1>Comparative filter study</h1>
<p>{html.escape(config.description)}</p>
<p>{meta["drives"]} simulated drives × {meta["settings"]} filter settings = {meta["cells"]} cells,
{meta["failed"]} failed; {meta["seconds"]:.0f} s on {meta["workers"]} workers
({html.escape(str(meta["scheduler"]))}). Scores are means over the drives; every cell is in
<a href="results.csv">results.csv</a> and <a href="cells.md">cells.md</a>, the timings in
<a href="timings.csv">timings.csv</a>.</p>
<h2>Summary</h2>
{html_table(summary_md)}
{pareto}
<h2>Removed vs lost, per filter and artifact class</h2>
{"".join(imgs)}
<h2>Configuration</h2>
<pre>{cfg}</pre>
</body></html>
"""
    return write_text_atomic(out / "report.html", doc)
