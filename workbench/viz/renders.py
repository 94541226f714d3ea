"""Offscreen pictures of clouds, height maps and meshes: the picture functions.

Each draws through `workbench.viz.backend` (Open3D's Filament renderer on software Vulkan, or a
matplotlib projection with a warning when no renderer can start), with colours from
`workbench.viz.colours` and a camera from `workbench.viz.camera`, then adds the title and legend.
Camera presets are fixed functions of the data's bounds, so the same input gives the same
picture, byte for byte. Every name this module had before the split is still importable here.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from workbench.atomic import atomic_path
from workbench.viz.backend import (
    RenderWarning,
    backend_or_warn,
    render_mpl_mesh,
    render_mpl_points,
    renderer_backend,
    try_open3d,
)
from workbench.viz.camera import (
    DEFAULT_SIZE,
    VIEWS,
    Camera,
    bounds,
    camera_for,
    cell_pixels,
    nice_step,
    project,
)
from workbench.viz.colours import (
    BACKGROUND,
    COLOR_MODES,
    MAP_PERCENTILES,
    OBSTACLE_RGBA,
    Legend,
    cloud_colours,
    fmt_m,
    ground_level,
    height_scale,
)

__all__ = [
    "COLOR_MODES",
    "VIEWS",
    "RenderWarning",
    "cloud_colours",
    "render_cloud",
    "render_map",
    "render_mesh",
    "renderer_backend",
]

#: old private names of the one-module renders, now in camera/colours/backend
_RENAMED = {
    "_ramp": "ramp",
    "_hex": "hex_rgb",
    "_bounds": "bounds",
    "_cell_pixels": "cell_pixels",
    "_try_open3d": "try_open3d",
    "_backend_or_warn": "backend_or_warn",
    "_render_mpl_points": "render_mpl_points",
    "_render_mpl_mesh": "render_mpl_mesh",
}


def __getattr__(name: str) -> Any:
    """Every name this module had before the split (CLASS_COLOURS, Camera, _BROKEN, …) resolves
    to the module that holds it now, so old imports keep working."""
    from workbench.viz import backend, camera, colours

    target = _RENAMED.get(name, name)
    for module in (colours, camera, backend):
        if hasattr(module, target):
            return getattr(module, target)
    msg = f"module {__name__!r} has no attribute {name!r}"
    raise AttributeError(msg)


def _font(size: int) -> Any:
    from matplotlib import get_data_path
    from PIL import ImageFont

    return ImageFont.truetype(str(Path(get_data_path()) / "fonts" / "ttf" / "DejaVuSans.ttf"), size)


# -- layout: the picture is a frame around the render, never drawn over the data ---------------


@dataclass(frozen=True)
class _Layout:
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


def _layout(size: tuple[int, int], *, top: bool, extent: np.ndarray | None = None) -> _Layout:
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
    return _Layout(size, (x0, y0, vw, vh), w - panel, header, s, font_px, small_px, pad)


def _ground_grid(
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
    digits = _digits(step)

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


def _digits(step: float) -> int:
    return 0 if step >= 1 else (1 if step >= 0.1 else 2)


GRID_RGB = (0.80, 0.81, 0.84)


def _grid_geometry(segs: np.ndarray) -> tuple[str, np.ndarray, np.ndarray, np.ndarray, float]:
    vertices = segs.reshape(-1, 3)
    lines = np.arange(vertices.shape[0]).reshape(-1, 2)
    return ("grid", vertices, np.tile(GRID_RGB, (vertices.shape[0], 1)), lines, 1.0)


def _boxes_overlap(a: tuple[float, ...], b: tuple[float, ...]) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


@dataclass
class _Frame:
    """What `_compose` draws around the render besides the legend."""

    camera: Camera
    grid_step: float | None = None
    labels: list[tuple[np.ndarray, str]] = field(default_factory=list)
    draw_labels: bool = True  # False when the matplotlib fallback drew them itself


def _compose(
    image: np.ndarray,
    lay: _Layout,
    legend: Legend,
    title: str | None,
    backend: str,
    frame: _Frame,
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
    font, small = _font(lay.font_px), _font(lay.small_px)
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
            if inside and not any(_boxes_overlap(box, b) for b in placed):
                # a light box behind the label: readable over points too
                draw.rectangle(
                    (box[0] - 2, box[1], box[2] + 2, box[3] + 2), fill=(255, 255, 255, 190)
                )
                draw.text((box[0], box[1]), text, fill=muted, font=small)
                placed.append(box)
    if top:
        _draw_map_frame(img, draw, lay, camera, small)
    # the legend panel
    px = lay.panel_x + pad
    inner = w - px - pad
    y = lay.header
    line_h = lay.small_px + max(3, pad // 2)
    for line in _wrap(draw, legend.title, small, inner):
        draw.text((px, y), line, fill=ink, font=small)
        y += line_h
    y += pad // 2
    sw = lay.small_px
    for text, colour in legend.swatches:
        c = tuple(round(float(v) * 255) for v in colour)
        draw.rectangle((px, y + 1, px + sw, y + 1 + sw - 2), fill=c, outline=(150, 150, 150))
        for line in _wrap(draw, text, small, inner - sw - pad):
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
        notes.append(f"grid: {_grid_text(frame.grid_step)} squares on the ground")
    if backend != "open3d":
        notes.append("matplotlib fallback (no Open3D renderer)")
    for note in notes:
        for line in _wrap(draw, note, small, inner):
            draw.text(
                (px, y), line, fill=muted if "fallback" not in note else (150, 60, 60), font=small
            )
            y += line_h
    if top:
        _draw_scale_and_north(draw, lay, camera, small, px, inner, y + pad)
    return img


def _wrap(draw: Any, text: str, font: Any, width: float) -> list[str]:
    """`text` in lines no wider than `width` pixels (at spaces)."""
    lines: list[str] = []
    for word in text.split(" "):
        if lines and draw.textlength(f"{lines[-1]} {word}", font=font) <= width:
            lines[-1] = f"{lines[-1]} {word}"
        else:
            lines.append(word)
    return lines or [""]


def _grid_text(step: float) -> str:
    return f"{step:g} m" if step >= 1 else f"{step * 100:g} cm"


def _px_per_m(camera: Camera, lay: _Layout) -> float:
    left, right, _, _ = camera.ortho  # type: ignore[misc]
    return lay.viewport[2] / (right - left)


def _draw_map_frame(img: Any, draw: Any, lay: _Layout, camera: Camera, font: Any) -> None:
    """A frame round a top view with x ticks below and y ticks left, in metres."""
    x0, y0, vw, vh = lay.viewport
    left, right, bottom, top = camera.ortho  # type: ignore[misc]
    cx, cy = float(camera.centre[0]), float(camera.centre[1])
    ink = (40, 40, 40)
    draw.rectangle((x0 - 1, y0 - 1, x0 + vw, y0 + vh), outline=(120, 120, 120))
    tick = max(3, lay.pad // 2)
    step = nice_step(right - left, max(2, vw // (6 * lay.small_px)))
    digits = _digits(step)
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
        text = fmt_m(y, _digits(step_y))
        tw = draw.textlength(text, font=font)
        draw.text((x0 - tick - 2 - tw, v - lay.small_px / 2 - 1), text, fill=ink, font=font)
    label = "x (m), east"
    tw = draw.textlength(label, font=font)
    draw.text((x0 + vw / 2 - tw / 2, y0 + vh + tick + lay.small_px + 3), label, fill=ink, font=font)
    _text_up(img, draw, "y (m), north", (2, y0 + vh / 2), font, ink)


def _text_up(img: Any, draw: Any, text: str, at: tuple[float, float], font: Any, fill: Any) -> None:
    """`text` reading bottom to top, its left edge at x = at[0], centred on y = at[1]."""
    from PIL import Image, ImageDraw

    tw = round(draw.textlength(text, font=font)) + 2
    th = font.size + 4
    tile = Image.new("L", (tw, th), 0)
    ImageDraw.Draw(tile).text((1, 1), text, fill=255, font=font)
    tile = tile.rotate(90, expand=True)
    colour = Image.new("RGB", tile.size, fill)
    img.paste(colour, (int(at[0]), int(at[1] - tile.size[1] / 2)), tile)


def _draw_scale_and_north(
    draw: Any, lay: _Layout, camera: Camera, font: Any, px: int, inner: int, y_top: float
) -> None:
    """A north arrow and under it a scale bar (a 1-2-5 length that fits the panel), in the
    panel from `y_top` down (at its foot if the legend leaves too little room)."""
    ink = (30, 30, 30)
    ppm = _px_per_m(camera, lay)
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
    text = _grid_text(length)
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


def _save(img: Any, path: str | Path) -> Path:
    path = Path(path)
    with atomic_path(path) as tmp:
        img.save(tmp, format="PNG")
    return path


def _outside(xyz: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> int:
    """Points outside the framed box (robust bounds widened by 10 %): far returns the camera
    leaves out of the picture on purpose."""
    margin = 0.1 * (hi - lo) + 0.05
    return int((~((xyz >= lo - margin) & (xyz <= hi + margin)).all(axis=1)).sum())


def render_cloud(
    cloud: dict[str, np.ndarray],
    path: str | Path,
    *,
    color: str = "height",
    view: str = "iso",
    size: tuple[int, int] = DEFAULT_SIZE,
    layers: Any = None,
    title: str | None = None,
    point_size: float | None = None,
) -> Path:
    """Render a cloud to a PNG of exactly `size` (width, height) pixels.

    Parameters
    ----------
    cloud : dict of (n_points,) arrays with x y z (m) and, for the colour modes, keep/label/class.
    color : {'height', 'keep', 'label', 'class'}; 'class' uses the `class` field or `layers`.
        'height' is the height above the ground on an asinh ramp between percentiles
        (`workbench.viz.colours.HeightScale`); in a labelled cloud the artifact points (impulse,
        mixed, …) are drawn larger in their class colours and listed in the legend.
    view : {'iso', 'front', 'side', 'oblique', 'top'} — camera preset from the cloud's robust
        bounds (0.5–99.5 percentiles: far impulses are left out of the frame and counted).
    point_size : pixels (default 3 per 1024 px of width; highlighted points twice that).

    The render sits in a frame: title on top, the legend panel to the right (never over the
    data), a metre grid on the ground with labelled lines in 3D views, metre ticks, a scale bar
    and a north arrow in the top view. Points with a NaN or inf coordinate are left out (and
    counted in the log).
    """
    from workbench.io.cloud_fields import finite_cloud, xyz_of

    cloud, _ = finite_cloud(cloud, where=f"render {path}")
    xyz = xyz_of(cloud)
    if xyz.shape[0] == 0:
        msg = "render_cloud: the cloud has no points"
        raise ValueError(msg)
    rgb, highlight, legend = cloud_colours(cloud, color, layers=layers)
    lo, hi = bounds(xyz)
    lay = _layout(size, top=view == "top", extent=hi - lo)
    vsize = lay.view_size
    camera = camera_for(xyz, view, vsize)
    ground = legend.scale.ground if legend.scale is not None else ground_level(xyz[:, 2])
    frame = _Frame(camera)
    segs = None
    if view != "top":
        segs, frame.grid_step, frame.labels = _ground_grid(lo, hi, ground, camera, vsize)
    far = _outside(xyz, lo, hi)
    if far:
        legend = replace(legend, notes=(*legend.notes, f"{far} far points outside the frame"))
    backend = backend_or_warn()
    image = None
    if backend == "open3d":
        ps = point_size or max(1.0, round(3.0 * vsize[0] / 1024))
        geoms = [_grid_geometry(segs)] if segs is not None else []
        geoms += [
            (name, xyz[sel], rgb[sel], None, s)
            for name, sel, s in (("base", ~highlight, ps), ("highlight", highlight, 2 * ps))
            if sel.any()
        ]
        image, backend = try_open3d(geoms, camera, vsize)
    if image is None:
        overlay = (segs, GRID_RGB, frame.labels)
        image = render_mpl_points(xyz, rgb, highlight, camera, vsize, overlay)
        frame.draw_labels = False
    return _save(_compose(image, lay, legend, title, backend, frame), path)


#: light from the north-west, 45° up (the cartographic hillshade convention)
LIGHT = np.array([-0.5, 0.5, np.sqrt(0.5)])


def _hillshade(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """(n_vertices,) brightness 0.45 … 1.0 from area-weighted vertex normals and `LIGHT`.

    Shading is baked into the colours and drawn unlit: Filament's lit shaders take minutes to
    compile on a software rasteriser, and baked shading is the same on every machine.
    """
    tri = vertices[faces]
    face_n = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])  # length = 2 × area
    normals = np.zeros_like(vertices)
    for k in range(3):
        np.add.at(normals, faces[:, k], face_n)
    normals /= np.maximum(np.linalg.norm(normals, axis=1, keepdims=True), 1e-12)
    lambert = np.abs(normals @ (LIGHT / np.linalg.norm(LIGHT)))
    return 0.45 + 0.55 * lambert


def _mesh_arrays(mesh: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    vertices = np.asarray(mesh.vertices, np.float64)
    faces = np.asarray(mesh.faces, np.int64)
    colours = None
    visual = getattr(mesh, "visual", None)
    if visual is not None and getattr(visual, "kind", None) == "vertex":
        colours = np.asarray(visual.vertex_colors)[:, :3] / 255.0
    if colours is None:
        colours = height_scale(vertices[:, 2], MAP_PERCENTILES).colours(vertices[:, 2])
    return vertices, faces, colours


def _height_legend(title: str, z: np.ndarray, swatches=()) -> Legend:
    sc = height_scale(z, MAP_PERCENTILES)
    return Legend(
        title,
        tuple(swatches),
        ramp=(sc.cmap, sc.ground + sc.lo, sc.ground + sc.hi, sc.label),
        scale=sc,
    )


def render_mesh(
    mesh: Any,
    path: str | Path,
    *,
    view: str = "iso",
    size: tuple[int, int] = DEFAULT_SIZE,
    title: str | None = None,
    legend: Legend | None = None,
) -> Path:
    """Render a trimesh mesh (its vertex colours, else the height ramp), hill-shaded, to a PNG,
    framed like `render_cloud` (metre grid in 3D views; ticks, scale bar, north arrow on top)."""
    vertices, faces, colours = _mesh_arrays(mesh)
    lo, hi = bounds(vertices)
    lay = _layout(size, top=view == "top", extent=hi - lo)
    vsize = lay.view_size
    camera = camera_for(vertices, view, vsize)
    if legend is None:
        legend = _height_legend("colour: height above ground", vertices[:, 2])
    frame = _Frame(camera)
    segs = None
    if view != "top":
        segs, frame.grid_step, frame.labels = _ground_grid(
            lo, hi, ground_level(vertices[:, 2]), camera, vsize
        )
    backend = backend_or_warn()
    colours = np.clip(colours * _hillshade(vertices, faces)[:, None], 0, 1)
    image = None
    if backend == "open3d":
        geoms = [_grid_geometry(segs)] if segs is not None else []
        geoms.append(("mesh", vertices, colours, faces, 1.0))
        image, backend = try_open3d(geoms, camera, vsize)
    if image is None:
        image = render_mpl_mesh(
            vertices, faces, colours, camera, vsize, (segs, GRID_RGB, frame.labels)
        )
        frame.draw_labels = False
    return _save(_compose(image, lay, legend, title, backend, frame), path)


def render_map(
    layers: Any,
    path: str | Path,
    *,
    view: str = "top",
    size: tuple[int, int] = DEFAULT_SIZE,
    title: str | None = None,
) -> Path:
    """The height map as a lit terrain surface (height above ground on the asinh ramp, obstacle
    cells red); 'top' looks straight down, north up, with metre ticks, a scale bar and a north
    arrow. Unknown cells have no surface (background)."""
    from workbench.io.meshes import terrain_mesh

    mesh = terrain_mesh(layers)
    kinds = [str(o.get("kind", "object")) for o in layers.obstacles]
    n_obj, n_bound = kinds.count("object"), kinds.count("boundary")
    swatch = "obstacle cell (memory ≥ 1)"
    if layers.obstacles:
        swatch = f"obstacle cells: {n_obj} objects" + (f", {n_bound} boundary" if n_bound else "")
    swatches = [(swatch, tuple(v / 255 for v in OBSTACLE_RGBA[:3]))]
    swatches.append(("unknown: no surface", BACKGROUND))
    legend = _height_legend("height map", mesh.vertex_attributes["height"], swatches)
    vertices, faces, colours = _mesh_arrays(mesh)
    colours = np.clip(colours * _hillshade(vertices, faces)[:, None], 0, 1)
    lo, hi = bounds(vertices)
    lay = _layout(size, top=view == "top", extent=hi - lo)
    vsize = lay.view_size
    camera = camera_for(vertices, view, vsize)
    frame = _Frame(camera)
    segs = None
    if view != "top":
        segs, frame.grid_step, frame.labels = _ground_grid(
            lo, hi, ground_level(vertices[:, 2]), camera, vsize
        )
    backend = backend_or_warn()
    image = None
    if backend == "open3d":
        # one square point per cell, sized to cover it: a software rasteriser draws points in a
        # fraction of the time it needs for the same surface as triangles
        geoms = [_grid_geometry(segs)] if segs is not None else []
        geoms.append(("cells", vertices, colours, None, cell_pixels(camera, vsize, layers.cell)))
        image, backend = try_open3d(geoms, camera, vsize)
    if image is None:
        image = render_mpl_mesh(
            vertices, faces, colours, camera, vsize, (segs, GRID_RGB, frame.labels)
        )
        frame.draw_labels = False
    return _save(_compose(image, lay, legend, title, backend, frame), path)
