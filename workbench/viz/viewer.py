"""An interactive Open3D window on a run: the cloud with kept/removed and class toggles, and the
map layers (height surface, obstacle memory) beside it. Needs a display; `render` does not.

The window opens framed on the data's robust bounds (0.5–99.5 percentiles, as the renders), from
the renders' iso direction, with a thin grey box round them: a few far impulse points do not
shrink the scene to a dot (they stay drawn, outside the frame; scroll out to see them).
"""

from __future__ import annotations

import logging
import os
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["ViewerState", "display_available", "frame_box", "view"]

log = logging.getLogger(__name__)

HELP = """workbench view keys:
  K  points: all -> kept only -> removed only
  C  colour: height -> keep -> label -> class
  M  map layer: off -> height surface -> obstacle memory
  H  this help        Q / Esc  quit"""


def display_available() -> bool:
    """True when an X11 or Wayland display is set for this process."""
    return bool(os.environ.get("DISPLAY") or os.environ.get("WAYLAND_DISPLAY"))


class ViewerState:
    """What the window shows; the key handlers only change this and redraw (testable alone)."""

    SUBSETS = ("all", "kept", "removed")
    COLOURS = ("height", "keep", "label", "class")
    LAYERS = ("off", "height", "memory")

    def __init__(self, cloud: dict[str, np.ndarray] | None, layers: Any = None) -> None:
        self.cloud = cloud
        self.layers = layers
        self.subset = 0
        self.colour = 0
        self.layer = 1 if cloud is None and layers is not None else 0

    def next_subset(self) -> str:
        self.subset = (self.subset + 1) % len(self.SUBSETS)
        return self.SUBSETS[self.subset]

    def next_colour(self) -> str:
        for _ in self.COLOURS:
            self.colour = (self.colour + 1) % len(self.COLOURS)
            if self._colour_ok(self.COLOURS[self.colour]):
                break
        return self.COLOURS[self.colour]

    def next_layer(self) -> str:
        self.layer = (self.layer + 1) % len(self.LAYERS)
        if self.layers is None:
            self.layer = 0
        return self.LAYERS[self.layer]

    def _colour_ok(self, mode: str) -> bool:
        c = self.cloud or {}
        if mode == "keep":
            return "keep" in c
        if mode == "label":
            return "label" in c and bool((np.asarray(c["label"]) != 255).any())
        if mode == "class":
            return "class" in c or (self.layers is not None and "memory" in self.layers.layers)
        return True

    def points(self) -> tuple[np.ndarray, np.ndarray]:
        """(n, 3) xyz and (n, 3) rgb of the points currently shown."""
        from workbench.viz.renders import cloud_colours

        if self.cloud is None:
            return np.zeros((0, 3)), np.zeros((0, 3))
        c = self.cloud
        xyz = np.column_stack([c["x"], c["y"], c["z"]])
        rgb, _, _ = cloud_colours(c, self.COLOURS[self.colour], layers=self.layers)
        sel = np.isfinite(xyz).all(axis=1)  # an organized PCD's NaN points: never to Open3D
        if "keep" in c and self.SUBSETS[self.subset] != "all":
            kept = np.asarray(c["keep"]) != 0
            sel &= kept if self.SUBSETS[self.subset] == "kept" else ~kept
        return xyz[sel], rgb[sel]

    def surface(self) -> Any:
        """The map layer as a trimesh mesh (height ramp or memory colours), or None."""
        if self.layers is None or self.LAYERS[self.layer] == "off":
            return None
        from workbench.io.meshes import terrain_mesh

        mesh = terrain_mesh(self.layers)
        if self.LAYERS[self.layer] == "memory":
            mem = np.asarray(mesh.vertex_attributes["memory"], np.int64)
            from matplotlib import colormaps

            rgba = (colormaps["YlOrRd"](np.clip(mem, 0, 9) / 9.0) * 255).astype(np.uint8)
            rgba[mem == 0] = (225, 232, 215, 255)
            rgba[mem < 0] = (200, 200, 200, 255)
            mesh.visual.vertex_colors = rgba
        return mesh


def frame_box(xyz: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(lo, hi) corners (m) the window frames: the renders' robust bounds of `xyz` (finite
    points), widened by 2 % so the outermost kept points are not on the window's edge."""
    from workbench.viz.camera import bounds

    xyz = xyz[np.isfinite(xyz).all(axis=1)]
    if xyz.shape[0] == 0:
        return np.zeros(3), np.ones(3)
    lo, hi = bounds(xyz)
    margin = 0.02 * (hi - lo) + 1e-3
    return lo - margin, hi + margin


def _box_lines(lo: np.ndarray, hi: np.ndarray) -> Any:
    import open3d as o3d

    box = o3d.geometry.AxisAlignedBoundingBox(lo, hi)
    lines = o3d.geometry.LineSet.create_from_axis_aligned_bounding_box(box)
    lines.paint_uniform_color((0.75, 0.75, 0.78))
    return lines


def _load(path: Path, mount: Any, default_mount: Any) -> tuple[dict[str, np.ndarray] | None, Any]:
    from workbench.io.registry import convert, kind_of, load
    from workbench.io.runs import find_run

    if path.is_dir():
        run = find_run(path)
        return run.load_cloud(mount, default_mount), run.load_map()
    obj = load(path)
    kind = kind_of(obj)
    if kind == "map":
        return None, obj
    if kind == "block":
        return convert(obj, "cloud", mount=mount, default_mount=default_mount), None
    if kind == "cloud":
        return obj, None
    verts = np.asarray(obj.vertices)
    return {"x": verts[:, 0], "y": verts[:, 1], "z": verts[:, 2]}, None


def view(
    path: str | Path,
    *,
    mount: Any = None,
    default_mount: Any = None,
    screenshot: str | Path | None = None,
    size: tuple[int, int] = (1280, 900),
) -> None:
    """Open the window (blocks until it is closed); with `screenshot`, draw one frame, write it
    as a PNG there and close (for tests and documentation). `mount` overrides a range log's
    own; `default_mount(source)` is asked when the log has none."""
    import open3d as o3d

    from workbench.io.o3d import set_points, set_trianglemesh
    from workbench.viz.camera import VIEWS

    cloud, layers = _load(Path(path), mount, default_mount)
    state = ViewerState(cloud, layers)
    vis = o3d.visualization.VisualizerWithKeyCallback()
    vis.create_window(
        window_name=f"workbench view — {path}",
        width=int(size[0]),
        height=int(size[1]),
        visible=screenshot is None,
    )
    pcd = o3d.geometry.PointCloud()
    mesh_geom = o3d.geometry.TriangleMesh()

    def redraw(first: bool = False) -> None:
        xyz, rgb = state.points()
        set_points(pcd, xyz, rgb)
        surface = state.surface()
        if surface is not None:
            set_trianglemesh(
                mesh_geom,
                np.asarray(surface.vertices),
                np.asarray(surface.faces),
                np.asarray(surface.visual.vertex_colors)[:, :3] / 255.0,
            )
            mesh_geom.compute_vertex_normals()
        else:
            mesh_geom.clear()
        if first:
            # the frame box sets the view's bounds; the data joins without resetting them, so
            # far impulses do not decide the zoom
            shown = [np.asarray(pcd.points)]
            if surface is not None:
                shown.append(np.asarray(surface.vertices))
            lo, hi = frame_box(np.concatenate(shown) if shown else np.zeros((0, 3)))
            vis.add_geometry(_box_lines(lo, hi), reset_bounding_box=True)
            vis.add_geometry(pcd, reset_bounding_box=False)
            vis.add_geometry(mesh_geom, reset_bounding_box=False)
            azim, elev = (np.deg2rad(v) for v in VIEWS["iso"])
            ctr = vis.get_view_control()
            ctr.set_lookat((lo + hi) / 2)
            ctr.set_front([np.cos(elev) * np.cos(azim), np.cos(elev) * np.sin(azim), np.sin(elev)])
            ctr.set_up([0.0, 0.0, 1.0])
            ctr.set_zoom(0.5)
            # everything stays drawn: the far clipping plane beyond the farthest point
            everything = np.concatenate(shown) if shown else np.zeros((1, 3))
            everything = everything[np.isfinite(everything).all(axis=1)]
            if everything.size:
                reach = float(np.linalg.norm(everything - (lo + hi) / 2, axis=1).max())
                ctr.set_constant_z_far(4.0 * reach + 10.0)
        else:
            vis.update_geometry(pcd)
            vis.update_geometry(mesh_geom)

    def key(action: Any) -> Any:
        def handler(_vis: Any) -> bool:
            print(f"workbench view: {action()}")
            redraw()
            return True

        return handler

    redraw(first=True)
    vis.register_key_callback(ord("K"), key(lambda: f"points: {state.next_subset()}"))
    vis.register_key_callback(ord("C"), key(lambda: f"colour: {state.next_colour()}"))
    vis.register_key_callback(ord("M"), key(lambda: f"map layer: {state.next_layer()}"))
    vis.register_key_callback(ord("H"), key(lambda: HELP))
    if screenshot is not None:
        for _ in range(2):
            vis.poll_events()
            vis.update_renderer()
        vis.capture_screen_image(str(screenshot), do_render=True)
        vis.destroy_window()
        return
    print(HELP)
    vis.run()
    vis.destroy_window()
