"""The run report: one self-contained HTML file that leads with the results.

Order of the page: a summary (what ran, on what input, how long; the filter's scores and the
map against the ground truth when the truth is on disk), then the key figures and an
interactive 3D view of the survey cloud and of the map (plotly, inlined once, works offline),
then the details of every step (all figures, results tables) with the configuration, the
outputs and the manifests collapsed. Images are PNG data URIs; every output in the manifests
is linked by its path relative to the report.

Scores come from `workbench.metrics` (the one reading scorer and the one map scorer): this
module only calls them. Renders of clouds use every point, so their legend counts are those of
`workbench render`; a render that `workbench render` already wrote into the run (recorded in
its manifest, hash checked) is embedded as it is.
"""

from __future__ import annotations

import base64
import html
import json
import logging
import math
import tempfile
import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["write_report"]

log = logging.getLogger(__name__)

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


# -- numbers for people -------------------------------------------------------------------------
def _esc(value: Any) -> str:
    return html.escape(str(value), quote=True)


def _num(v: Any) -> str:
    """A value as a person reads it: 1,826 · 43.33 · 0.0592 · −120 (not -119.99999999999999);
    None, NaN and ±inf as an em dash."""
    if v is None:
        return "—"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, int | np.integer):
        return f"{int(v):,}" if abs(int(v)) >= 10_000 else str(int(v))
    if isinstance(v, float | np.floating):
        v = float(v)
        if not math.isfinite(v):
            return "—"
        if v == 0:
            return "0"
        if abs(v) >= 1e5:
            return f"{v:,.0f}"
        text = f"{v:.4g}"
        if "e" in text:  # tiny values: keep 3 significant digits in scientific notation
            text = f"{v:.3g}"
        return text.replace("-", "−")
    if isinstance(v, list | tuple):
        return ", ".join(_num(x) for x in v)
    return str(v)


def _pct(v: Any, digits: int = 1) -> str:
    if v is None or not isinstance(v, int | float) or not math.isfinite(v):
        return "—"
    return f"{100 * v:.{digits}f} %"


def _flatten(d: Any, prefix: str = "") -> list[tuple[str, Any]]:
    rows: list[tuple[str, Any]] = []
    if isinstance(d, dict):
        for k, v in d.items():
            rows += _flatten(v, f"{prefix}.{k}" if prefix else str(k))
    elif isinstance(d, list) and d and all(isinstance(v, int | float | str | bool) for v in d):
        rows.append((prefix, list(d)))
    elif isinstance(d, list):
        rows.append((prefix, f"[{len(d)} items]"))
    else:
        rows.append((prefix, d))
    return rows


def _is_number(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _table(rows: list[tuple[str, Any]], head: tuple[str, str] = ("key", "value")) -> str:
    if not rows:
        return '<p class="muted">none</p>'
    out = [f"<table><tr><th>{_esc(head[0])}</th><th>{_esc(head[1])}</th></tr>"]
    for k, v in rows:
        cls = " class=num" if _is_number(v) else ""
        out.append(f"<tr><td>{_esc(k)}</td><td{cls}>{_esc(_num(v))}</td></tr>")
    out.append("</table>")
    return "".join(out)


def _grid(rows: list[list[str]], head: list[str], num_from: int = 1) -> str:
    """A table of already formatted cells; columns from `num_from` on are right-aligned."""
    th = "".join(f"<th>{h}</th>" for h in head)
    body = []
    for row in rows:
        cells = "".join(
            f"<td class=num>{c}</td>" if k >= num_from else f"<td>{c}</td>"
            for k, c in enumerate(row)
        )
        body.append(f"<tr>{cells}</tr>")
    return f"<table><tr>{th}</tr>{''.join(body)}</table>"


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
            and all(all(_is_number(x) or x is None for x in v.values()) for v in inner)
        ):
            cols = sorted({k for v in inner for k in v})
            rows = [
                [_esc(name), *(_esc(_num(row.get(c))) if c in row else "" for c in cols)]
                for name, row in value.items()
            ]
            parts.append(f"<h3>{_esc(group)}</h3>" + _grid(rows, ["", *map(_esc, cols)]))
        else:
            parts.append(f"<h3>{_esc(group)}</h3>{_table(_flatten(value))}")
    return "".join(parts)


# -- figures ------------------------------------------------------------------------------------
def _data_uri(path: Path) -> str:
    return "data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii")


@dataclass
class _Figure:
    caption: str
    path: Path
    key: bool  # shown among the key figures at the top


class _Figures:
    """Makes figures into a scratch folder and keeps them for embedding."""

    def __init__(self, scratch: Path, section: str, renders: dict[tuple[str, str], Path]) -> None:
        self.scratch = scratch
        self.section = section
        self.renders = renders  # (colour, view) -> a render `workbench render` wrote
        self.items: list[_Figure] = []
        self.failures: list[str] = []

    def add(self, caption: str, make: Any, name: str, *, key: bool = False) -> None:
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
        _note(f"report: {self.section}: {name} ({time.monotonic() - start:.1f} s)")
        self.items.append(_Figure(caption, path, key))

    def add_render(
        self, caption: str, make: Any, name: str, colour: str, view: str, *, key: bool = False
    ) -> None:
        """A render: the one `workbench render` wrote with this colour and view, else drawn."""
        done = self.renders.get((colour, view))
        if done is not None:
            self.items.append(_Figure(f"{caption} ({done.name})", done, key))
            return
        self.add(caption, make, name, key=key)


def _note(text: str) -> None:
    from workbench.progress import note

    note(text)


def _recorded_renders(run_dir: Path, manifest: dict[str, Any]) -> dict[tuple[str, str], Path]:
    """Renders recorded in the manifest whose file is still the one recorded (sha256)."""
    from workbench.manifest import file_sha256

    found: dict[tuple[str, str], Path] = {}
    for rel, info in sorted(manifest.get("outputs", {}).items()):
        if info.get("kind") != "render":
            continue
        path = run_dir / rel
        if not path.exists() or file_sha256(path) != info.get("sha256"):
            continue
        found[(str(info.get("color") or "height"), str(info.get("view") or ""))] = path
    return found


def _filtered_log(run_dir: Path) -> tuple[Path | None, Any]:
    from workbench.io.rangelog import load_range_log

    for p in sorted(run_dir.glob("filtered*.npz")):
        try:
            block = load_range_log(p)
        except ValueError:
            continue
        if block.keep is not None:
            return p, block
    return None, None


def _with_keep(cloud: dict[str, np.ndarray], filtered: Any) -> dict[str, np.ndarray]:
    """The cloud with the filter's `keep` of its reading (scan, beam), when they line up."""
    if filtered is None or "scan" not in cloud or "beam" not in cloud:
        return cloud
    s, b = np.asarray(cloud["scan"]), np.asarray(cloud["beam"])
    grid = filtered.keep
    if s.size and (s < grid.shape[0]).all() and (b < grid.shape[1]).all():
        return dict(cloud, keep=grid[s, b].astype(np.uint8))
    return cloud


def _section_figures(sec: _Section, figs: _Figures, size: tuple[int, int]) -> None:
    from workbench.viz.plots import plot_height_map, plot_obstacle_map, plot_range_time
    from workbench.viz.renders import render_cloud, render_map

    run = sec.run
    cloud = sec.cloud
    filtered_path, filtered = sec.filtered_path, sec.filtered
    labels = np.asarray(cloud.get("label", np.full(1, 255))) if cloud is not None else None
    if cloud is not None:
        has_keep = "keep" in cloud and (np.asarray(cloud["keep"]) == 0).any()
        if not has_keep:  # else the filter decision below shows the cloud
            figs.add_render(
                "Cloud coloured by height (iso view)",
                lambda p: render_cloud(cloud, p, color="height", view="iso", size=size),
                "cloud-height",
                "height",
                "",
                key=sec.layers is None,
            )
        if has_keep:
            figs.add_render(
                "Filter decision: kept and removed readings"
                + (
                    " by their true class (removed points drawn larger)"
                    if (labels != 255).any()
                    else ""
                ),
                lambda p: render_cloud(cloud, p, color="keep", view="iso", size=size),
                "cloud-keep",
                "keep",
                "",
                key=True,
            )
        elif (labels != 255).any():
            figs.add_render(
                "Ground-truth labels of the readings (artifacts drawn larger)",
                lambda p: render_cloud(cloud, p, color="label", view="iso", size=size),
                "cloud-label",
                "label",
                "",
            )
        if "class" in cloud:
            figs.add_render(
                "Points by obstacle-map class (eq. 13 memory of their cell)",
                lambda p: render_cloud(cloud, p, color="class", view="top", size=size),
                "cloud-class",
                "class",
                "top",
            )
    block = filtered if filtered is not None else run.load_block()
    if block is not None:
        caption = "Range over time in chosen beams (paper Fig. 4/5 style)"
        if filtered is not None:
            caption += f", before and after the filter of {filtered_path.name}"
        figs.add(
            caption, lambda p: plot_range_time(block, p), "range-time", key=filtered is not None
        )
    layers = sec.layers
    if layers is not None:
        has_memory = "memory" in layers.layers
        if has_memory:
            figs.add(
                "Obstacle memory (eq. 13) with obstacle ids",
                lambda p: plot_obstacle_map(layers, p),
                "obstacle-map",
                key=True,
            )
        figs.add(
            "Height map with obstacle outlines (north up)",
            lambda p: plot_height_map(layers, p),
            "height-map",
            key=not has_memory,
        )
        top = (
            "Height map, top view (obstacles red)",
            lambda p: render_map(layers, p, view="top", size=size),
            "map-top",
        )
        if cloud is None:  # a run's own "height" render is its cloud's when it has one
            figs.add_render(*top, "height", "")
        else:
            figs.add(*top)
        figs.add(
            "Height map as a terrain surface",
            lambda p: render_map(layers, p, view="iso", size=size),
            "map-iso",
        )


# -- the run's sections -------------------------------------------------------------------------
@dataclass
class _Section:
    dir: Path
    title: str
    anchor: str
    run: Any
    manifest: dict[str, Any]
    cloud: dict[str, np.ndarray] | None = None
    filtered_path: Path | None = None
    filtered: Any = None
    layers: Any = None
    figures: list[_Figure] = field(default_factory=list)
    failures: list[str] = field(default_factory=list)

    @property
    def command(self) -> str:
        return str(self.manifest.get("command", "?"))


def _section_dirs(run_dir: Path) -> list[Path]:
    """The run directory itself and every sub-folder with its own manifest (a demo's steps)."""
    dirs = [run_dir]
    dirs += sorted(p for p in run_dir.iterdir() if p.is_dir() and (p / "manifest.json").exists())
    return dirs


def _load_section(sec_dir: Path, run_dir: Path, k: int) -> _Section:
    from workbench.io.runs import find_run

    run = find_run(sec_dir)
    sec = _Section(
        dir=sec_dir,
        title="run" if sec_dir == run_dir else sec_dir.name,
        anchor=f"s{k}",
        run=run,
        manifest=run.manifest,
    )
    sec.filtered_path, sec.filtered = _filtered_log(sec_dir)
    cloud = run.load_cloud()
    sec.cloud = _with_keep(cloud, sec.filtered) if cloud is not None else None
    sec.layers = run.load_map()
    return sec


# -- scores: calls into the one scorer ----------------------------------------------------------
def _filter_scores(sec: _Section) -> dict[str, Any] | None:
    """The filter's decision against the labels (readings with a range are scored)."""
    from workbench.metrics import reading_metrics

    block = sec.filtered
    if block is None or block.labels is None:
        return None
    return reading_metrics(block.labels, block.keep, valid_mask=np.isfinite(block.ranges))


class _DiskTruth:
    """The ground truth a simulated run wrote (`ground_truth.npz`) in the shape the map scorer
    reads a scene's truth: the true grid looked up at the map's cell centres, the objects."""

    def __init__(self, path: Path) -> None:
        with np.load(path, allow_pickle=False) as npz:
            self.heights = np.asarray(npz["heights"], np.float64)
            self.obstacle = np.asarray(npz["obstacle"])
            self.object_ids = np.asarray(npz["object_ids"])
            self.origin = np.asarray(npz["origin"], np.float64)
            self.cell = float(npz["cell"])
            self.objects = json.loads(str(npz["objects"])) if "objects" in npz.files else []
        self.path = path

    def ground_truth(self, origin: Any, cell: float, shape: tuple[int, int]) -> Any:
        from types import SimpleNamespace

        idx = []
        for axis in (0, 1):
            centres = origin[axis] + (np.arange(shape[axis]) + 0.5) * cell
            i = np.floor((centres - self.origin[axis]) / self.cell).astype(np.int64)
            idx.append(i)
        ok_x = (idx[0] >= 0) & (idx[0] < self.heights.shape[0])
        ok_y = (idx[1] >= 0) & (idx[1] < self.heights.shape[1])
        ix, iy = (
            np.clip(idx[0], 0, self.heights.shape[0] - 1),
            np.clip(idx[1], 0, self.heights.shape[1] - 1),
        )
        inside = ok_x[:, None] & ok_y[None, :]
        pick = np.ix_(ix, iy)
        return SimpleNamespace(
            heights=np.where(inside, self.heights[pick], np.nan),
            obstacle=np.where(inside, self.obstacle[pick], 0).astype(self.obstacle.dtype),
            object_ids=np.where(inside, self.object_ids[pick], 0).astype(self.object_ids.dtype),
        )

    def objects_truth(self) -> list[dict[str, Any]]:
        return list(self.objects)


def _truth_for(sec: _Section, by_dir: dict[Path, _Section]) -> Path | None:
    """The ground truth of a map's input: its own run's, or that of the run it was made from."""
    if sec.run.ground_truth is not None:
        return sec.run.ground_truth
    source = str(sec.manifest.get("inputs", {}).get("source", ""))
    if "://" in source:
        source = source.split("://", 1)[1]
    if source:
        candidate = Path(source).parent / "ground_truth.npz"
        if candidate.exists():
            return candidate
    return None


def _map_scores(sec: _Section, truth: Path) -> dict[str, Any]:
    """The map against the truth on disk, scored by the one map scorer."""
    from workbench.metrics import map_metrics, map_truth

    threshold = float(sec.layers.meta.get("config", {}).get("terrain", {}).get("threshold", 0.04))
    truth_grid = map_truth(_DiskTruth(truth), sec.layers)
    return map_metrics(sec.layers, truth_grid, threshold=threshold)


# -- summary ------------------------------------------------------------------------------------
def _when(ts: Any) -> str:
    if not isinstance(ts, int | float):
        return "?"
    return time.strftime("%Y-%m-%d %H:%M", time.localtime(ts))


def _seconds(v: Any) -> str:
    if not _is_number(v) or not math.isfinite(v):
        return "—"
    return f"{v:.1f} s" if v < 120 else f"{v / 60:.1f} min"


def _rel(path: Any, base: Path) -> str:
    text = str(path)
    if "://" in text:
        return text
    try:
        return str(Path(text).resolve().relative_to(base.resolve().parent))
    except ValueError:
        return text


def _what(sec: _Section) -> tuple[str, str, Any]:
    """(input, result in a few words, seconds) of a section."""
    m = sec.manifest
    inputs = m.get("inputs", {})
    res = m.get("results", {})
    base = sec.dir
    inp = inputs.get("source") or inputs.get("input") or inputs.get("scene") or ""
    inp = _rel(inp, base) if inp else "—"
    if inputs.get("plan"):
        inp += f", plan {Path(str(inputs['plan'])).name}"
    cmd = sec.command
    r = res.get(cmd, {}) if isinstance(res.get(cmd), dict) else {}
    if cmd in ("survey", "drive") and r:
        words = f"{_num(r.get('scans'))} scans, {_num(r.get('points'))} points"
        if r.get("data_seconds"):
            words += f", {_num(r['data_seconds'])} s of data"
        labels = r.get("labels") or {}
        arts = [f"{k} {_num(v)}" for k, v in labels.items() if k != "valid" and v]
        if arts:
            words += " (true artifacts: " + ", ".join(arts) + ")"
        return inp, words, r.get("wall_seconds")
    if cmd == "map" and r:
        cells = r.get("cells") or []
        words = (
            f"{_num(r.get('obstacles'))} obstacles, {_num(r.get('cells_known'))} cells known"
            + (f" of {cells[0]} × {cells[1]}" if len(cells) == 2 else "")
            + f", {_num(r.get('scans'))} scans"
        )
        return inp, words, r.get("seconds")
    if cmd == "demo":
        steps = res.get("step_seconds", {})
        words = ", ".join(f"{k} {_seconds(v)}" for k, v in steps.items())
        return inp, words or "—", sum(v for v in steps.values() if _is_number(v)) or None
    return inp, "—", None


def _summary(run_dir: Path, sections: list[_Section]) -> str:
    root = sections[0]
    m = root.manifest
    parts = ['<section class="summary" id="summary"><h2>Summary</h2>']
    argv = " ".join(m.get("argv", [])[1:]) if m.get("argv") else ""
    lead = f"<b>{_esc(root.command)}</b>"
    _, _, total = _what(root)
    if total:
        lead += f" took <b>{_seconds(total)}</b>"
    lead += f", finished {_esc(_when(m.get('finished')))}"
    if argv:
        lead += f" — <code>workbench {_esc(argv)}</code>"
    parts.append(f'<p class="lead">{lead}</p>')

    rows = []
    for sec in sections:
        inp, words, seconds = _what(sec)
        if sec is root and len(sections) > 1 and sec.command != "demo":
            continue
        later = [h.get("command") for h in sec.manifest.get("history", []) if h.get("command")]
        cmd = _esc(sec.command) + (
            f' <span class="muted">+ {_esc(", ".join(dict.fromkeys(later)))}</span>'
            if later
            else ""
        )
        rows.append(
            [
                f'<a href="#{sec.anchor}">{_esc(sec.title)}</a>',
                cmd,
                _esc(inp),
                _esc(words),
                _seconds(seconds),
            ]
        )
    parts.append("<h3>What ran</h3>")
    parts.append(_grid(rows, ["step", "command", "input", "result", "time"], num_from=4))

    scored = [(sec, _filter_scores(sec)) for sec in sections]
    scored = [(sec, s) for sec, s in scored if s is not None]
    if scored:
        parts.append(
            "<h3>Filter against the true labels</h3>"
            '<p class="muted">every reading with a range scored by '
            "<code>workbench.metrics.reading_metrics</code>; “removed” is the share of that "
            "class the filter rejected</p>"
        )
        rows = []
        for sec, s in scored:
            chain = sec.filtered.meta.get("filter", {}).get("chain")
            name = " + ".join(f.get("method", "?") for f in chain) if chain else "filter"
            rows.append(
                [
                    f"{_esc(sec.title)}/{_esc(sec.filtered_path.name)} ({_esc(name)})",
                    f"{_pct(s.get('mixed_removed'))} of {_num(s.get('n_mixed'))}",
                    f"{_pct(s.get('impulse_removed'))} of {_num(s.get('n_impulse'))}",
                    f"{_pct(s.get('valid_lost'), 2)} of {_num(s.get('n_valid'))}",
                    _num(s.get("precision")),
                    _num(s.get("recall")),
                    _num(s.get("f1")),
                ]
            )
        head = ["log", "mixed removed", "impulses removed", "valid lost"]
        parts.append(_grid(rows, [*head, "precision", "recall", "F1"]))

    maps = []
    by_dir = {sec.dir: sec for sec in sections}
    for sec in sections:
        if sec.layers is None:
            continue
        truth = _truth_for(sec, by_dir)
        scores = None
        if truth is not None:
            try:
                scores = _map_scores(sec, truth)
            except Exception as err:  # the summary must not lose the report
                log.warning("report: scoring %s against %s failed: %s", sec.title, truth, err)
        maps.append((sec, truth, scores))
    if maps:
        parts.append(
            "<h3>Maps against the ground truth</h3>"
            '<p class="muted">scored by the map scorer on the truth the simulation wrote '
            "(ground_truth.npz): static obstacles seen (≥ 3 observed cells) and found (an "
            "obstacle cell on or next to them; strict: at least half of their true obstacle cells "
            "marked); true steps of the height field with an obstacle "
            "cell within one cell; obstacle cells on observed flat ground; height error on "
            "observed free ground</p>"
        )
        rows = []
        for sec, truth, s in maps:
            listed = len(sec.layers.obstacles)
            if s is None:
                why = "no ground truth on disk" if truth is None else "scoring failed"
                rows.append([_esc(sec.title), str(listed), why, "", "", "", ""])
                continue
            footprint = s.get("footprint_recall", s.get("step_recall"))
            rows.append(
                [
                    f'<a href="#{sec.anchor}">{_esc(sec.title)}</a>'
                    f' <span class="muted">({_esc(_rel(truth, run_dir))})</span>',
                    str(listed),
                    f"<b>{_num(s.get('objects_found'))} of {_num(s.get('objects_seen'))}</b>"
                    f" (strict: {_num(s.get('objects_found_strict'))})",
                    _pct(footprint),
                    f"{_num(s.get('false_obstacles'))} ({_pct(s.get('false_obstacle_fraction'), 2)})",
                    _cm(s.get("height_rmse_m")),
                    _cm(s.get("height_bias_m"), sign=True),
                ]
            )
        with_fp = any(s is not None and "footprint_recall" in s for _, _, s in maps)
        head = ["map", "obstacles listed", "objects found"]
        head.append("footprint marked" if with_fp else "true steps marked")
        parts.append(
            _grid(rows, [*head, "false obstacle cells", "height RMSE", "bias"], num_from=1)
        )
    parts.append("</section>")
    return "".join(parts)


def _cm(v: Any, *, sign: bool = False) -> str:
    if not _is_number(v) or not math.isfinite(v):
        return "—"
    return (f"{100 * v:+.2f} cm" if sign else f"{100 * v:.2f} cm").replace("-", "−")


# -- interactive 3D (plotly) --------------------------------------------------------------------
PLOTLY_CONFIG = {"displaylogo": False, "responsive": True, "modeBarButtonsToRemove": ["toImage"]}


def _robust(values: np.ndarray) -> tuple[float, float]:
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return 0.0, 1.0
    lo, hi = np.percentile(finite, [1, 99])
    return float(lo), float(hi if hi > lo else lo + 1e-3)


def _m(v: float) -> str:
    """Metres to 2 decimals, without a "-0.00"."""
    text = f"{v:.2f}"
    return "0.00" if text == "-0.00" else text.replace("-", "−")


def _plotly_cloud(cloud: dict[str, np.ndarray], max_points: int, div_id: str) -> tuple[str, str]:
    import plotly.graph_objects as go
    import plotly.io as pio

    n = int(np.shape(cloud["x"])[0])
    idx = np.linspace(0, n - 1, min(n, max_points)).astype(np.int64) if n else np.zeros(0, int)
    x, y, z = (np.asarray(cloud[k], np.float32)[idx] for k in ("x", "y", "z"))
    lo, hi = _robust(z)
    # frame the data, not its far impulses: the box spans 0.5 … 99.5 % of the points (+5 %)
    box = []
    for v in (x, y, z):
        a, b = np.percentile(v, [0.5, 99.5]) if v.size else (0.0, 1.0)
        pad = 0.05 * max(float(b - a), 0.1)
        box.append((float(a - pad), float(b + pad)))
    outside = int(
        (
            ~np.all([(v >= a) & (v <= b) for v, (a, b) in zip((x, y, z), box, strict=True)], axis=0)
        ).sum()
    )
    span = [b - a for a, b in box]
    scale = max(span)
    fig = go.Figure(
        go.Scatter3d(
            x=x,
            y=y,
            z=z,
            mode="markers",
            marker={
                "size": 1.6,
                "color": z,
                "colorscale": "Viridis",
                "cmin": lo,
                "cmax": hi,
                "colorbar": {"title": {"text": "z (m)"}, "thickness": 14},
            },
            hovertemplate="x %{x:.2f} m<br>y %{y:.2f} m<br>z %{z:.3f} m<extra></extra>",
        )
    )
    fig.update_layout(
        template="none",
        height=560,
        margin={"l": 0, "r": 0, "t": 10, "b": 0},
        scene_camera={"eye": {"x": -0.75, "y": -1.1, "z": 0.7}},
        scene={
            "aspectmode": "manual",
            "aspectratio": {"x": span[0] / scale, "y": span[1] / scale, "z": span[2] / scale},
            "xaxis": {"title": {"text": "x (m)"}, "range": list(box[0])},
            "yaxis": {"title": {"text": "y (m)"}, "range": list(box[1])},
            "zaxis": {"title": {"text": "z (m)"}, "range": list(box[2])},
        },
    )
    div = pio.to_html(
        fig, include_plotlyjs=False, full_html=False, div_id=div_id, config=PLOTLY_CONFIG
    )
    step = n / max(len(idx), 1)
    caption = (
        f"{len(idx):,} of {n:,} points shown"
        + (f" (every {step:.3g}th point)" if len(idx) < n else " (all)")
        + f"; colour: height z, clipped to its 1st–99th percentile ({_m(lo)} … {_m(hi)} m); "
        f"the box frames 99 % of them, {outside:,} far points (impulses, distant returns) lie "
        "outside it. Drag to turn, scroll to zoom, double-click to reset."
    )
    return div, caption


def _plotly_map(layers: Any, div_id: str, max_cells: int = 300) -> tuple[str, str]:
    import plotly.graph_objects as go
    import plotly.io as pio

    name = "height_smoothed" if "height_smoothed" in layers.layers else "height"
    h = np.asarray(layers.layers[name], np.float64)
    n_x, n_y = h.shape
    stride = max(1, math.ceil(max(n_x, n_y) / max_cells))
    xc = layers.origin[0] + (np.arange(0, n_x, stride) + 0.5) * layers.cell
    yc = layers.origin[1] + (np.arange(0, n_y, stride) + 0.5) * layers.cell
    hs = h[::stride, ::stride]
    lo, hi = _robust(hs)
    traces = [
        go.Surface(
            x=xc.astype(np.float32),
            y=yc.astype(np.float32),
            z=hs.T.astype(np.float32),  # plotly's surface z is indexed [y][x]
            colorscale="Viridis",
            cmin=lo,
            cmax=hi,
            colorbar={"title": {"text": "height (m)"}, "thickness": 14},
            name=name,
            hovertemplate="x %{x:.2f} m<br>y %{y:.2f} m<br>height %{z:.3f} m<extra></extra>",
        )
    ]
    n_obstacle = 0
    if "memory" in layers.layers:
        mem = np.asarray(layers.layers["memory"])
        m, k = np.nonzero(mem >= 1)
        n_obstacle = int(m.size)
        if m.size:
            pick = np.linspace(0, m.size - 1, min(m.size, 20_000)).astype(np.int64)
            m, k = m[pick], k[pick]
            traces.append(
                go.Scatter3d(
                    x=(layers.origin[0] + (m + 0.5) * layers.cell).astype(np.float32),
                    y=(layers.origin[1] + (k + 0.5) * layers.cell).astype(np.float32),
                    z=np.nan_to_num(h[m, k], nan=0.0).astype(np.float32) + 0.01,
                    mode="markers",
                    marker={"size": 2, "color": "#d62728"},
                    name="obstacle cells",
                    hovertemplate="obstacle cell<br>x %{x:.2f} m<br>y %{y:.2f} m<extra></extra>",
                )
            )
    ex, ey = n_x * layers.cell, n_y * layers.cell
    ez = max(hi - lo, 0.05)
    exaggeration = 3.0
    scale = max(ex, ey)
    fig = go.Figure(traces)
    fig.update_layout(
        template="none",
        height=560,
        margin={"l": 0, "r": 0, "t": 10, "b": 0},
        showlegend=n_obstacle > 0,
        legend={"x": 0.01, "y": 0.99},
        scene_camera={"eye": {"x": -0.75, "y": -1.1, "z": 0.7}},
        scene={
            "aspectmode": "manual",
            "aspectratio": {"x": ex / scale, "y": ey / scale, "z": exaggeration * ez / scale},
            "xaxis": {"title": {"text": "x (m)"}},
            "yaxis": {"title": {"text": "y (m)"}},
            "zaxis": {"title": {"text": "height (m)"}},
        },
    )
    div = pio.to_html(
        fig, include_plotlyjs=False, full_html=False, div_id=div_id, config=PLOTLY_CONFIG
    )
    caption = (
        f"The {name.replace('_', ' ')} layer as a surface ({len(xc)} × {len(yc)} of "
        f"{n_x} × {n_y} cells of {100 * layers.cell:g} cm"
        + ("" if stride == 1 else f", one in {stride} along each axis")
        + f"), heights ×{exaggeration:g}, colour clipped to the 1st–99th "
        f"percentile ({_m(lo)} … {_m(hi)} m); red: obstacle cells (memory ≥ 1, {n_obstacle:,})."
        " Unknown cells are holes."
    )
    return div, caption


def _interactive(sections: list[_Section], max_points: int) -> str:
    """The survey cloud and the map as plotly 3D views, plotly.js inlined once."""
    import plotly.offline

    cloud_sec = next(
        (s for s in sections if s.cloud is not None and s.command == "survey"),
        next((s for s in sections if s.cloud is not None), None),
    )
    map_sec = next(
        (s for s in sections if s.layers is not None and s.command == "map"),
        next((s for s in sections if s.layers is not None), None),
    )
    if cloud_sec is None and map_sec is None:
        return ""
    parts = [
        "<h2 id=interactive>Interactive 3D</h2>",
        f"<script>{plotly.offline.get_plotlyjs()}</script>",
    ]
    for sec, make, what in (
        (cloud_sec, lambda s: _plotly_cloud(s.cloud, max_points, "plot-cloud"), "cloud"),
        (map_sec, lambda s: _plotly_map(s.layers, "plot-map"), "map"),
    ):
        if sec is None:
            continue
        start = time.monotonic()
        div, caption = make(sec)
        _note(f"report: interactive {what} of {sec.title} ({time.monotonic() - start:.1f} s)")
        parts.append(
            f'<figure class="wide">{div}<figcaption><b>{_esc(sec.title)}</b>: '
            f"{_esc(caption)}</figcaption></figure>"
        )
    return "".join(parts)


# -- details ------------------------------------------------------------------------------------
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


def _bytes(n: Any) -> str:
    if not _is_number(n):
        return "—"
    for unit, scale in (("MB", 1 << 20), ("kB", 1 << 10)):
        if n >= scale:
            return f"{n / scale:.1f} {unit}"
    return f"{int(n)} B"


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


def _figure_html(f: _Figure, section: str | None = None) -> str:
    caption = (f"<b>{_esc(section)}</b>: " if section else "") + _esc(f.caption)
    return (
        f'<figure><img src="{_data_uri(f.path)}" alt="{_esc(f.caption)}">'
        f"<figcaption>{caption}</figcaption></figure>"
    )


# -- the report ---------------------------------------------------------------------------------
def write_report(
    run_dir: str | Path,
    *,
    out: str | Path | None = None,
    size: tuple[int, int] = (960, 720),
    max_points: int = 60_000,
    interactive: bool = True,
) -> Path:
    """Write RUN_DIR/report.html (or `out`) and return its path.

    One HTML file, no external resources: figures are PNG data URIs, plotly.js is inlined once
    for the interactive 3D views; every output in the manifests of RUN_DIR and its step folders
    is linked by its path relative to the report. `max_points` bounds the points of the
    interactive cloud (a uniform subsample, its count stated); the PNG renders use every point.
    Progress goes to stderr (`workbench.progress`). The manifest of RUN_DIR records the report.
    """
    from workbench.atomic import write_text_atomic
    from workbench.manifest import Manifest

    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        msg = f"{run_dir}: not a run directory"
        raise FileNotFoundError(msg)
    out = Path(out) if out is not None else run_dir / "report.html"
    start = time.monotonic()
    dirs = _section_dirs(run_dir)
    _note(f"report: {len(dirs)} section(s) of {run_dir} …")
    with tempfile.TemporaryDirectory(prefix="report-") as scratch:
        sections = [_load_section(d, run_dir, k) for k, d in enumerate(dirs)]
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
        title = f"Turret workbench report — {run_dir.resolve().name}"
        doc = (
            '<!DOCTYPE html>\n<html lang="en"><head><meta charset="utf-8">'
            '<meta name="viewport" content="width=device-width, initial-scale=1">'
            f"<title>{_esc(title)}</title><style>{CSS}</style></head><body>"
            f'<h1>{_esc(title)}</h1><p class="muted">{_esc(run_dir.resolve())}</p>'
            f"{summary}{key_html}{live}"
            f'<h2 id="details">Details</h2><nav><ul>{toc}</ul></nav>{details}</body></html>\n'
        )
    write_text_atomic(out, doc)
    manifest = Manifest(run_dir, "report")
    manifest.add_output(out, "report")
    manifest.write()
    _note(f"report: {out} ({_bytes(out.stat().st_size)}) in {time.monotonic() - start:.1f} s")
    return out
