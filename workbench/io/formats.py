"""One exporter (and, where it makes sense, a loader) per file format: the table of formats.

Each entry names a format, its suffixes, the kind of object it stores and the module that
writes (and reads) it; the machinery — `export`, `load`, `format_for`, `convert` — is in
`workbench.io.registry`. Registration order matters: among formats sharing
a suffix, the first that stores the object's kind wins (`.png`: height-png; `.npz`: rangelog).
"""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from workbench.io.exported import Exported, Format


def _cloud_prep(
    cloud: dict[str, np.ndarray], path: Path, voxel: float | None, normals: float | None
) -> tuple[dict[str, np.ndarray], int]:
    """The cloud as written: non-finite points dropped (counted), down-sampled, with normals."""
    from workbench.io.cloud_fields import check_cloud, finite_cloud
    from workbench.io.clouds import estimate_normals, voxel_downsample

    check_cloud(cloud, str(path))
    cloud, dropped = finite_cloud(cloud, where=str(path))
    if voxel:
        cloud, _ = voxel_downsample(cloud, voxel)
    if normals:
        cloud = estimate_normals(cloud, radius=normals)
    return cloud, dropped


def _info_cloud(cloud: dict[str, np.ndarray], dropped: int) -> dict[str, Any]:
    info: dict[str, Any] = {"points": int(np.shape(cloud["x"])[0]), "fields": list(cloud)}
    if dropped:
        info["dropped_nonfinite"] = dropped
    return info


def _w_ply(cloud: dict, path: Path, voxel=None, normals=None) -> Exported:
    from workbench.io.ply import write_ply

    cloud, dropped = _cloud_prep(cloud, path, voxel, normals)
    write_ply(path, cloud, comments=("turret-workbench cloud, world frame, metres",))
    return Exported("ply", [path], _info_cloud(cloud, dropped))


def _w_pcd(
    cloud: dict, path: Path, voxel=None, normals=None, data="binary", organized=False
) -> Exported:
    from workbench.io.pcd import write_pcd

    cloud, dropped = _cloud_prep(cloud, path, voxel, normals)
    write_pcd(path, cloud, data=data, organized=bool(organized))
    return Exported(
        "pcd",
        [path],
        {**_info_cloud(cloud, dropped), "data": data, "organized": bool(organized)},
    )


def _w_las(
    cloud: dict, path: Path, voxel=None, normals=None, scale=1e-4, georef=None, time_origin=None
) -> Exported:
    from workbench.io.las import write_las

    cloud, dropped = _cloud_prep(cloud, path, voxel, normals)
    write_las(path, cloud, scale=scale, georef=georef, time_origin=time_origin)
    return Exported(
        "las", [path], {**_info_cloud(cloud, dropped), "scale_m": scale, "version": "1.4"}
    )


def _w_rangelog(block: Any, path: Path) -> Exported:
    from workbench.rangelog import save_range_log

    save_range_log(path, block)
    return Exported("rangelog", [path], {"scans": block.n_scans, "beams": block.n_beams})


def _w_map(layers: Any, path: Path) -> Exported:
    from workbench.io.mapfile import save_map

    save_map(path, layers)
    return Exported("map", [path], {"layers": list(layers.layers), "shape": list(layers.shape)})


def _w_geotiff(layers: Any, path: Path, layer_names=None, nodata=None) -> Exported:
    from workbench.io.rasters import NODATA, write_geotiff

    names = tuple(layer_names or ("height",))
    write_geotiff(path, layers, layer_names=names, nodata=NODATA if nodata is None else nodata)
    return Exported(
        "geotiff", [path], {"bands": list(names), "nodata": NODATA if nodata is None else nodata}
    )


def _w_asc(layers: Any, path: Path, layer="height", nodata=None) -> Exported:
    from workbench.io.rasters import NODATA, write_ascii_grid

    write_ascii_grid(path, layers, layer=layer, nodata=NODATA if nodata is None else nodata)
    info = {"layer": layer, "nodata": NODATA if nodata is None else nodata}
    return Exported("asc", [path, path.with_suffix(".prj")], info)  # the CRS beside it


def _w_png16(layers: Any, path: Path, layer="height", scale=None) -> Exported:
    from workbench.io.rasters import write_png16

    _, info = write_png16(path, layers, layer=layer, scale=scale)
    return Exported("png16", [path], info)


def _l_png16(path: Path) -> Any:
    from workbench.io.rasters import RasterError, read_png16
    from workbench.maps.layers import MapLayers

    layer, info = read_png16(path)
    if "cell_m" not in info:
        msg = f"{path}: the PNG has no georeference (workbench:cell_m)"
        raise RasterError(msg)
    return MapLayers(
        origin=np.array([info["origin_x_m"], info["origin_y_m"]]),
        cell=info["cell_m"],
        quantum=0.02,
        layers={"height": layer},
    )


def _w_height_png(layers: Any, path: Path, layer=None) -> Exported:
    from workbench.viz.plots import plot_height_map

    plot_height_map(layers, path, layer=layer)
    return Exported("height-png", [path], {"layer": layer or "height"})


def _w_obstacles_png(layers: Any, path: Path) -> Exported:
    from workbench.viz.plots import plot_obstacle_map

    plot_obstacle_map(layers, path)
    return Exported("obstacles-png", [path], {"obstacles": len(layers.obstacles)})


def _nav2_writer(mode: str) -> Callable[..., Exported]:
    def write(
        layers: Any,
        path: Path,
        occupied_thresh=None,
        free_thresh=None,
        memory_cap=9,
        layer=None,
    ) -> Exported:
        from workbench.io.nav2 import write_nav2

        paths, info = write_nav2(
            path,
            layers,
            mode=mode,
            occupied_thresh=occupied_thresh,
            free_thresh=free_thresh,
            memory_cap=memory_cap,
            layer=layer,
        )
        return Exported("nav2" if mode == "trinary" else f"nav2-{mode}", paths, info)

    return write


def _w_obstacles_json(layers: Any, path: Path) -> Exported:
    from workbench.io.obstacles import obstacle_records, write_obstacles_json

    write_obstacles_json(path, layers)
    return Exported("obstacles-json", [path], {"obstacles": len(obstacle_records(layers))})


def _w_gpkg(layers: Any, path: Path) -> Exported:
    from workbench.io.gpkg import write_obstacles_gpkg
    from workbench.io.obstacles import obstacle_records

    write_obstacles_gpkg(path, layers)
    return Exported("gpkg", [path], {"obstacles": len(obstacle_records(layers))})


def _w_geojson(layers: Any, path: Path) -> Exported:
    from workbench.io.obstacles import obstacle_records, write_obstacles_geojson

    write_obstacles_geojson(path, layers)
    return Exported("geojson", [path], {"obstacles": len(obstacle_records(layers))})


def _mesh_writer(name: str, ext: str) -> Callable[..., Exported]:
    def write(mesh: Any, path: Path) -> Exported:
        from workbench.io.meshes import write_mesh

        write_mesh(path, mesh, fmt=ext)
        return Exported(
            name,
            [path],
            {"vertices": len(mesh.vertices), "faces": len(mesh.faces), **dict(mesh.metadata)},
        )

    return write


def _l_mesh(path: Path) -> Any:
    import trimesh

    loaded = trimesh.load(str(path), process=False)
    if isinstance(loaded, trimesh.Scene):
        loaded = loaded.to_geometry()
    if path.suffix.lower() in (".glb", ".gltf"):
        from workbench.io.meshes import Z_UP_TO_GLTF

        loaded.apply_transform(Z_UP_TO_GLTF.T)  # glTF's +Y up back to the map frame's Z up
    return loaded


def _l_ply(path: Path) -> Any:
    from workbench.io.ply import read_ply

    return read_ply(path)


def _l_pcd(path: Path) -> Any:
    from workbench.io.pcd import read_pcd

    return read_pcd(path)


def _l_las(path: Path) -> Any:
    from workbench.io.las import read_las

    return read_las(path)


def _l_raster(path: Path) -> Any:
    from workbench.io.rasters import read_raster

    return read_raster(path)


def _l_rangelog(path: Path) -> Any:
    from workbench.rangelog import load_range_log

    return load_range_log(path)


def _l_map(path: Path) -> Any:
    from workbench.io.mapfile import load_map

    return load_map(path)


#: every format, in the order a suffix shared by several is resolved
TABLE: list[Format] = []
_CLOUD_OPTS = ("voxel", "normals")


def _fmt(name, suffixes, kind, description, writer, loader=None, options=()) -> None:
    TABLE.append(Format(name, suffixes, kind, description, writer, loader, tuple(options)))


_fmt(
    "ply",
    (".ply",),
    "cloud",
    "binary PLY, x y z + every per-point field",
    _w_ply,
    _l_ply,
    _CLOUD_OPTS,
)
_fmt(
    "pcd",
    (".pcd",),
    "cloud",
    "PCL PCD v0.7 (binary or ascii), x y z float32, label uint32, every field",
    _w_pcd,
    _l_pcd,
    (*_CLOUD_OPTS, "data", "organized"),
)
_fmt(
    "las",
    (".las", ".laz"),
    "cloud",
    "LAS 1.4 point format 6/7 (.laz: LAZ), fields as extra bytes with units",
    _w_las,
    _l_las,
    (*_CLOUD_OPTS, "scale", "georef", "time_origin"),
)
_fmt(
    "rangelog",
    (".npz",),
    "block",
    "range log interchange (.npz, DESIGN §3)",
    _w_rangelog,
    _l_rangelog,
)
_fmt("map", (".npz",), "map", "map layers, georeference, obstacles (.npz)", _w_map, _l_map)
_fmt(
    "geotiff",
    (".tif", ".tiff"),
    "map",
    "float32 GeoTIFF DEM, nodata for unknown",
    _w_geotiff,
    _l_raster,
    ("layer_names", "nodata"),
)
_fmt(
    "asc",
    (".asc",),
    "map",
    "ESRI ASCII grid of one layer, nodata for unknown",
    _w_asc,
    _l_raster,
    ("layer", "nodata"),
)
_fmt(
    "height-png",
    (".png",),
    "map",
    "colour height map with legend (north up)",
    _w_height_png,
    None,
    ("layer",),
)
_fmt(
    "png16",
    (".png",),
    "map",
    "16-bit PNG height; scale/offset in the manifest and PNG text",
    _w_png16,
    _l_png16,
    ("layer", "scale"),
)
_fmt("obstacles-png", (".png",), "map", "colour obstacle-memory map with legend", _w_obstacles_png)
_fmt(
    "nav2",
    (".yaml", ".yml"),
    "map",
    "Nav2 map_server YAML + trinary PGM",
    _nav2_writer("trinary"),
    None,
    ("occupied_thresh", "free_thresh", "layer"),
)
_fmt(
    "nav2-raw",
    (".yaml", ".yml"),
    "map",
    "Nav2 map_server YAML + raw PGM of the memory count",
    _nav2_writer("raw"),
    None,
    ("memory_cap", "layer"),
)
_fmt(
    "nav2-scale",
    (".yaml", ".yml"),
    "map",
    "Nav2 map_server YAML + scale PNG (alpha = unknown)",
    _nav2_writer("scale"),
    None,
    ("memory_cap", "layer"),
)
_fmt("obstacles-json", (".json",), "map", "segmented obstacle list (JSON)", _w_obstacles_json)
_fmt(
    "geojson",
    (".geojson",),
    "map",
    "obstacle footprints (GeoJSON RFC 7946: WGS 84 when georeferenced, else map metres)",
    _w_geojson,
)
_fmt(
    "gpkg",
    (".gpkg",),
    "map",
    "obstacle footprints as a GeoPackage (the map's CRS)",
    lambda layers, path: _w_gpkg(layers, path),
)
_fmt(
    "mesh-ply",
    (".ply",),
    "mesh",
    "mesh as binary PLY with vertex attributes",
    _mesh_writer("mesh-ply", "ply"),
    _l_mesh,
)
_fmt("obj", (".obj",), "mesh", "mesh as Wavefront OBJ", _mesh_writer("obj", "obj"), _l_mesh)
_fmt("stl", (".stl",), "mesh", "mesh as binary STL", _mesh_writer("stl", "stl"), _l_mesh)
_fmt(
    "glb",
    (".glb",),
    "mesh",
    "mesh as binary glTF (vertex attributes as _NAME)",
    _mesh_writer("glb", "glb"),
    _l_mesh,
)
