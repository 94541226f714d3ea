"""Numbers and tables for people: the report's text formatting (no files, no figures).

A value reads as a person writes it (1,826 · 43.33 · 0.0592 · −120; None, NaN and ±inf as an em
dash); tables and grids of such values are HTML strings.
"""

from __future__ import annotations

import html
import math
import time
from typing import Any

import numpy as np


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


def _cm(v: Any, *, sign: bool = False) -> str:
    if not _is_number(v) or not math.isfinite(v):
        return "—"
    return (f"{100 * v:+.2f} cm" if sign else f"{100 * v:.2f} cm").replace("-", "−")


def _m(v: float) -> str:
    """Metres to 2 decimals, without a "-0.00"."""
    text = f"{v:.2f}"
    return "0.00" if text == "-0.00" else text.replace("-", "−")


def _seconds(v: Any) -> str:
    if not _is_number(v) or not math.isfinite(v):
        return "—"
    return f"{v:.1f} s" if v < 120 else f"{v / 60:.1f} min"


def _when(ts: Any) -> str:
    if not isinstance(ts, int | float):
        return "?"
    return time.strftime("%Y-%m-%d %H:%M", time.localtime(ts))


def _bytes(n: Any) -> str:
    if not _is_number(n):
        return "—"
    for unit, scale in (("MB", 1 << 20), ("kB", 1 << 10)):
        if n >= scale:
            return f"{n / scale:.1f} {unit}"
    return f"{int(n)} B"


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
