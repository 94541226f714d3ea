"""The summary the page leads with: what ran, on what input, how long; the filter against the
true labels; every map against the ground truth on disk."""

from __future__ import annotations

import logging
from pathlib import Path
from typing import Any

from workbench.report.formatting import _cm, _esc, _grid, _is_number, _num, _pct, _seconds, _when
from workbench.report.scores import _filter_scores, _map_scores, _truth_for
from workbench.report.sections import _Section

log = logging.getLogger("workbench.report")  # one logger for the package, as before the split


def _rel(path: Any, base: Path) -> str:
    """`path` relative to the folder holding the run `base`, both by their final names (a demo
    writes its report while it stages); a URL or a path elsewhere as it is."""
    from workbench.io.rundirs import final_path

    text = str(path)
    if "://" in text:
        return text
    try:
        return str(final_path(text).resolve().relative_to(final_path(base).resolve().parent))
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
            "observed free ground; the planner check: the map as the Nav2 export writes it, read "
            "back by map_server's rule, occupied cells inflated by a 0.15 m robot, unknown not "
            "passable, reached from the robot's route — obstacles of 5 cm or more blocked, bumps "
            "under the threshold passable</p>"
        )
        rows = []
        for sec, truth, s in maps:
            listed = len(sec.layers.obstacles)
            if s is None:
                why = "no ground truth on disk" if truth is None else "scoring failed"
                rows.append([_esc(sec.title), str(listed), why, "", "", "", "", ""])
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
                    _planner_cell(s.get("planner")),
                ]
            )
        with_fp = any(s is not None and "footprint_recall" in s for _, _, s in maps)
        head = ["map", "obstacles listed", "objects found"]
        head.append("footprint marked" if with_fp else "true steps marked")
        head += ["false obstacle cells", "height RMSE", "bias", "planner (0.15 m robot)"]
        parts.append(_grid(rows, head, num_from=1))
    parts.append("</section>")
    return "".join(parts)


def _planner_cell(p: dict[str, Any] | None) -> str:
    """blocked k of n (reachable: names), bumps passable j of m."""
    if not p:
        return "—"
    text = f"<b>blocked {p['planner_blocked']} of {p['planner_counted']}</b>"
    if p["planner_reachable"]:
        text += f" (reachable: {_esc(', '.join(p['planner_reachable']))})"
    if p["planner_low"]:
        text += f"; bumps passable {p['planner_passable']} of {p['planner_low']}"
    return text
