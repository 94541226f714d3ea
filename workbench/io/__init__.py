"""Files in and out: range logs, clouds, maps, meshes. Heavy libraries are imported where used.

One module per format (ply, pcd, las, rasters, nav2, obstacles, meshes, mapfile, rangelog), the
registry that picks one (`registry`, its table in `formats`), one error base (`errors`), one
numpy ⇄ Open3D adapter (`o3d`); every write goes through the one atomic writer
(`workbench.atomic`).
"""

from workbench.io.errors import FormatError
from workbench.io.formats import Exported, ExportError, export, formats, load
from workbench.io.ply import PlyError, read_ply, write_ply
from workbench.io.rangelog import RangeLogError, load_range_log, save_range_log

__all__ = [
    "ExportError",
    "Exported",
    "FormatError",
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
