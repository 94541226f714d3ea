"""Interactive 3D (plotly): the survey cloud and the map, plotly.js inlined once, works offline."""

from __future__ import annotations

import math
import time
from typing import Any

import numpy as np

from workbench.report.formatting import _esc, _m
from workbench.report.sections import _note, _Section

PLOTLY_CONFIG = {"displaylogo": False, "responsive": True, "modeBarButtonsToRemove": ["toImage"]}


def _robust(values: np.ndarray) -> tuple[float, float]:
    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return 0.0, 1.0
    lo, hi = np.percentile(finite, [1, 99])
    return float(lo), float(hi if hi > lo else lo + 1e-3)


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
