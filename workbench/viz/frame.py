"""The picture frame the renderers share: a picture is a frame around the render, never drawn
over the data.

`layout` places the title band, the legend panel and the render's viewport; `ground_grid` the
metre grid on the ground of a 3D view; `frame_view` both, with the camera, for the points of a
picture; `compose` draws the render into its frame (title, the
legend panel with swatches and the colour bar, the grid's labels; metre ticks, a scale bar and a
north arrow round a top view); `save_png` writes the picture atomically.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from workbench.atomic import atomic_path
from workbench.viz.camera import Camera, bounds, camera_for, nice_step, project
from workbench.viz.colours import BACKGROUND, Legend, fmt_m, ground_level

__all__ = [
    "GRID_RGB",
    "Frame",
    "Layout",
    "compose",
    "frame_view",
    "grid_geometry",
    "ground_grid",
    "layout",
    "save_png",
]


def load_font(size: int) -> Any:
    from matplotlib import get_data_path
    from PIL import ImageFont

    return ImageFont.truetype(str(Path(get_data_path()) / "fonts" / "ttf" / "DejaVuSans.ttf"), size)


# -- layout: the picture is a frame around the render, never drawn over the data ---------------


@dataclass(frozen=True)
class Layout:
    """Where things go in a (width, height) picture: the title band on top, the legend panel on
    the right, the render in `viewport` (x0, y0, w, h); top views get margins for metre ticks."""

    size: tuple[int, int]
    viewport: tuple[int, int, int, int]
    panel_x: int
    header: int
    scale: float
    font_px: int
    small_px: int
    pad: int

    @property
    def view_size(self) -> tuple[int, int]:
        return self.viewport[2], self.viewport[3]


def layout(size: tuple[int, int], *, top: bool, extent: np.ndarray | None = None) -> Layout:
    """The layout; a top view's viewport takes the aspect of the data's `extent` (dx, dy m), so
    the frame and its ticks hug the map instead of a band of empty background."""
    w, h = size
    s = max(w, h) / 1024
    font_px, small_px = max(10, round(15 * s)), max(9, round(12 * s))
    pad = max(4, round(10 * s))
    header = font_px + 2 * pad
    panel = min(max(round(250 * s), 12 * small_px), int(w * 0.42))
    left = 5 * small_px + pad if top else pad
    bottom = 2 * small_px + 3 * pad if top else pad
    vw = max(16, w - panel - left - pad)
    vh = max(16, h - header - bottom)
    x0, y0 = left, header
    if top and extent is not None and extent[0] > 0 and extent[1] > 0:
        aspect = float(extent[0] / extent[1])
        if vw / vh > aspect:
            new_w = max(16, round(vh * aspect))
            x0, vw = x0 + (vw - new_w) // 2, new_w
        else:
            new_h = max(16, round(vw / aspect))
            y0, vh = y0 + (vh - new_h) // 2, new_h
    return Layout(size, (x0, y0, vw, vh), w - panel, header, s, font_px, small_px, pad)


def ground_grid(
    lo: np.ndarray, hi: np.ndarray, z: float, camera: Camera, vsize: tuple[int, int]
) -> tuple[np.ndarray, float, list[tuple[np.ndarray, str]]]:
    """Segments (k, 2, 3) of a metre grid on the ground (z) over the data's robust bounds, its
    step (m), and labels (xyz, text): the x values along one long edge and the y values along
    one short edge (of the two, the edge whose labels fall inside the picture; the eye's side
    first), and the axis names."""
    span_x, span_y = float(hi[0] - lo[0]), float(hi[1] - lo[1])
    step = max(nice_step(min(span_x, span_y), 4), nice_step(max(span_x, span_y), 12))
    x0, x1, y0, y1 = float(lo[0]), float(hi[0]), float(lo[1]), float(hi[1])
    xs = np.arange(np.ceil(x0 / step), np.floor(x1 / step) + 1) * step
    ys = np.arange(np.ceil(y0 / step), np.floor(y1 / step) + 1) * step
    # the lines at round metres, and the border of the framed box
    segs = [((x, y0, z), (x, y1, z)) for x in (x0, *xs, x1)]
    segs += [((x0, y, z), (x1, y, z)) for y in (y0, *ys, y1)]
    off = 0.04 * max(span_x, span_y) + 0.05
    a = np.deg2rad(camera.azim)
    digits = tick_digits(step)

    def pick(candidates: list[list[tuple[np.ndarray, str]]]) -> list[tuple[np.ndarray, str]]:
        def inside(labels: list[tuple[np.ndarray, str]]) -> int:
            uv = project(camera, vsize, np.array([p for p, _ in labels]))
            ok = np.isfinite(uv).all(axis=1)
            ok &= (uv[:, 0] > 20) & (uv[:, 0] < vsize[0] - 20) & (uv[:, 1] > 8)
            return int((ok & (uv[:, 1] < vsize[1] - 8)).sum())

        near, far = candidates
        # the eye's side (in front of the data) unless most of its labels fall off the picture
        return near if inside(near) >= 0.6 * max(inside(far), 1) else far

    near_y = [y0 - off, y1 + off] if np.sin(a) < 0 else [y1 + off, y0 - off]
    near_x = [x1 + off, x0 - off] if np.cos(a) > 0 else [x0 - off, x1 + off]
    x_sets = [
        [(np.array([x, yy, z]), fmt_m(x, digits)) for x in xs]
        + [(np.array([(x0 + x1) / 2, yy + 2.2 * off * np.sign(yy - y0 - 1e-9), z]), "x (m)")]
        for yy in near_y
    ]
    y_sets = [
        [(np.array([xx, y, z]), fmt_m(y, digits)) for y in ys]
        + [(np.array([xx + 2.2 * off * np.sign(xx - x0 - 1e-9), (y0 + y1) / 2, z]), "y (m)")]
        for xx in near_x
    ]
    labels = pick(x_sets) if xs.size else []
    labels += pick(y_sets) if ys.size else []
    return np.array(segs, np.float64), step, labels


def frame_view(
    points: np.ndarray, view: str, size: tuple[int, int], *, ground: float | None = None
) -> tuple[Layout, Frame, np.ndarray | None]:
    """The layout of a picture of `points` (n, 3) seen from `view`, its frame (the camera, and in
    a 3D view the ground grid's step and labels) and the grid's segments (None in a top view):
    the grid lies at `ground` (default the points' ground level)."""
    lo, hi = bounds(points)
    lay = layout(size, top=view == "top", extent=hi - lo)
    frame = Frame(camera_for(points, view, lay.view_size))
    segs = None
    if view != "top":
        z = ground_level(points[:, 2]) if ground is None else ground
        segs, frame.grid_step, frame.labels = ground_grid(lo, hi, z, frame.camera, lay.view_size)
    return lay, frame, segs


def tick_digits(step: float) -> int:
    return 0 if step >= 1 else (1 if step >= 0.1 else 2)


GRID_RGB = (0.80, 0.81, 0.84)


def grid_geometry(segs: np.ndarray) -> tuple[str, np.ndarray, np.ndarray, np.ndarray, float]:
    vertices = segs.reshape(-1, 3)
    lines = np.arange(vertices.shape[0]).reshape(-1, 2)
    return ("grid", vertices, np.tile(GRID_RGB, (vertices.shape[0], 1)), lines, 1.0)


def boxes_overlap(a: tuple[float, ...], b: tuple[float, ...]) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


@dataclass
class Frame:
    """What `compose` draws around the render besides the legend."""

    camera: Camera
    grid_step: float | None = None
    labels: list[tuple[np.ndarray, str]] = field(default_factory=list)
    draw_labels: bool = True  # False when the matplotlib fallback drew them itself


def compose(
    image: np.ndarray,
    lay: Layout,
    legend: Legend,
    title: str | None,
    backend: str,
    frame: Frame,
) -> Any:
    """The picture: the render in its viewport, the title band, the legend panel beside the data
    (swatches, a height ramp with its ticks, notes), metre ticks, a scale bar and a north arrow
    for top views, the ground grid's metre labels for 3D views."""
    from matplotlib import colormaps
    from PIL import Image, ImageDraw

    w, h = lay.size
    img = Image.new("RGB", (w, h), tuple(round(255 * v) for v in BACKGROUND))
    x0, y0, vw, vh = lay.viewport
    img.paste(Image.fromarray(image), (x0, y0))
    draw = ImageDraw.Draw(img, "RGBA")
    font, small = load_font(lay.font_px), load_font(lay.small_px)
    pad, ink, muted = lay.pad, (30, 30, 30), (110, 110, 110)
    if title:
        draw.text((pad, pad), title, fill=(20, 20, 20), font=font)
    camera = frame.camera
    top = camera.ortho is not None
    if frame.labels and frame.draw_labels:
        uv = project(camera, (vw, vh), np.array([p for p, _ in frame.labels]))
        placed: list[tuple[float, ...]] = []
        for (u, v), (_, text) in zip(uv, frame.labels, strict=True):
            if not np.isfinite(u):
                continue
            tw = draw.textlength(text, font=small)
            box = (
                x0 + u - tw / 2,
                y0 + v - lay.small_px / 2,
                x0 + u + tw / 2,
                y0 + v + lay.small_px / 2,
            )
            inside = box[0] >= 0 and box[2] <= lay.panel_x and box[1] >= y0 and box[3] <= h
            if inside and not any(boxes_overlap(box, b) for b in placed):
                # a light box behind the label: readable over points too
                draw.rectangle(
                    (box[0] - 2, box[1], box[2] + 2, box[3] + 2), fill=(255, 255, 255, 190)
                )
                draw.text((box[0], box[1]), text, fill=muted, font=small)
                placed.append(box)
    if top:
        draw_map_frame(img, draw, lay, camera, small)
    # the legend panel
    px = lay.panel_x + pad
    inner = w - px - pad
    y = lay.header
    line_h = lay.small_px + max(3, pad // 2)
    for line in wrap(draw, legend.title, small, inner):
        draw.text((px, y), line, fill=ink, font=small)
        y += line_h
    y += pad // 2
    sw = lay.small_px
    for text, colour in legend.swatches:
        c = tuple(round(float(v) * 255) for v in colour)
        draw.rectangle((px, y + 1, px + sw, y + 1 + sw - 2), fill=c, outline=(150, 150, 150))
        for line in wrap(draw, text, small, inner - sw - pad):
            draw.text((px + sw + pad // 2 + 2, y), line, fill=ink, font=small)
            y += line_h
    if legend.ramp:
        cmap, lo, hi, label = legend.ramp
        y += pad // 2
        draw.text((px, y), label.split(", ground")[0], fill=ink, font=small)
        y += line_h
        bar_w = max(6, round(16 * lay.scale))
        space_below = 2 * line_h + (lay.small_px * 7 if top else 0) + pad
        bar_h = int(min(max(h - y - space_below, 3 * lay.small_px), 260 * lay.scale + 40))
        ticks: list[tuple[float, float, str]]
        if legend.scale is not None:
            sc = legend.scale
            ramp_t = np.linspace(1, 0, bar_h)  # top of the bar = the highest
            colours_bar = colormaps[cmap](ramp_t)[:, :3]
            gap = 1.3 * (lay.small_px + 2) / bar_h
            ticks = [(t, v, fmt_m(v)) for v, t in sc.ticks(min_gap=gap)]
        else:
            colours_bar = colormaps[cmap](np.linspace(1, 0, bar_h))[:, :3]
            ticks = [(0.0, lo, fmt_m(lo)), (1.0, hi, fmt_m(hi))]
        bar = (np.repeat(colours_bar[:, None], bar_w, axis=1) * 255).astype(np.uint8)
        img.paste(Image.fromarray(bar), (px, y))
        draw.rectangle((px, y, px + bar_w - 1, y + bar_h - 1), outline=(150, 150, 150))
        for t, _, text in ticks:
            ty = y + (1 - t) * (bar_h - 1)
            draw.line((px + bar_w, ty, px + bar_w + 4, ty), fill=ink)
            draw.text((px + bar_w + 7, ty - lay.small_px / 2 - 1), text, fill=ink, font=small)
        y += bar_h + pad
        if legend.scale is not None:
            sc = legend.scale
            p_lo, p_hi = sc.percentiles
            for note in (
                f"ground z = {fmt_m(sc.ground)} m",
                f"ends: percentiles {p_lo:g} and {p_hi:g}",
                f"asinh: linear within ±{sc.linear_width * 100:g} cm",
            ):
                draw.text((px, y), note, fill=muted, font=small)
                y += line_h
    notes = list(legend.notes)
    if frame.grid_step is not None and not top:
        notes.append(f"grid: {grid_text(frame.grid_step)} squares on the ground")
    if backend != "open3d":
        notes.append("matplotlib fallback (no Open3D renderer)")
    for note in notes:
        for line in wrap(draw, note, small, inner):
            draw.text(
                (px, y), line, fill=muted if "fallback" not in note else (150, 60, 60), font=small
            )
            y += line_h
    if top:
        draw_scale_and_north(draw, lay, camera, small, px, inner, y + pad)
    return img


def wrap(draw: Any, text: str, font: Any, width: float) -> list[str]:
    """`text` in lines no wider than `width` pixels (at spaces)."""
    lines: list[str] = []
    for word in text.split(" "):
        if lines and draw.textlength(f"{lines[-1]} {word}", font=font) <= width:
            lines[-1] = f"{lines[-1]} {word}"
        else:
            lines.append(word)
    return lines or [""]


def grid_text(step: float) -> str:
    return f"{step:g} m" if step >= 1 else f"{step * 100:g} cm"


def px_per_m(camera: Camera, lay: Layout) -> float:
    left, right, _, _ = camera.ortho  # type: ignore[misc]
    return lay.viewport[2] / (right - left)


def draw_map_frame(img: Any, draw: Any, lay: Layout, camera: Camera, font: Any) -> None:
    """A frame round a top view with x ticks below and y ticks left, in metres."""
    x0, y0, vw, vh = lay.viewport
    left, right, bottom, top = camera.ortho  # type: ignore[misc]
    cx, cy = float(camera.centre[0]), float(camera.centre[1])
    ink = (40, 40, 40)
    draw.rectangle((x0 - 1, y0 - 1, x0 + vw, y0 + vh), outline=(120, 120, 120))
    tick = max(3, lay.pad // 2)
    step = nice_step(right - left, max(2, vw // (6 * lay.small_px)))
    digits = tick_digits(step)
    for x in np.arange(np.ceil((cx + left) / step) * step, cx + right + 1e-9, step):
        u = x0 + (x - cx - left) / (right - left) * vw
        draw.line((u, y0 + vh, u, y0 + vh + tick), fill=ink)
        text = fmt_m(x, digits)
        tw = draw.textlength(text, font=font)
        draw.text((u - tw / 2, y0 + vh + tick + 1), text, fill=ink, font=font)
    step_y = nice_step(top - bottom, max(2, vh // (3 * lay.small_px)))
    step_y = max(step_y, step) if (top - bottom) / step >= 2 else step_y
    for y in np.arange(np.ceil((cy + bottom) / step_y) * step_y, cy + top + 1e-9, step_y):
        v = y0 + (cy + top - y) / (top - bottom) * vh
        draw.line((x0 - tick, v, x0 - 1, v), fill=ink)
        text = fmt_m(y, tick_digits(step_y))
        tw = draw.textlength(text, font=font)
        draw.text((x0 - tick - 2 - tw, v - lay.small_px / 2 - 1), text, fill=ink, font=font)
    label = "x (m), east"
    tw = draw.textlength(label, font=font)
    draw.text((x0 + vw / 2 - tw / 2, y0 + vh + tick + lay.small_px + 3), label, fill=ink, font=font)
    text_up(img, draw, "y (m), north", (2, y0 + vh / 2), font, ink)


def text_up(img: Any, draw: Any, text: str, at: tuple[float, float], font: Any, fill: Any) -> None:
    """`text` reading bottom to top, its left edge at x = at[0], centred on y = at[1]."""
    from PIL import Image, ImageDraw

    tw = round(draw.textlength(text, font=font)) + 2
    th = font.size + 4
    tile = Image.new("L", (tw, th), 0)
    ImageDraw.Draw(tile).text((1, 1), text, fill=255, font=font)
    tile = tile.rotate(90, expand=True)
    colour = Image.new("RGB", tile.size, fill)
    img.paste(colour, (int(at[0]), int(at[1] - tile.size[1] / 2)), tile)


def draw_scale_and_north(
    draw: Any, lay: Layout, camera: Camera, font: Any, px: int, inner: int, y_top: float
) -> None:
    """A north arrow and under it a scale bar (a 1-2-5 length that fits the panel), in the
    panel from `y_top` down (at its foot if the legend leaves too little room)."""
    ink = (30, 30, 30)
    ppm = px_per_m(camera, lay)
    most = inner * 0.8 / ppm  # metres that fit
    k = np.floor(np.log10(most))
    length = max(m * 10.0**k for m in (1.0, 2.0, 5.0) if m * 10.0**k <= most)
    bar_px = length * ppm
    h = lay.size[1]
    ah = 3 * lay.small_px
    y_bar = min(y_top + ah + 2 * lay.small_px + lay.pad, h - lay.pad - 2 * lay.small_px)
    seg = max(3, round(5 * lay.scale))
    half = bar_px / 2
    draw.rectangle((px, y_bar, px + half, y_bar + seg), fill=ink)
    draw.rectangle((px + half, y_bar, px + bar_px, y_bar + seg), outline=ink, fill=(255, 255, 255))
    draw.text((px, y_bar + seg + 2), "0", fill=ink, font=font)
    text = grid_text(length)
    tw = draw.textlength(text, font=font)
    draw.text((px + bar_px - tw / 2, y_bar + seg + 2), text, fill=ink, font=font)
    # north arrow: the top view is north (+y) up
    ax = px + lay.small_px
    ay = y_bar - lay.pad - ah
    draw.polygon(
        [
            (ax, ay),
            (ax - lay.small_px * 0.6, ay + ah),
            (ax, ay + ah * 0.72),
            (ax + lay.small_px * 0.6, ay + ah),
        ],
        fill=ink,
    )
    tw = draw.textlength("N", font=font)
    draw.text((ax - tw / 2, ay - lay.small_px - 3), "N", fill=ink, font=font)


def save_png(img: Any, path: str | Path) -> Path:
    path = Path(path)
    with atomic_path(path) as tmp:
        img.save(tmp, format="PNG")
    return path
