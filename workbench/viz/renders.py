"""Offscreen pictures of clouds, height maps and meshes: Open3D's Filament renderer on software
Vulkan, or a matplotlib projection (with a warning) when no renderer can start.

Colour modes: `height` (z ramp), `keep` (the filter decision; per artifact class when the cloud is
labelled), `label` (ground truth), `class` (obstacle map class, eq. 13). Camera presets are fixed
functions of the data's bounds, so the same input gives the same picture, byte for byte.
"""

from __future__ import annotations

import functools
import logging
import os
import subprocess
import sys
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from workbench.atomic import atomic_path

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

log = logging.getLogger(__name__)

COLOR_MODES = ("height", "keep", "label", "class")
#: camera presets: (azimuth °, elevation °) of the eye around the data, or 'top' (orthographic)
VIEWS = {
    "iso": (-60.0, 35.0),
    "front": (180.0, 12.0),  # from behind the scanner, looking along +x
    "side": (-90.0, 12.0),  # from −y, looking along +y
    "oblique": (-120.0, 50.0),
    "top": None,
}
DEFAULT_SIZE = (1024, 768)
BACKGROUND = (1.0, 1.0, 1.0)

GREY = (0.62, 0.64, 0.68)
KEPT = (0.29, 0.47, 0.71)
REMOVED = (0.84, 0.15, 0.16)
MISSED = (0.89, 0.47, 0.76)
FALSE_REMOVAL = (0.05, 0.05, 0.05)
CLASS_COLOURS = {0: (0.75, 0.75, 0.75), 1: (0.45, 0.70, 0.42), 2: (0.84, 0.15, 0.16)}


class RenderWarning(UserWarning):
    """The Open3D renderer could not start: the picture was drawn with matplotlib instead."""


@dataclass(frozen=True)
class Legend:
    """What a picture's colours mean: swatches and, for a ramp, its range and name."""

    title: str
    swatches: tuple[tuple[str, tuple[float, float, float]], ...] = ()
    ramp: tuple[str, float, float, str] | None = None  # (cmap, lo, hi, label)


# --------------------------------------------------------------------------- colours


def _ramp(values: np.ndarray, cmap: str = "viridis") -> tuple[np.ndarray, float, float]:
    from matplotlib import colormaps

    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return np.tile(GREY, (values.size, 1)), 0.0, 1.0
    lo, hi = (float(v) for v in np.percentile(finite, [2, 98]))
    hi = hi if hi > lo else lo + 1e-3
    t = np.clip((values - lo) / (hi - lo), 0, 1)
    return colormaps[cmap](np.nan_to_num(t))[:, :3], lo, hi


def cloud_colours(
    cloud: dict[str, np.ndarray], color: str = "height", *, layers: Any = None
) -> tuple[np.ndarray, np.ndarray, Legend]:
    """Per-point colours for a colour mode.

    Returns rgb (n_points, 3) float in [0, 1], `highlight` (n_points,) bool (points drawn larger:
    the removed and mislabelled ones) and the legend.
    """
    from workbench.scan import LABEL_NAMES
    from workbench.viz.plots import LABEL_COLOURS

    n = np.shape(cloud["x"])[0]
    highlight = np.zeros(n, bool)
    label_rgb = {k: _hex(c) for k, c in LABEL_COLOURS.items()}
    labels = np.asarray(cloud["label"]) if "label" in cloud else np.full(n, 255, np.uint8)
    labelled = bool((labels != 255).any())
    if color == "height":
        rgb, lo, hi = _ramp(np.asarray(cloud["z"], np.float64))
        return rgb, highlight, Legend("colour: height z", ramp=("viridis", lo, hi, "z (m)"))
    if color == "keep":
        if "keep" not in cloud:
            msg = "colour 'keep' needs a 'keep' field (run a filter first)"
            raise ValueError(msg)
        keep = np.asarray(cloud["keep"]) != 0
        if not labelled:
            rgb = np.where(keep[:, None], KEPT, REMOVED)
            highlight = ~keep
            swatches = (
                (f"kept ({int(keep.sum())})", KEPT),
                (f"removed ({int((~keep).sum())})", REMOVED),
            )
            return rgb, highlight, Legend("colour: filter decision", swatches)
        valid = labels == 0
        rgb = np.tile(GREY, (n, 1))
        swatches = [(f"kept valid ({int((keep & valid).sum())})", GREY)]
        for code in sorted(set(np.unique(labels[~keep & ~valid]).tolist()) - {255}):
            sel = ~keep & (labels == code)
            rgb[sel] = label_rgb.get(code, REMOVED)
            swatches.append(
                (f"removed {LABEL_NAMES.get(code, code)} ({int(sel.sum())})", label_rgb[code])
            )
        sel = ~keep & valid
        rgb[sel] = FALSE_REMOVAL
        swatches.append((f"removed valid ({int(sel.sum())})", FALSE_REMOVAL))
        sel = keep & ~valid & (labels != 255)
        rgb[sel] = MISSED
        swatches.append((f"kept artifact ({int(sel.sum())})", MISSED))
        highlight = ~(keep & valid)
        return rgb, highlight, Legend("colour: filter decision by true class", tuple(swatches))
    if color == "label":
        if not labelled:
            msg = "colour 'label' needs ground-truth labels (simulated data)"
            raise ValueError(msg)
        rgb = np.tile(GREY, (n, 1))
        swatches = []
        for code in sorted(set(np.unique(labels).tolist()) - {255}):
            sel = labels == code
            rgb[sel] = label_rgb.get(code, GREY)
            swatches.append((f"{LABEL_NAMES.get(code, code)} ({int(sel.sum())})", label_rgb[code]))
        highlight = labels != 0
        return rgb, highlight, Legend("colour: ground truth", tuple(swatches))
    if color == "class":
        if "class" in cloud:
            point_class = np.asarray(cloud["class"])
        elif layers is not None:
            from workbench.io.clouds import classify_points

            point_class, _ = classify_points(cloud, layers)
        else:
            msg = "colour 'class' needs a 'class' field or a map (layers=...)"
            raise ValueError(msg)
        from workbench.io.clouds import POINT_CLASSES

        rgb = np.array([CLASS_COLOURS.get(int(c), GREY) for c in range(3)])[
            np.clip(point_class, 0, 2)
        ]
        swatches = tuple(
            (f"{POINT_CLASSES[c]} ({int((point_class == c).sum())})", CLASS_COLOURS[c])
            for c in range(3)
        )
        highlight = point_class == 2
        return rgb, highlight, Legend("colour: obstacle map class", swatches)
    msg = f"colour must be one of {', '.join(COLOR_MODES)}, got {color!r}"
    raise ValueError(msg)


def _hex(code: str) -> tuple[float, float, float]:
    code = code.lstrip("#")
    return tuple(int(code[i : i + 2], 16) / 255 for i in (0, 2, 4))  # type: ignore[return-value]


# --------------------------------------------------------------------------- cameras


@dataclass(frozen=True)
class Camera:
    centre: np.ndarray
    eye: np.ndarray
    up: np.ndarray
    fov_deg: float
    ortho: tuple[float, float, float, float] | None  # left, right, bottom, top (top view)
    azim: float
    elev: float


def _bounds(xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Robust bounds: 0.5–99.5 percentiles, so a few far impulse-noise points do not shrink the
    scene to a dot."""
    if xyz.shape[0] > 200:
        lo, hi = np.percentile(xyz, [0.5, 99.5], axis=0)
    else:
        lo, hi = xyz.min(axis=0), xyz.max(axis=0)
    return lo, hi


def camera_for(xyz: np.ndarray, view: str, size: tuple[int, int]) -> Camera:
    """The fixed camera of preset `view` for points `xyz` (n, 3) m."""
    if view not in VIEWS:
        msg = f"view must be one of {', '.join(VIEWS)}, got {view!r}"
        raise ValueError(msg)
    lo, hi = _bounds(xyz)
    centre = (lo + hi) / 2
    half = np.maximum((hi - lo) / 2, 1e-3)
    aspect = size[0] / size[1]
    if VIEWS[view] is None:
        hx, hy = half[0] * 1.08, half[1] * 1.08
        if hx / hy < aspect:
            hx = hy * aspect
        else:
            hy = hx / aspect
        eye = centre + np.array([0.0, 0.0, 2 * float(np.linalg.norm(half)) + 1.0])
        return Camera(centre, eye, np.array([0.0, 1.0, 0.0]), 0.0, (-hx, hx, -hy, hy), -90.0, 90.0)
    azim, elev = VIEWS[view]
    a, e = np.deg2rad(azim), np.deg2rad(elev)
    direction = np.array([np.cos(e) * np.cos(a), np.cos(e) * np.sin(a), np.sin(e)])
    radius = float(np.linalg.norm(half))
    fov = 40.0
    dist = radius / np.sin(np.deg2rad(fov / 2)) * 0.92
    return Camera(
        centre, centre + dist * direction, np.array([0.0, 0.0, 1.0]), fov, None, azim, elev
    )


# --------------------------------------------------------------------------- back ends


@functools.cache
def _open3d_can_render() -> bool:
    """Start an offscreen renderer in a child process: a renderer that cannot start often takes
    its process down (EGL/Vulkan aborts), which must not happen to ours."""
    code = (
        "import open3d.visualization.rendering as r\n"
        "img = r.OffscreenRenderer(16, 16).render_to_image()\n"
    )
    try:
        proc = subprocess.run(
            [sys.executable, "-c", code], capture_output=True, timeout=120, check=False
        )
    except (OSError, subprocess.TimeoutExpired) as err:
        log.warning("Open3D renderer probe failed: %s", err)
        return False
    if proc.returncode != 0:
        log.warning(
            "Open3D offscreen renderer cannot start (exit %s): %s",
            proc.returncode,
            proc.stderr.decode(errors="replace")[-400:],
        )
    return proc.returncode == 0


def renderer_backend() -> str:
    """'open3d' or 'matplotlib': WORKBENCH_RENDERER forces one; 'auto' (default) probes Open3D."""
    choice = os.environ.get("WORKBENCH_RENDERER", "auto").lower()
    if choice in ("open3d", "matplotlib"):
        return choice
    if choice != "auto":
        msg = f"WORKBENCH_RENDERER must be auto, open3d or matplotlib, got {choice!r}"
        raise ValueError(msg)
    return "open3d" if _open3d_can_render() else "matplotlib"


@contextmanager
def _quiet_native_output() -> Iterator[None]:
    """Filament prints engine banners on the process's stdout: keep them off the CLI's output."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        yield
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)


def _draw_open3d(
    geometries: list[tuple[str, np.ndarray, np.ndarray, np.ndarray | None, float]],
    camera: Camera,
    size: tuple[int, int],
) -> np.ndarray:
    """Draw in this process. geometries: (name, vertices (n, 3), colours (n, 3), faces (k, 3)
    or None for points, point size). Returns (h, w, 3) uint8."""
    import open3d as o3d
    import open3d.visualization.rendering as rendering

    with _quiet_native_output():
        renderer = rendering.OffscreenRenderer(*size)
        scene = renderer.scene
        scene.set_background([*BACKGROUND, 1.0])
        # no tone mapping / colour grading: the legend's colours are the picture's colours
        scene.view.set_post_processing(False)
        for name, vertices, colours, faces, point_size in geometries:
            if faces is None:
                geom = o3d.geometry.PointCloud(o3d.utility.Vector3dVector(vertices))
                geom.colors = o3d.utility.Vector3dVector(colours)
            else:
                geom = o3d.geometry.TriangleMesh(
                    o3d.utility.Vector3dVector(vertices),
                    o3d.utility.Vector3iVector(faces.astype(np.int32)),
                )
                geom.vertex_colors = o3d.utility.Vector3dVector(colours)
            mat = rendering.MaterialRecord()
            mat.shader = "defaultUnlit"
            mat.point_size = float(point_size)
            scene.add_geometry(name, geom, mat)
        if camera.ortho is not None:
            left, right, bottom, top = camera.ortho
            renderer.setup_camera(60.0, camera.centre, camera.eye, camera.up)
            far = float(np.linalg.norm(camera.eye - camera.centre)) * 4
            scene.camera.set_projection(
                rendering.Camera.Projection.Ortho, left, right, bottom, top, 0.01, far
            )
        else:
            renderer.setup_camera(camera.fov_deg, camera.centre, camera.eye, camera.up)
        image = np.asarray(renderer.render_to_image())[..., :3].copy()
        del scene, renderer
    return image


def _worker_main(conn: Any) -> None:  # pragma: no cover - runs in the render worker
    while True:
        try:
            job = conn.recv()
        except EOFError:
            return
        try:
            conn.send(("ok", _draw_open3d(*job)))
        except Exception as err:
            conn.send(("error", f"{type(err).__name__}: {err}"))


class _Worker:
    """One Open3D render process per workbench process, fed through a pipe.

    A software rasteriser on a busy machine can take minutes over a frame (or never finish);
    the worker is killed after `WORKBENCH_RENDER_TIMEOUT` seconds (default 180) and the picture
    drawn with matplotlib instead, so a report or a demo never hangs on a render.
    """

    def __init__(self) -> None:
        import multiprocessing

        ctx = multiprocessing.get_context("spawn")
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(target=_worker_main, args=(child,), daemon=True)
        self.proc.start()
        child.close()

    def render(self, job: tuple, timeout: float) -> np.ndarray:
        self.conn.send(job)
        if not self.conn.poll(timeout):
            self.close()
            msg = f"the Open3D renderer did not finish a frame in {timeout:g} s"
            raise TimeoutError(msg)
        try:
            status, value = self.conn.recv()
        except EOFError as err:
            self.close()
            msg = "the Open3D render process died"
            raise RuntimeError(msg) from err
        if status != "ok":
            raise RuntimeError(value)
        return value

    def close(self) -> None:
        if self.proc.is_alive():
            self.proc.kill()
        self.proc.join(5)
        self.conn.close()


_WORKER: list[_Worker] = []
_BROKEN: list[str] = []


def _render_open3d(
    geometries: list[tuple[str, np.ndarray, np.ndarray, np.ndarray | None, float]],
    camera: Camera,
    size: tuple[int, int],
) -> np.ndarray:
    """Draw through the render worker; raises if it times out or fails (caller falls back)."""
    if os.environ.get("WORKBENCH_RENDER_INPROCESS"):
        return _draw_open3d(geometries, camera, size)
    timeout = float(os.environ.get("WORKBENCH_RENDER_TIMEOUT", "180"))
    if not _WORKER or not _WORKER[0].proc.is_alive():
        _WORKER[:] = [_Worker()]
    try:
        return _WORKER[0].render((geometries, camera, size), timeout)
    except (TimeoutError, RuntimeError, OSError) as err:
        _WORKER.clear()
        raise RuntimeError(str(err)) from err


def _mpl_canvas(size: tuple[int, int]) -> Any:
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    dpi = 100
    fig = Figure(figsize=(size[0] / dpi, size[1] / dpi), dpi=dpi)
    FigureCanvasAgg(fig)
    return fig


def _mpl_finish(fig: Any, size: tuple[int, int]) -> np.ndarray:
    fig.canvas.draw()
    image = np.asarray(fig.canvas.buffer_rgba())[..., :3].copy()
    if image.shape[:2] != (size[1], size[0]):
        from PIL import Image

        image = np.asarray(Image.fromarray(image).resize(size))
    return image


def _mpl_axes(fig: Any, xyz: np.ndarray, camera: Camera) -> Any:
    lo, hi = _bounds(xyz)
    if camera.ortho is not None:
        ax = fig.add_axes((0, 0, 1, 1))
        left, right, bottom, top = camera.ortho
        ax.set_xlim(camera.centre[0] + left, camera.centre[0] + right)
        ax.set_ylim(camera.centre[1] + bottom, camera.centre[1] + top)
        ax.set_aspect("equal")
        ax.set_axis_off()
        return ax
    ax = fig.add_axes((0, 0, 1, 1), projection="3d")
    ax.view_init(elev=camera.elev, azim=camera.azim)
    span = float(np.max(hi - lo)) / 2 or 1.0
    c = (lo + hi) / 2
    ax.set_xlim(c[0] - span, c[0] + span)
    ax.set_ylim(c[1] - span, c[1] + span)
    ax.set_zlim(c[2] - span, c[2] + span)
    ax.set_box_aspect((1, 1, 1))
    ax.set_axis_off()
    return ax


def _render_mpl_points(
    xyz: np.ndarray, rgb: np.ndarray, highlight: np.ndarray, camera: Camera, size: tuple[int, int]
) -> np.ndarray:
    fig = _mpl_canvas(size)
    ax = _mpl_axes(fig, xyz, camera)
    s_base = max(size) / 1024 * 1.5
    for sel, s in ((~highlight, s_base), (highlight, 4 * s_base)):
        if sel.any():
            if camera.ortho is not None:
                ax.scatter(xyz[sel, 0], xyz[sel, 1], c=rgb[sel], s=s, linewidths=0)
            else:
                ax.scatter(
                    xyz[sel, 0],
                    xyz[sel, 1],
                    xyz[sel, 2],
                    c=rgb[sel],
                    s=s,
                    linewidths=0,
                    depthshade=False,
                )
    return _mpl_finish(fig, size)


def _render_mpl_mesh(
    vertices: np.ndarray, faces: np.ndarray, rgb: np.ndarray, camera: Camera, size: tuple[int, int]
) -> np.ndarray:
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    fig = _mpl_canvas(size)
    ax = _mpl_axes(fig, vertices, camera)
    face_rgb = rgb[faces].mean(axis=1)
    if camera.ortho is not None:
        from matplotlib.collections import PolyCollection

        ax.add_collection(
            PolyCollection(vertices[faces][:, :, :2], facecolors=face_rgb, edgecolors="none")
        )
    else:
        ax.add_collection3d(
            Poly3DCollection(vertices[faces], facecolors=np.clip(face_rgb, 0, 1), edgecolors="none")
        )
    return _mpl_finish(fig, size)


# --------------------------------------------------------------------------- legend + file


def _font(size: int) -> Any:
    from matplotlib import get_data_path
    from PIL import ImageFont

    return ImageFont.truetype(str(Path(get_data_path()) / "fonts" / "ttf" / "DejaVuSans.ttf"), size)


def _compose(image: np.ndarray, legend: Legend, title: str | None, backend: str) -> Any:
    """Title bar, legend panel (swatches or a colour ramp) drawn onto the render."""
    from matplotlib import colormaps
    from PIL import Image, ImageDraw

    img = Image.fromarray(image)
    draw = ImageDraw.Draw(img, "RGBA")
    w, h = img.size
    scale = max(w, h) / 1024
    font = _font(max(10, round(15 * scale)))
    small = _font(max(9, round(12 * scale)))
    pad = round(10 * scale)
    if title:
        draw.text((pad, pad), title, fill=(20, 20, 20), font=font)
    lines = [legend.title]
    y0 = pad * 2 + round(18 * scale) if title else pad
    box_w = round(240 * scale)
    line_h = round(19 * scale)
    n_rows = 1 + len(legend.swatches) + (3 if legend.ramp else 0)
    draw.rectangle(
        (pad, y0, pad + box_w, y0 + n_rows * line_h + pad),
        fill=(255, 255, 255, 215),
        outline=(160, 160, 160, 255),
    )
    draw.text((pad * 2, y0 + pad // 2), lines[0], fill=(30, 30, 30), font=small)
    y = y0 + pad // 2 + line_h
    for text, colour in legend.swatches:
        c = tuple(round(float(v) * 255) for v in colour)
        draw.rectangle(
            (pad * 2, y + 3, pad * 2 + round(14 * scale), y + 3 + round(12 * scale)), fill=c
        )
        draw.text((pad * 2 + round(22 * scale), y), text, fill=(30, 30, 30), font=small)
        y += line_h
    if legend.ramp:
        cmap, lo, hi, label = legend.ramp
        bar_w = box_w - 3 * pad
        ramp = (colormaps[cmap](np.linspace(0, 1, bar_w))[:, :3] * 255).astype(np.uint8)
        bar = np.repeat(ramp[None], round(12 * scale), axis=0)
        img.paste(Image.fromarray(bar), (pad * 2, y + 4))
        y += line_h
        draw.text((pad * 2, y), f"{lo:.2f}", fill=(30, 30, 30), font=small)
        hi_text = f"{hi:.2f}"
        tw = draw.textlength(hi_text, font=small)
        draw.text((pad * 2 + bar_w - tw, y), hi_text, fill=(30, 30, 30), font=small)
        draw.text((pad * 2, y + line_h), label, fill=(30, 30, 30), font=small)
    if backend != "open3d":
        note = "matplotlib fallback (no Open3D renderer)"
        draw.text((pad, h - pad - round(14 * scale)), note, fill=(120, 60, 60), font=small)
    return img


def _save(img: Any, path: str | Path) -> Path:
    path = Path(path)
    with atomic_path(path) as tmp:
        img.save(tmp, format="PNG")
    return path


def _try_open3d(geoms: list, camera: Camera, size: tuple[int, int]) -> tuple[Any, str]:
    """(image, 'open3d'), or (None, 'matplotlib') with a warning when the renderer fails; after
    one failure the process stops trying (a second timeout would only cost time)."""
    if _BROKEN:
        return None, "matplotlib"
    try:
        return _render_open3d(geoms, camera, size), "open3d"
    except RuntimeError as err:
        _BROKEN.append(str(err))
        warnings.warn(
            f"{err}; drawing with matplotlib instead (and for the rest of this run)",
            RenderWarning,
            stacklevel=3,
        )
        return None, "matplotlib"


def _backend_or_warn() -> str:
    if _BROKEN:
        return "matplotlib"
    backend = renderer_backend()
    if backend == "matplotlib" and os.environ.get("WORKBENCH_RENDERER", "auto") == "auto":
        warnings.warn(
            "the Open3D offscreen renderer cannot start here; drawing with matplotlib instead "
            "(install libvulkan1 and mesa-vulkan-drivers for software Vulkan)",
            RenderWarning,
            stacklevel=3,
        )
    return backend


# --------------------------------------------------------------------------- public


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
    view : {'iso', 'front', 'side', 'oblique', 'top'} — camera preset from the cloud's bounds.
    point_size : pixels (default 2 per 1024 px of width; highlighted points twice that).
    """
    xyz = np.column_stack([cloud["x"], cloud["y"], cloud["z"]]).astype(np.float64)
    if xyz.shape[0] == 0:
        msg = "render_cloud: the cloud has no points"
        raise ValueError(msg)
    rgb, highlight, legend = cloud_colours(cloud, color, layers=layers)
    camera = camera_for(xyz, view, size)
    backend = _backend_or_warn()
    image = None
    if backend == "open3d":
        ps = point_size or max(1.0, round(3.0 * size[0] / 1024))
        geoms = [
            (name, xyz[sel], rgb[sel], None, s)
            for name, sel, s in (("base", ~highlight, ps), ("highlight", highlight, 2 * ps))
            if sel.any()
        ]
        image, backend = _try_open3d(geoms, camera, size)
    if image is None:
        image = _render_mpl_points(xyz, rgb, highlight, camera, size)
    return _save(_compose(image, legend, title, backend), path)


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
        colours, _, _ = _ramp(vertices[:, 2])
    return vertices, faces, colours


def render_mesh(
    mesh: Any,
    path: str | Path,
    *,
    view: str = "iso",
    size: tuple[int, int] = DEFAULT_SIZE,
    title: str | None = None,
    legend: Legend | None = None,
) -> Path:
    """Render a trimesh mesh (its vertex colours, else a height ramp), hill-shaded, to a PNG."""
    vertices, faces, colours = _mesh_arrays(mesh)
    camera = camera_for(vertices, view, size)
    if legend is None:
        z = vertices[:, 2]
        legend = Legend(
            "colour: height z", ramp=("viridis", float(z.min()), float(z.max()), "z (m)")
        )
    backend = _backend_or_warn()
    colours = np.clip(colours * _hillshade(vertices, faces)[:, None], 0, 1)
    image = None
    if backend == "open3d":
        image, backend = _try_open3d([("mesh", vertices, colours, faces, 1.0)], camera, size)
    if image is None:
        image = _render_mpl_mesh(vertices, faces, colours, camera, size)
    return _save(_compose(image, legend, title, backend), path)


def render_map(
    layers: Any,
    path: str | Path,
    *,
    view: str = "top",
    size: tuple[int, int] = DEFAULT_SIZE,
    title: str | None = None,
) -> Path:
    """The height map as a lit terrain surface (height ramp, obstacle cells red); 'top' looks
    straight down, north up. Unknown cells have no surface (background)."""
    from workbench.io.meshes import height_range, terrain_mesh

    mesh = terrain_mesh(layers)
    lo, hi = height_range(mesh.vertex_attributes["height"])
    n_obst = len({int(o.get("id", k)) for k, o in enumerate(layers.obstacles)})
    swatches = [("obstacle cell (memory ≥ 1)", (220 / 255, 40 / 255, 40 / 255))]
    if n_obst:
        swatches[0] = (f"obstacle cell, {n_obst} obstacles", swatches[0][1])
    swatches.append(("unknown: no surface", BACKGROUND))
    legend = Legend("height map", tuple(swatches), ramp=("viridis", lo, hi, "height (m)"))
    vertices, faces, colours = _mesh_arrays(mesh)
    colours = np.clip(colours * _hillshade(vertices, faces)[:, None], 0, 1)
    camera = camera_for(vertices, view, size)
    backend = _backend_or_warn()
    image = None
    if backend == "open3d":
        # one square point per cell, sized to cover it: a software rasteriser draws points in a
        # fraction of the time it needs for the same surface as triangles
        image, backend = _try_open3d(
            [("cells", vertices, colours, None, _cell_pixels(camera, size, layers.cell))],
            camera,
            size,
        )
    if image is None:
        image = _render_mpl_mesh(vertices, faces, colours, camera, size)
    return _save(_compose(image, legend, title, backend), path)


def _cell_pixels(camera: Camera, size: tuple[int, int], cell: float) -> float:
    """Point size (px) that covers one map cell at the scene's centre."""
    if camera.ortho is not None:
        left, right, _, _ = camera.ortho
        px_per_m = size[0] / (right - left)
    else:
        focal = (size[1] / 2) / np.tan(np.deg2rad(camera.fov_deg / 2))
        px_per_m = focal / float(np.linalg.norm(camera.eye - camera.centre))
    return float(max(1.0, np.ceil(1.5 * cell * px_per_m)))
