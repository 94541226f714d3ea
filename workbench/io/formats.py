"""One exporter (and, where it makes sense, a loader) per file format, behind a suffix registry.

`export(obj, path, fmt=None, **options)` picks the format from `fmt` or the suffix and the kind
of `obj` — a cloud (dict of per-point fields), a `ScanBlock` (range log), a `MapLayers` or a
trimesh mesh — converting between kinds where the conversion is well defined (a range log
becomes a cloud through eq. 1–6; a map becomes a terrain mesh; a cloud a surface mesh).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

__all__ = [
    "ExportError",
    "Exported",
    "Format",
    "export",
    "format_for",
    "formats",
    "kind_of",
    "load",
    "register_format",
]

KINDS = ("cloud", "block", "map", "mesh")


class ExportError(ValueError):
    """No format fits, a conversion is impossible, or an option is unknown; says what would work."""


@dataclass(frozen=True)
class Exported:
    """What an export wrote: the format, the files (main file first) and facts for the manifest."""

    format: str
    paths: list[Path]
    info: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Format:
    """A file format: its name, suffixes, the kind of object it stores, writer and loader.

    writer(obj_of_kind, path, **options) -> Exported; loader(path) -> object (or None).
    """

    name: str
    suffixes: tuple[str, ...]
    kind: str
    description: str
    writer: Callable[..., Exported]
    loader: Callable[[Path], Any] | None = None
    options: tuple[str, ...] = ()


_REGISTRY: dict[str, Format] = {}


def register_format(fmt: Format) -> Format:
    if fmt.kind not in KINDS:
        msg = f"format {fmt.name!r}: kind must be one of {KINDS}, got {fmt.kind!r}"
        raise ExportError(msg)
    _REGISTRY[fmt.name] = fmt
    return fmt


def formats() -> dict[str, Format]:
    """Every registered format by name, in registration order."""
    return dict(_REGISTRY)


def kind_of(obj: Any) -> str:
    """'cloud', 'block', 'map' or 'mesh'."""
    from workbench.maplayers import MapLayers
    from workbench.scan import ScanBlock

    if isinstance(obj, ScanBlock):
        return "block"
    if isinstance(obj, MapLayers):
        return "map"
    if isinstance(obj, dict) and all(k in obj for k in ("x", "y", "z")):
        return "cloud"
    if hasattr(obj, "vertices") and hasattr(obj, "faces"):
        return "mesh"
    msg = f"cannot export a {type(obj).__name__}: expected a cloud dict (x, y, z, ...), ScanBlock, MapLayers or trimesh mesh"
    raise ExportError(msg)


#: which kinds can become which, and how (see `convert`)
_CONVERSIONS = {
    ("block", "cloud"),
    ("cloud", "block"),
    ("map", "mesh"),
    ("cloud", "mesh"),
    ("block", "mesh"),
}


def format_for(path: str | Path, obj_kind: str | None = None, fmt: str | None = None) -> Format:
    """The format named `fmt`, else the one for `path`'s suffix that stores `obj_kind` (or that
    `obj_kind` converts to)."""
    if fmt is not None:
        if fmt not in _REGISTRY:
            msg = f"unknown format {fmt!r}; known: {', '.join(_REGISTRY)}"
            raise ExportError(msg)
        return _REGISTRY[fmt]
    suffix = Path(path).suffix.lower()
    candidates = [f for f in _REGISTRY.values() if suffix in f.suffixes]
    if not candidates:
        known = sorted({s for f in _REGISTRY.values() for s in f.suffixes})
        msg = f"{path}: no format for suffix {suffix or '(none)'!r}; known suffixes: {' '.join(known)} (or pass a format name)"
        raise ExportError(msg)
    if obj_kind is None:
        return candidates[0]
    for f in candidates:
        if f.kind == obj_kind:
            return f
    for f in candidates:
        if (obj_kind, f.kind) in _CONVERSIONS:
            return f
    msg = (
        f"{path}: a {obj_kind} cannot be written as {suffix}: "
        f"{', '.join(f'{f.name} stores a {f.kind}' for f in candidates)}"
    )
    raise ExportError(msg)


def convert(obj: Any, kind: str, **options: Any) -> Any:
    """Turn `obj` into `kind`: block → cloud (eq. 1–6 with `mount`, default the robot config),
    cloud → block, map → terrain mesh, cloud/block → surface mesh (`method`)."""
    have = kind_of(obj)
    if have == kind:
        return obj
    if (have, kind) not in _CONVERSIONS:
        hint = (
            " (build a map with `workbench map --input FILE --out RUN` first: a range log, recording or point cloud)"
            if kind == "map"
            else ""
        )
        msg = f"cannot make a {kind} from a {have}{hint}"
        raise ExportError(msg)
    if have == "block" and kind in ("cloud", "mesh"):
        from workbench.cloud import block_to_cloud
        from workbench.rig import resolve_mount

        mount = resolve_mount(
            obj.meta, options.get("mount"), source=str(obj.meta.get("source", "range log"))
        )
        cloud = block_to_cloud(obj, mount)
        return cloud if kind == "cloud" else convert(cloud, "mesh", **options)
    if have == "cloud" and kind == "block":
        from workbench.cloud import cloud_to_block

        return cloud_to_block(obj, source=str(options.get("source", "cloud")))
    if have == "map":
        from workbench.io.meshes import terrain_mesh

        return terrain_mesh(obj, layer=options.get("layer"))
    from workbench.io.meshes import surface_mesh

    mesh_opts = {
        k: options[k]
        for k in ("method", "voxel", "depth", "density_quantile", "radii", "viewpoint")
        if options.get(k) is not None
    }
    return surface_mesh(obj, **mesh_opts)


_CONVERT_OPTIONS = {
    "mount",
    "source",
    "layer",
    "method",
    "voxel",
    "depth",
    "density_quantile",
    "radii",
    "viewpoint",
}


def export(obj: Any, path: str | Path, fmt: str | None = None, **options: Any) -> Exported:
    """Write `obj` to `path` in format `fmt` (default: from the suffix and the kind of `obj`).

    Options are the format's own (see `formats()[name].options`) plus the conversion's
    (mount, layer, method, voxel, …). Returns what was written.

    Examples
    --------
    >>> export(cloud, "scan.pcd")                       # doctest: +SKIP
    >>> export(layers, "map.yaml", fmt="nav2-raw")      # doctest: +SKIP
    """
    path = Path(path)
    f = format_for(path, kind_of(obj), fmt)
    unknown = set(options) - set(f.options) - _CONVERT_OPTIONS
    if unknown:
        msg = f"format {f.name!r} takes no option {', '.join(sorted(unknown))}; it takes {', '.join(f.options) or 'none'}"
        raise ExportError(msg)
    target = convert(obj, f.kind, **options)
    own = {k: v for k, v in options.items() if k in f.options and v is not None}
    return f.writer(target, path, **own)


def load(path: str | Path, fmt: str | None = None) -> Any:
    """Read a file back into the workbench's objects (cloud dict, ScanBlock, MapLayers, mesh)."""
    path = Path(path)
    if fmt is None and path.suffix.lower() == ".npz":
        return _load_npz(path)
    if fmt is None and path.suffix.lower() == ".ply" and _ply_has_faces(path):
        fmt = "mesh-ply"
    f = format_for(path, None, fmt)
    if f.loader is None:
        msg = f"{path}: format {f.name!r} is export-only"
        raise ExportError(msg)
    return f.loader(path)


def _ply_has_faces(path: Path) -> bool:
    """A PLY with a non-empty face element is a mesh, else a cloud."""
    try:
        with path.open("rb") as fh:
            head = fh.read(4096)
    except OSError:
        return False
    for line in head.split(b"end_header")[0].splitlines():
        parts = line.split()
        if len(parts) == 3 and parts[0] == b"element" and parts[1] == b"face":
            return parts[2] != b"0"
    return False


def _load_npz(path: Path) -> Any:
    """A `.npz` is a range log or a map: the keys tell which."""
    try:
        with np.load(path, allow_pickle=False) as npz:
            keys = set(npz.files)
    except (OSError, ValueError) as err:
        msg = f"{path}: not an .npz file: {err}"
        raise ExportError(msg) from err
    if "layer_height" in keys:
        from workbench.io.mapfile import load_map

        return load_map(path)
    if "ranges" in keys:
        from workbench.io.rangelog import load_range_log

        return load_range_log(path)
    msg = f"{path}: neither a range log (key 'ranges') nor a map (key 'layer_height'); keys: {sorted(keys)}"
    raise ExportError(msg)


# --------------------------------------------------------------------------- the formats


def _cloud_prep(cloud: dict[str, np.ndarray], voxel: float | None, normals: float | None) -> dict:
    from workbench.io.clouds import estimate_normals, voxel_downsample

    if voxel:
        cloud, _ = voxel_downsample(cloud, voxel)
    if normals:
        cloud = estimate_normals(cloud, radius=normals)
    return cloud


def _info_cloud(cloud: dict[str, np.ndarray]) -> dict[str, Any]:
    return {"points": int(np.shape(cloud["x"])[0]), "fields": list(cloud)}


def _w_ply(cloud: dict, path: Path, voxel=None, normals=None) -> Exported:
    from workbench.io.ply import write_ply

    cloud = _cloud_prep(cloud, voxel, normals)
    write_ply(path, cloud, comments=("turret-workbench cloud, world frame, metres",))
    return Exported("ply", [path], _info_cloud(cloud))


def _w_pcd(
    cloud: dict, path: Path, voxel=None, normals=None, data="binary", organized=False
) -> Exported:
    from workbench.io.clouds import write_pcd

    cloud = _cloud_prep(cloud, voxel, normals)
    write_pcd(path, cloud, data=data, organized=bool(organized))
    return Exported(
        "pcd", [path], {**_info_cloud(cloud), "data": data, "organized": bool(organized)}
    )


def _w_las(cloud: dict, path: Path, voxel=None, normals=None, scale=1e-4) -> Exported:
    from workbench.io.clouds import write_las

    cloud = _cloud_prep(cloud, voxel, normals)
    write_las(path, cloud, scale=scale)
    return Exported("las", [path], {**_info_cloud(cloud), "scale_m": scale, "version": "1.4"})


def _w_rangelog(block: Any, path: Path) -> Exported:
    from workbench.io.rangelog import save_range_log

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
    return Exported("asc", [path], {"layer": layer, "nodata": NODATA if nodata is None else nodata})


def _w_png16(layers: Any, path: Path, layer="height", scale=None) -> Exported:
    from workbench.io.rasters import write_png16

    _, info = write_png16(path, layers, layer=layer, scale=scale)
    return Exported("png16", [path], info)


def _l_png16(path: Path) -> Any:
    from workbench.io.rasters import RasterError, read_png16
    from workbench.maplayers import MapLayers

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
        layers: Any, path: Path, occupied_thresh=None, free_thresh=None, memory_cap=9
    ) -> Exported:
        from workbench.io.nav2 import write_nav2

        paths, info = write_nav2(
            path,
            layers,
            mode=mode,
            occupied_thresh=occupied_thresh,
            free_thresh=free_thresh,
            memory_cap=memory_cap,
        )
        return Exported("nav2" if mode == "trinary" else f"nav2-{mode}", paths, info)

    return write


def _w_obstacles_json(layers: Any, path: Path) -> Exported:
    from workbench.io.obstacles import obstacle_records, write_obstacles_json

    write_obstacles_json(path, layers)
    return Exported("obstacles-json", [path], {"obstacles": len(obstacle_records(layers))})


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
    return loaded


def _l_ply(path: Path) -> Any:
    from workbench.io.ply import read_ply

    return read_ply(path)


def _l_pcd(path: Path) -> Any:
    from workbench.io.clouds import read_pcd

    return read_pcd(path)


def _l_las(path: Path) -> Any:
    from workbench.io.clouds import read_las

    return read_las(path)


def _l_raster(path: Path) -> Any:
    from workbench.io.rasters import read_raster

    return read_raster(path)


def _l_rangelog(path: Path) -> Any:
    from workbench.io.rangelog import load_range_log

    return load_range_log(path)


def _l_map(path: Path) -> Any:
    from workbench.io.mapfile import load_map

    return load_map(path)


_CLOUD_OPTS = ("voxel", "normals")


def _fmt(name, suffixes, kind, description, writer, loader=None, options=()) -> None:
    register_format(Format(name, suffixes, kind, description, writer, loader, tuple(options)))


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
    (".las",),
    "cloud",
    "LAS 1.4 point format 6, fields as extra bytes",
    _w_las,
    _l_las,
    (*_CLOUD_OPTS, "scale"),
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
    ("occupied_thresh", "free_thresh"),
)
_fmt(
    "nav2-raw",
    (".yaml", ".yml"),
    "map",
    "Nav2 map_server YAML + raw PGM of the memory count",
    _nav2_writer("raw"),
    None,
    ("memory_cap",),
)
_fmt(
    "nav2-scale",
    (".yaml", ".yml"),
    "map",
    "Nav2 map_server YAML + scale PNG (alpha = unknown)",
    _nav2_writer("scale"),
    None,
    ("memory_cap",),
)
_fmt("obstacles-json", (".json",), "map", "segmented obstacle list (JSON)", _w_obstacles_json)
_fmt(
    "geojson",
    (".geojson",),
    "map",
    "obstacle footprints (GeoJSON polygons, map metres)",
    _w_geojson,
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
