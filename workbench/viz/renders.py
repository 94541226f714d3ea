"""Offscreen pictures of clouds, height maps and meshes: the picture functions.

Each draws through `workbench.viz.backend` (Open3D's Filament renderer on software Vulkan, or a
matplotlib projection with a warning when no renderer can start), with colours from
`workbench.viz.colours` and a camera from `workbench.viz.camera`, then puts it in the picture
frame of `workbench.viz.frame` (title, legend panel, grid labels, ticks, scale bar).
Camera presets are fixed functions of the data's bounds, so the same input gives the same
picture, byte for byte. Every name this module had before the split is still importable here.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import replace
from pathlib import Path
from typing import Any

import numpy as np

from workbench.errors import InputError
from workbench.viz.backend import (
    RenderWarning,
    backend_or_warn,
    render_mpl_mesh,
    render_mpl_points,
    renderer_backend,
    try_open3d,
)
from workbench.viz.camera import DEFAULT_SIZE, VIEWS, bounds, cell_pixels
from workbench.viz.colours import (
    BACKGROUND,
    COLOR_MODES,
    MAP_PERCENTILES,
    OBSTACLE_RGBA,
    Legend,
    cloud_colours,
    height_scale,
)
from workbench.viz.frame import (
    GRID_RGB,
    Frame,
    Layout,
    compose,
    frame_view,
    grid_geometry,
    save_png,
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

#: old private names of the one-module renders, now in camera/colours/backend/frame
_RENAMED = {
    "_ramp": "ramp",
    "_hex": "hex_rgb",
    "_bounds": "bounds",
    "_cell_pixels": "cell_pixels",
    "_try_open3d": "try_open3d",
    "_backend_or_warn": "backend_or_warn",
    "_render_mpl_points": "render_mpl_points",
    "_render_mpl_mesh": "render_mpl_mesh",
    "_font": "load_font",
    "_Layout": "Layout",
    "_layout": "layout",
    "_ground_grid": "ground_grid",
    "_digits": "tick_digits",
    "_grid_geometry": "grid_geometry",
    "_boxes_overlap": "boxes_overlap",
    "_Frame": "Frame",
    "_compose": "compose",
    "_wrap": "wrap",
    "_grid_text": "grid_text",
    "_px_per_m": "px_per_m",
    "_draw_map_frame": "draw_map_frame",
    "_text_up": "text_up",
    "_draw_scale_and_north": "draw_scale_and_north",
    "_save": "save_png",
}


def __getattr__(name: str) -> Any:
    """Every name this module had before the split (CLASS_COLOURS, Camera, _BROKEN, …) resolves
    to the module that holds it now, so old imports keep working."""
    from workbench.viz import backend, camera, colours, frame

    target = _RENAMED.get(name, name)
    for module in (colours, camera, backend, frame):
        if hasattr(module, target):
            return getattr(module, target)
    msg = f"module {__name__!r} has no attribute {name!r}"
    raise AttributeError(msg)


def _outside(xyz: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> int:
    """Points outside the framed box (robust bounds widened by 10 %): far returns the camera
    leaves out of the picture on purpose."""
    margin = 0.1 * (hi - lo) + 0.05
    return int((~((xyz >= lo - margin) & (xyz <= hi + margin)).all(axis=1)).sum())


def _picture(
    path: str | Path,
    lay: Layout,
    frame: Frame,
    segs: np.ndarray | None,
    legend: Legend,
    title: str | None,
    open3d_geometries: Callable[[], list[tuple]],
    fallback: Callable[[Any, tuple[int, int], tuple], np.ndarray],
) -> Path:
    """Draw with Open3D (the ground grid's lines and `open3d_geometries()`), else with the
    matplotlib `fallback(camera, view_size, overlay)` (it draws the grid's labels itself), put the
    render in its frame and write the PNG: the tail all three renderers share."""
    backend = backend_or_warn()
    image = None
    if backend == "open3d":
        geoms = [grid_geometry(segs)] if segs is not None else []
        geoms += open3d_geometries()
        image, backend = try_open3d(geoms, frame.camera, lay.view_size)
    if image is None:
        image = fallback(frame.camera, lay.view_size, (segs, GRID_RGB, frame.labels))
        frame.draw_labels = False
    return save_png(compose(image, lay, legend, title, backend, frame), path)


def _mesh_fallback(vertices: np.ndarray, faces: np.ndarray, colours: np.ndarray) -> Callable:
    def draw(camera: Any, vsize: tuple[int, int], overlay: tuple) -> np.ndarray:
        return render_mpl_mesh(vertices, faces, colours, camera, vsize, overlay)

    return draw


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
        raise InputError(msg)
    rgb, highlight, legend = cloud_colours(cloud, color, layers=layers)
    ground = legend.scale.ground if legend.scale is not None else None
    lay, frame, segs = frame_view(xyz, view, size, ground=ground)
    far = _outside(xyz, *bounds(xyz))
    if far:
        legend = replace(legend, notes=(*legend.notes, f"{far} far points outside the frame"))

    def points() -> list[tuple]:
        ps = point_size or max(1.0, round(3.0 * lay.view_size[0] / 1024))
        return [
            (name, xyz[sel], rgb[sel], None, s)
            for name, sel, s in (("base", ~highlight, ps), ("highlight", highlight, 2 * ps))
            if sel.any()
        ]

    def fallback(camera: Any, vsize: tuple[int, int], overlay: tuple) -> np.ndarray:
        return render_mpl_points(xyz, rgb, highlight, camera, vsize, overlay)

    return _picture(path, lay, frame, segs, legend, title, points, fallback)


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
    lay, frame, segs = frame_view(vertices, view, size)
    if legend is None:
        legend = _height_legend("colour: height above ground", vertices[:, 2])
    colours = np.clip(colours * _hillshade(vertices, faces)[:, None], 0, 1)
    return _picture(
        path,
        lay,
        frame,
        segs,
        legend,
        title,
        lambda: [("mesh", vertices, colours, faces, 1.0)],
        _mesh_fallback(vertices, faces, colours),
    )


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
    lay, frame, segs = frame_view(vertices, view, size)

    def cells() -> list[tuple]:
        # one square point per cell, sized to cover it: a software rasteriser draws points in a
        # fraction of the time it needs for the same surface as triangles
        px = cell_pixels(frame.camera, lay.view_size, layers.cell)
        return [("cells", vertices, colours, None, px)]

    return _picture(
        path, lay, frame, segs, legend, title, cells, _mesh_fallback(vertices, faces, colours)
    )
