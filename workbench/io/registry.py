"""The format registry: `export`, `load`, and how a format is chosen and an object converted.

`export(obj, path, fmt=None, **options)` picks the format from `fmt` or the suffix and the kind
of `obj` — a cloud (dict of per-point fields), a `ScanBlock` (range log), a `MapLayers` or a
trimesh mesh — converting between kinds where the conversion is well defined (a range log
becomes a cloud through eq. 1–6; a map becomes a terrain mesh; a cloud a surface mesh). The
formats themselves are registered by `workbench.io.formats` (the table), each written by its
own module (ply, pcd, las, rasters, nav2, obstacles, meshes, mapfile, rangelog).
"""

from __future__ import annotations

import zipfile
from pathlib import Path
from typing import Any

import numpy as np

from workbench.io.errors import FormatError
from workbench.io.exported import Exported, Format

__all__ = [
    "ExportError",
    "Exported",
    "Format",
    "convert",
    "export",
    "format_for",
    "formats",
    "kind_of",
    "load",
    "register_format",
]

KINDS = ("cloud", "block", "map", "mesh")


class ExportError(FormatError):
    """No format fits, a conversion is impossible, or an option is unknown; says what would work."""


_REGISTRY: dict[str, Format] = {}
_TABLE_READ = False


def _registry() -> dict[str, Format]:
    """The formats by name: the table of `workbench.io.formats`, read on first use, then any
    format added with `register_format`."""
    global _TABLE_READ
    if not _TABLE_READ:
        from workbench.io.formats import TABLE

        _TABLE_READ = True
        for fmt in TABLE:
            register_format(fmt)
    return _REGISTRY


def register_format(fmt: Format) -> Format:
    if fmt.kind not in KINDS:
        msg = f"format {fmt.name!r}: kind must be one of {KINDS}, got {fmt.kind!r}"
        raise ExportError(msg)
    _REGISTRY[fmt.name] = fmt
    return fmt


def formats() -> dict[str, Format]:
    """Every registered format by name, in registration order."""
    return dict(_registry())


def kind_of(obj: Any) -> str:
    """'cloud', 'block', 'map' or 'mesh'."""
    from workbench.maps.layers import MapLayers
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
        if fmt not in _registry():
            msg = f"unknown format {fmt!r}; known: {', '.join(_registry())}"
            raise ExportError(msg)
        return _REGISTRY[fmt]
    suffix = Path(path).suffix.lower()
    candidates = [f for f in _registry().values() if suffix in f.suffixes]
    if not candidates:
        known = sorted({s for f in _registry().values() for s in f.suffixes})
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
            " (build a map with `workbench map --input FILE --out RUN` first: a range log,"
            " recording or point cloud)"
            if kind == "map"
            else ""
        )
        msg = f"cannot make a {kind} from a {have}{hint}"
        raise ExportError(msg)
    if have == "block" and kind in ("cloud", "mesh"):
        from workbench.cloud import block_to_cloud
        from workbench.mount import resolve_mount

        mount = resolve_mount(
            obj.meta,
            options.get("mount"),
            source=str(obj.meta.get("source", "range log")),
            default=options.get("default_mount"),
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
        for k in ("method", "voxel", "depth", "density_quantile", "radii", "viewpoint", "timeout")
        if options.get(k) is not None
    }
    return surface_mesh(obj, **mesh_opts)


_CONVERT_OPTIONS = {
    "mount",
    "default_mount",
    "source",
    "layer",
    "method",
    "voxel",
    "depth",
    "density_quantile",
    "radii",
    "viewpoint",
    "timeout",
}


def export(obj: Any, path: str | Path, fmt: str | None = None, **options: Any) -> Exported:
    """Write `obj` to `path` in format `fmt` (default: from the suffix and the kind of `obj`).

    Options are the format's own (see `formats()[name].options`) plus the conversion's
    (mount, layer, method, voxel, …). A `method` ('poisson', 'ball-pivoting') always makes a
    surface mesh: `.ply` then means the mesh PLY, and a format that stores no mesh is an error.
    Returns what was written.

    Examples
    --------
    >>> export(cloud, "scan.pcd")                       # doctest: +SKIP
    >>> export(layers, "map.yaml", fmt="nav2-raw")      # doctest: +SKIP
    """
    path = Path(path)
    have = kind_of(obj)
    method = options.get("method")
    f = _mesh_format(path, fmt, method) if method is not None else format_for(path, have, fmt)
    if method is not None and have == "map":
        msg = f"{path}: method={method!r} builds a surface mesh from a cloud, and the input is a map (drop the method for the terrain mesh)"
        raise ExportError(msg, path=path, field="method")
    unknown = set(options) - set(f.options) - _CONVERT_OPTIONS
    if unknown:
        msg = f"format {f.name!r} takes no option {', '.join(sorted(unknown))}; it takes {', '.join(f.options) or 'none'}"
        raise ExportError(msg)
    target = convert(obj, f.kind, **options)
    own = {k: v for k, v in options.items() if k in f.options and v is not None}
    return f.writer(target, path, **own)


def _mesh_format(path: Path, fmt: str | None, method: str) -> Format:
    """The mesh format for `path` (or `fmt`) when a surface-mesh `method` is asked for."""
    mesh_formats = [f for f in _registry().values() if f.kind == "mesh"]
    known = ", ".join(f"{f.name} ({' '.join(f.suffixes)})" for f in mesh_formats)
    if fmt is not None:
        f = format_for(path, None, fmt)
        if f.kind != "mesh":
            msg = f"{path}: method={method!r} makes a surface mesh, and format {f.name!r} stores a {f.kind}; mesh formats: {known}"
            raise ExportError(msg, path=path, field="method")
        return f
    suffix = path.suffix.lower()
    for f in mesh_formats:
        if suffix in f.suffixes:
            return f
    msg = f"{path}: method={method!r} makes a surface mesh, and {suffix or '(no suffix)'} is no mesh format; mesh formats: {known}"
    raise ExportError(msg, path=path, field="method")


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
    obj = f.loader(path)
    if f.kind == "cloud" and isinstance(obj, dict):
        from workbench.io.cloud_readers import standard_fields

        obj = standard_fields(obj)  # PDAL's PCD: X Y Z, 16-bit Red Green Blue
        missing = [k for k in ("x", "y", "z") if k not in obj]
        if missing:
            msg = f"{path}: a cloud needs fields x, y, z; missing {', '.join(missing)}"
            raise ExportError(msg, path=path, field=missing[0])
    return obj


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
    except (OSError, ValueError, EOFError, zipfile.BadZipFile) as err:
        msg = f"{path}: not an .npz file: {err}"
        raise ExportError(msg, path=path) from err
    if "layer_height" in keys:
        from workbench.io.mapfile import load_map

        return load_map(path)
    if "ranges" in keys:
        from workbench.rangelog import load_range_log

        return load_range_log(path)
    msg = f"{path}: neither a range log (key 'ranges') nor a map (key 'layer_height'); keys: {sorted(keys)}"
    raise ExportError(msg)
