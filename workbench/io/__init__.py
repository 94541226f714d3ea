"""Files in and out: range logs, clouds, maps, meshes. Heavy libraries are imported where used.

One module per format (ply, pcd, las, rasters, nav2, obstacles, meshes, mapfile), the
registry that picks one (`registry`, its table in `formats`), one error base (`errors`), one
numpy ⇄ Open3D adapter (`o3d`); every write goes through the one atomic writer
(`workbench.atomic`). The range log (`.npz`) is the core's `workbench.rangelog`.
"""

from workbench.io.errors import FormatError
from workbench.io.exported import Exported
from workbench.io.ply import PlyError, read_ply, write_ply
from workbench.io.registry import ExportError, export, load

__all__ = [
    "ExportError",
    "Exported",
    "FormatError",
    "PlyError",
    "export",
    "load",
    "read_ply",
    "write_ply",
]
