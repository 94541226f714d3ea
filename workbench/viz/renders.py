"""Offscreen pictures of clouds, height maps and meshes: the picture functions.

Each draws through `workbench.viz.backend` (Open3D's Filament renderer on software Vulkan, or a
matplotlib projection with a warning when no renderer can start), with colours from
`workbench.viz.colours` and a camera from `workbench.viz.camera`, then adds the title and legend.
Camera presets are fixed functions of the data's bounds, so the same input gives the same
picture, byte for byte. Every name this module had before the split is still importable here.
"""

from __future__ import annotations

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
from workbench.viz.camera import DEFAULT_SIZE, VIEWS, camera_for, cell_pixels
from workbench.viz.colours import (
    BACKGROUND,
    COLOR_MODES,
    Legend,
    cloud_colours,
    height_range,
    ramp,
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

    Points with a NaN or inf coordinate are left out (and counted in the log).
    """
    from workbench.io.cloud_fields import finite_cloud, xyz_of

    cloud, _ = finite_cloud(cloud, where=f"render {path}")
    xyz = xyz_of(cloud)
    if xyz.shape[0] == 0:
        msg = "render_cloud: the cloud has no points"
        raise ValueError(msg)
    rgb, highlight, legend = cloud_colours(cloud, color, layers=layers)
    camera = camera_for(xyz, view, size)
    backend = backend_or_warn()
    image = None
    if backend == "open3d":
        ps = point_size or max(1.0, round(3.0 * size[0] / 1024))
        geoms = [
            (name, xyz[sel], rgb[sel], None, s)
            for name, sel, s in (("base", ~highlight, ps), ("highlight", highlight, 2 * ps))
            if sel.any()
        ]
        image, backend = try_open3d(geoms, camera, size)
    if image is None:
        image = render_mpl_points(xyz, rgb, highlight, camera, size)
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
        colours, _, _ = ramp(vertices[:, 2])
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
    backend = backend_or_warn()
    colours = np.clip(colours * _hillshade(vertices, faces)[:, None], 0, 1)
    image = None
    if backend == "open3d":
        image, backend = try_open3d([("mesh", vertices, colours, faces, 1.0)], camera, size)
    if image is None:
        image = render_mpl_mesh(vertices, faces, colours, camera, size)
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
    from workbench.io.meshes import terrain_mesh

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
    backend = backend_or_warn()
    image = None
    if backend == "open3d":
        # one square point per cell, sized to cover it: a software rasteriser draws points in a
        # fraction of the time it needs for the same surface as triangles
        image, backend = try_open3d(
            [("cells", vertices, colours, None, cell_pixels(camera, size, layers.cell))],
            camera,
            size,
        )
    if image is None:
        image = render_mpl_mesh(vertices, faces, colours, camera, size)
    return _save(_compose(image, legend, title, backend), path)
