"""Files in and out: range logs, clouds, maps, meshes. Heavy libraries are imported where used."""

from workbench.io.formats import Exported, ExportError, export, formats, load
from workbench.io.ply import PlyError, read_ply, write_ply
from workbench.io.rangelog import RangeLogError, load_range_log, save_range_log

__all__ = [
    "ExportError",
    "Exported",
    "PlyError",
    "RangeLogError",
    "export",
    "formats",
    "load",
    "load_range_log",
    "read_ply",
    "save_range_log",
    "write_ply",
]
