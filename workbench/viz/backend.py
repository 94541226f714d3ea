"""The two back ends that turn geometry into pixels: Open3D's offscreen Filament renderer on
software Vulkan (in a worker process, with a time limit) and the matplotlib projection it falls
back to, with a `RenderWarning`, when no renderer can start or a frame takes too long.

`WORKBENCH_RENDERER` = auto (probe Open3D), open3d or matplotlib; `WORKBENCH_RENDER_TIMEOUT`
seconds per frame (default 180); `WORKBENCH_RENDER_INPROCESS` draws in this process.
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
from typing import Any

import numpy as np

from workbench.errors import InputError
from workbench.viz.camera import Camera, bounds
from workbench.viz.colours import BACKGROUND

__all__ = [
    "RenderWarning",
    "backend_or_warn",
    "render_mpl_mesh",
    "render_mpl_points",
    "renderer_backend",
    "try_open3d",
]

log = logging.getLogger(__name__)


class RenderWarning(UserWarning):
    """The Open3D renderer could not start: the picture was drawn with matplotlib instead."""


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
        raise InputError(msg)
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
    for a mesh, (k, 2) for line segments or None for points, point size or line width).
    Returns (h, w, 3) uint8."""
    import open3d.visualization.rendering as rendering

    from workbench.io.o3d import to_pointcloud, to_trianglemesh

    with _quiet_native_output():
        renderer = rendering.OffscreenRenderer(*size)
        scene = renderer.scene
        scene.set_background([*BACKGROUND, 1.0])
        # no tone mapping / colour grading: the legend's colours are the picture's colours
        scene.view.set_post_processing(False)
        for name, vertices, colours, faces, point_size in geometries:
            mat = rendering.MaterialRecord()
            mat.shader = "defaultUnlit"
            if faces is None:
                geom = to_pointcloud(vertices, colors=colours)
            elif faces.shape[1] == 2:  # line segments (a ground grid): one colour per vertex
                import open3d as o3d

                geom = o3d.geometry.LineSet(
                    o3d.utility.Vector3dVector(np.asarray(vertices, np.float64)),
                    o3d.utility.Vector2iVector(np.asarray(faces, np.int32)),
                )
                geom.colors = o3d.utility.Vector3dVector(
                    np.asarray(colours, np.float64)[faces[:, 0]]
                )
                mat.shader = "unlitLine"
                mat.line_width = float(point_size)
            else:
                geom = to_trianglemesh(vertices, faces, vertex_colors=colours)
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
    lo, hi = bounds(xyz)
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


#: line segments (k, 2, 3) m and their rgb, and (xyz, text) labels, drawn into a fallback picture
Overlay = tuple[np.ndarray | None, tuple[float, float, float], list[tuple[np.ndarray, str]]]


def _mpl_overlay(ax: Any, camera: Camera, overlay: Overlay | None, size: tuple[int, int]) -> None:
    """The ground grid and its metre labels, drawn by matplotlib in its own projection (the
    Open3D path projects the labels itself, `workbench.viz.camera.project`)."""
    if overlay is None:
        return
    segments, colour, labels = overlay
    fontsize = max(6.0, 9.0 * max(size) / 1024)
    top = camera.ortho is not None
    if segments is not None and len(segments):
        for a, b in segments:
            if top:
                ax.plot([a[0], b[0]], [a[1], b[1]], color=colour, lw=0.6, zorder=0)
            else:
                ax.plot([a[0], b[0]], [a[1], b[1]], [a[2], b[2]], color=colour, lw=0.6)
    for xyz, text in labels:
        if top:
            ax.text(xyz[0], xyz[1], text, fontsize=fontsize, ha="center", va="center")
        else:
            ax.text(xyz[0], xyz[1], xyz[2], text, fontsize=fontsize, ha="center", va="center")


def render_mpl_points(
    xyz: np.ndarray,
    rgb: np.ndarray,
    highlight: np.ndarray,
    camera: Camera,
    size: tuple[int, int],
    overlay: Overlay | None = None,
) -> np.ndarray:
    fig = _mpl_canvas(size)
    ax = _mpl_axes(fig, xyz, camera)
    _mpl_overlay(ax, camera, overlay, size)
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


def render_mpl_mesh(
    vertices: np.ndarray,
    faces: np.ndarray,
    rgb: np.ndarray,
    camera: Camera,
    size: tuple[int, int],
    overlay: Overlay | None = None,
) -> np.ndarray:
    from mpl_toolkits.mplot3d.art3d import Poly3DCollection

    fig = _mpl_canvas(size)
    ax = _mpl_axes(fig, vertices, camera)
    _mpl_overlay(ax, camera, overlay, size)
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


def try_open3d(geoms: list, camera: Camera, size: tuple[int, int]) -> tuple[Any, str]:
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


def backend_or_warn() -> str:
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
