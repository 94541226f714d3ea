"""Meshes: a terrain mesh from the height map (eq. 7, 11) with per-vertex height, slope and
obstacle memory (eq. 13), and a surface mesh from a survey cloud (Open3D Poisson with density
trimming, or ball pivoting); written with trimesh as PLY, OBJ, STL or GLB. PLY, OBJ and STL keep
the map frame (x, y, z; Z up); GLB is +Y up as glTF 2.0 requires (`Z_UP_TO_GLTF`: map z is glTF
+y, map y is glTF −z), so every glTF viewer stands the terrain on its ground.
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from workbench.atomic import atomic_path
from workbench.io.errors import FormatError
from workbench.viz.colours import height_colours, height_range

__all__ = [
    "MESH_FORMATS",
    "Z_UP_TO_GLTF",
    "MeshError",
    "height_colours",
    "height_range",
    "slope_deg",
    "surface_mesh",
    "terrain_mesh",
    "write_mesh",
]

MESH_FORMATS = ("ply", "obj", "stl", "glb")

#: the map frame (x forward, y left, z up: REP 103) → glTF's (+y up, +z toward the viewer,
#: right-handed): a −90° rotation about x, (x, y, z) → (x, z, −y)
Z_UP_TO_GLTF = np.array(
    [[1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0, 0.0], [0.0, -1.0, 0.0, 0.0], [0.0, 0.0, 0.0, 1.0]]
)

#: seconds a Poisson or ball-pivoting reconstruction may take before it is stopped (`export
#: --timeout`); it runs in a worker process, so a hang or a crash inside Open3D is an error
MESH_TIMEOUT_S = 300.0


class MeshError(FormatError):
    """A mesh cannot be built from the input or written in a format."""


def slope_deg(height: np.ndarray, cell: float) -> np.ndarray:
    """(n_x, n_y) terrain slope in degrees from the height field (m) on cells of `cell` m.

    Central differences where both neighbours are known, one-sided where only one is, 0 where
    neither is; NaN where the height is unknown.
    """
    h = np.asarray(height, np.float64)
    grads = []
    for axis in (0, 1):
        fwd = np.full_like(h, np.nan)
        bwd = np.full_like(h, np.nan)
        sl_hi = [slice(None)] * 2
        sl_lo = [slice(None)] * 2
        sl_hi[axis], sl_lo[axis] = slice(1, None), slice(None, -1)
        fwd[tuple(sl_lo)] = (h[tuple(sl_hi)] - h[tuple(sl_lo)]) / cell
        bwd[tuple(sl_hi)] = (h[tuple(sl_hi)] - h[tuple(sl_lo)]) / cell
        both = np.isfinite(fwd) & np.isfinite(bwd)
        g = np.where(both, 0.5 * (np.nan_to_num(fwd) + np.nan_to_num(bwd)), np.nan)
        g = np.where(~both & np.isfinite(fwd), fwd, g)
        g = np.where(~both & np.isfinite(bwd), bwd, g)
        grads.append(np.nan_to_num(g))
    slope = np.degrees(np.arctan(np.hypot(grads[0], grads[1])))
    return np.where(np.isfinite(h), slope, np.nan)


def terrain_mesh(layers: Any, *, layer: str | None = None) -> Any:
    """A `trimesh.Trimesh` through the centres of the known cells of a height layer.

    Parameters
    ----------
    layers : MapLayers.
    layer : height layer to use; default `height_smoothed` when present (eq. 11 fills small gaps),
        else `height`.

    Returns
    -------
    mesh : vertices (n, 3) float64 m at cell centres, two triangles per 2 × 2 block of known cells,
        faces counter-clockwise seen from above (normals up). `vertex_attributes`: height
        (float32, m), slope_deg (float32), memory (int8, −1 unknown when the map has none),
        cell_m, cell_n (int32 grid indices). Vertex colours: height ramp, obstacles red.
    """
    import trimesh

    name = layer or ("height_smoothed" if "height_smoothed" in layers.layers else "height")
    if name not in layers.layers:
        msg = f"terrain_mesh: the map has no layer {name!r}"
        raise MeshError(msg)
    h = np.asarray(layers.layers[name], np.float64)
    known = np.isfinite(h)
    if known.sum() < 3:
        msg = f"terrain_mesh: layer {name!r} has {int(known.sum())} known cells; a mesh needs a 2 x 2 block"
        raise MeshError(msg)
    index = np.full(h.shape, -1, np.int64)
    mi, ni = np.nonzero(known)
    index[mi, ni] = np.arange(mi.size)
    xc, yc = layers.cell_centres()
    vertices = np.column_stack([xc[mi], yc[ni], h[mi, ni]])
    a = index[:-1, :-1]
    b = index[1:, :-1]
    c = index[1:, 1:]
    d = index[:-1, 1:]
    quad = (a >= 0) & (b >= 0) & (c >= 0) & (d >= 0)
    a, b, c, d = a[quad], b[quad], c[quad], d[quad]
    # (m, n) → (m+1, n) → (m+1, n+1) is counter-clockwise in the x-y plane: normals point up
    faces = np.concatenate([np.column_stack([a, b, c]), np.column_stack([a, c, d])])
    if faces.size == 0:
        msg = f"terrain_mesh: layer {name!r} has no 2 x 2 block of known cells"
        raise MeshError(msg)
    # keep only vertices that a face uses (an isolated known cell is no surface)
    sel = np.unique(faces)
    remap = np.full(mi.size, -1, np.int64)
    remap[sel] = np.arange(sel.size)
    faces = remap[faces]
    mi, ni, vertices = mi[sel], ni[sel], vertices[sel]
    memory = layers.layers.get("memory")
    vmem = memory[mi, ni].astype(np.int8) if memory is not None else np.full(mi.size, -1, np.int8)
    mesh = trimesh.Trimesh(
        vertices=vertices,
        faces=faces,
        vertex_colors=height_colours(h[mi, ni], vmem),
        process=False,
    )
    slope = slope_deg(h, layers.cell)
    mesh.vertex_attributes["height"] = h[mi, ni].astype(np.float32)
    mesh.vertex_attributes["slope_deg"] = slope[mi, ni].astype(np.float32)
    mesh.vertex_attributes["memory"] = vmem
    mesh.vertex_attributes["cell_m"] = mi.astype(np.int32)
    mesh.vertex_attributes["cell_n"] = ni.astype(np.int32)
    mesh.metadata.update({"source_layer": name, "cell_m": float(layers.cell)})
    return mesh


def surface_mesh(
    cloud: dict[str, np.ndarray],
    *,
    method: str = "poisson",
    voxel: float | None = None,
    normal_radius: float | None = None,
    depth: int = 8,
    density_quantile: float = 0.05,
    radii: tuple[float, ...] | None = None,
    viewpoint: tuple[float, float, float] | None = None,
    timeout: float | None = MESH_TIMEOUT_S,
) -> Any:
    """A surface mesh from a survey cloud with Open3D, as a `trimesh.Trimesh`.

    Parameters
    ----------
    cloud : dict of (n_points,) arrays with x y z (m); only kept points (`keep` ≠ 0) with finite
        coordinates are used (the number of non-finite ones dropped is in the metadata).
    method : {'poisson', 'ball-pivoting'} — Poisson (watertight, then trimmed: vertices whose
        density is below the `density_quantile` quantile or that lie over two octree cells from
        every point go, and the mesh is cropped to the cloud's robust bounding box; see
        `_trim_poisson`) or ball pivoting (open surfaces, holes where the cloud is sparse).
    voxel : down-sample first to this voxel size (m); None keeps every point.
    normal_radius : radius (m) of the normal estimation; default 3 × the median spacing.
    depth : Poisson octree depth. radii : ball radii (m); default (1, 2, 4) × the median spacing.
    viewpoint : where the scanner stood (normals face it); default normals face up.
    timeout : seconds the reconstruction may take (default `MESH_TIMEOUT_S`; None or 0: no
        limit); it runs in a worker process, and a run past the limit or a crash of Open3D is a
        `MeshError` saying so.
    """
    import trimesh

    from workbench.io.cloud_fields import finite_cloud, xyz_of
    from workbench.io.clouds import voxel_downsample
    from workbench.io.worker import WorkerError, run_in_worker

    if method not in ("poisson", "ball-pivoting"):
        msg = f"surface_mesh: method must be 'poisson' or 'ball-pivoting', got {method!r}"
        raise MeshError(msg, field="method")
    if "keep" in cloud:
        kept = np.asarray(cloud["keep"]) != 0
        cloud = {k: np.asarray(v)[kept] for k, v in cloud.items()}
    # NaN/inf points crash Poisson (segfault) and hang ball pivoting: they never reach Open3D
    cloud, dropped = finite_cloud(cloud, where="surface_mesh")
    if voxel:
        cloud, _ = voxel_downsample(cloud, voxel)
    xyz = xyz_of(cloud)
    if xyz.shape[0] < 10:
        msg = f"surface_mesh: {xyz.shape[0]} points are too few for a surface"
        if dropped:
            msg += f" ({dropped} points with a NaN or inf coordinate were dropped)"
        raise MeshError(msg)
    try:
        vertices, faces, spacing, trim = run_in_worker(
            _open3d_surface,
            {
                "xyz": xyz,
                "method": method,
                "normal_radius": normal_radius,
                "depth": depth,
                "density_quantile": density_quantile,
                "radii": radii,
                "viewpoint": viewpoint,
            },
            timeout=timeout,
            what=f"surface_mesh: {method} on {xyz.shape[0]} points",
        )
    except WorkerError as err:
        hint = "; raise --timeout, down-sample with --voxel or lower --depth"
        raise MeshError(f"{err}{hint if 'time limit' in str(err) else ''}", field="method") from err
    if faces.size == 0:
        msg = f"surface_mesh: {method} produced no triangles from {xyz.shape[0]} points"
        raise MeshError(msg)
    out = trimesh.Trimesh(
        vertices=vertices,
        faces=faces,
        vertex_colors=height_colours(vertices[:, 2]),
        process=False,
    )
    out.vertex_attributes["height"] = vertices[:, 2].astype(np.float32)
    out.metadata.update({"method": method, "points": int(xyz.shape[0]), "spacing_m": spacing})
    if method == "poisson":
        out.metadata.update(trim)
    if dropped:
        out.metadata["dropped_nonfinite"] = dropped
    return out


def _open3d_surface(
    *,
    xyz: np.ndarray,
    method: str,
    normal_radius: float | None,
    depth: int,
    density_quantile: float,
    radii: tuple[float, ...] | None,
    viewpoint: tuple[float, float, float] | None,
) -> tuple[np.ndarray, np.ndarray, float, dict[str, float]]:
    """The Open3D part of `surface_mesh` (run in its worker): vertices, faces, the median point
    spacing and the Poisson trim record."""
    import open3d as o3d

    from workbench.io.o3d import mesh_arrays, to_pointcloud

    pcd = to_pointcloud(xyz)
    spacing = float(np.median(np.asarray(pcd.compute_nearest_neighbor_distance())))
    spacing = spacing if spacing > 0 else 0.01
    pcd.estimate_normals(
        o3d.geometry.KDTreeSearchParamHybrid(radius=normal_radius or 3 * spacing, max_nn=30)
    )
    if viewpoint is not None:
        pcd.orient_normals_towards_camera_location(np.asarray(viewpoint, np.float64))
    else:
        pcd.orient_normals_to_align_with_direction(np.array([0.0, 0.0, 1.0]))
    if method == "poisson":
        with o3d.utility.VerbosityContextManager(o3d.utility.VerbosityLevel.Error):
            mesh, densities = o3d.geometry.TriangleMesh.create_from_point_cloud_poisson(
                pcd, depth=depth
            )
        mesh, trim = _trim_poisson(mesh, np.asarray(densities), pcd, xyz, depth, density_quantile)
    else:
        trim = {}
        radii = radii or tuple(spacing * k for k in (1.0, 2.0, 4.0))
        mesh = o3d.geometry.TriangleMesh.create_from_point_cloud_ball_pivoting(
            pcd, o3d.utility.DoubleVector(list(radii))
        )
    mesh.remove_degenerate_triangles()
    mesh.remove_unreferenced_vertices()
    vertices, faces = mesh_arrays(mesh)
    return np.asarray(vertices), np.asarray(faces), spacing, trim


def _trim_poisson(
    mesh: Any,
    densities: np.ndarray,
    pcd: Any,
    xyz: np.ndarray,
    depth: int,
    density_quantile: float,
) -> tuple[Any, dict[str, float]]:
    """Cut a Poisson surface back to where the cloud is.

    Poisson closes the surface over every gap: a survey's few far impulse points and its open
    sky become a balloon metres above the walls. Three cuts, each with a reason:
    - density: vertices below the `density_quantile` quantile of Open3D's support density go;
    - distance: vertices farther than two octree cells from every input point go (the surface
      is interpolated at most one or two cells across a gap);
    - bounds: the mesh is cropped to the cloud's robust bounding box (0.5–99.5 percentiles per
      axis when there are over 200 points, else min–max) grown by one octree cell, so a few far
      points do not stretch the box.
    """
    import open3d as o3d

    from workbench.io.o3d import to_pointcloud

    extent = float(np.max(xyz.max(axis=0) - xyz.min(axis=0)))
    cell = 1.1 * extent / 2**depth  # Open3D's default scale 1.1 over 2**depth cells
    vertices = np.asarray(mesh.vertices)
    distance = np.asarray(to_pointcloud(vertices).compute_point_cloud_distance(pcd))
    far = distance > 2 * cell
    mesh.remove_vertices_by_mask((densities < np.quantile(densities, density_quantile)) | far)
    if xyz.shape[0] > 200:
        lo, hi = np.percentile(xyz, [0.5, 99.5], axis=0)
    else:
        lo, hi = xyz.min(axis=0), xyz.max(axis=0)
    box = o3d.geometry.AxisAlignedBoundingBox(lo - cell, hi + cell)
    mesh = mesh.crop(box)
    return mesh, {"density_quantile": float(density_quantile), "max_distance_m": 2 * cell}


def write_mesh(path: str | Path, mesh: Any, *, fmt: str | None = None) -> Path:
    """Write a trimesh mesh as PLY (binary, with vertex attributes and colours), OBJ, STL (all
    three in the mesh's own frame, Z up) or GLB (rotated to glTF's +Y up by `Z_UP_TO_GLTF`;
    vertex attributes as glTF `_NAME` attributes). Atomic."""
    path = Path(path)
    fmt = (fmt or path.suffix.lstrip(".")).lower()
    if fmt not in MESH_FORMATS:
        msg = f"{path}: mesh format must be one of {', '.join(MESH_FORMATS)}, got {fmt!r}"
        raise MeshError(msg, path=path)
    if fmt == "ply":
        data = mesh.export(file_type="ply", encoding="binary", include_attributes=True)
    elif fmt == "glb":
        # glTF readers agree on float attributes; small integer layers (memory) become float32
        mesh = mesh.copy()
        mesh.apply_transform(Z_UP_TO_GLTF)
        for name, values in list(mesh.vertex_attributes.items()):
            mesh.vertex_attributes[name] = np.asarray(values).astype(np.float32)
        data = mesh.export(file_type="glb", include_normals=True)
    else:
        data = mesh.export(file_type=fmt)
    if isinstance(data, str):
        data = data.encode("utf-8")
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)
    return path
