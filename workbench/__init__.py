"""Point-cloud research workbench for a SICK LMS291 on a pan/tilt turret.

Core modules (scan model, geometry, filters, maps) are pure numpy/scipy; files, devices and
pictures live in `workbench.io`, `drivers`, `workbench.viz` and are imported where used.
"""

from importlib.metadata import PackageNotFoundError, version

from workbench.scan import LABEL_NAMES, Label, ScanBlock, ScanBlockError

try:
    __version__ = version("turret-workbench")
except PackageNotFoundError:  # running from a source tree that is not installed
    __version__ = "0.0.0+unknown"

__all__ = ["LABEL_NAMES", "Label", "ScanBlock", "ScanBlockError", "__version__"]
