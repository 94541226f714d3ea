"""The importers' error base: a foreign recording that cannot be read names the file and the line."""

from __future__ import annotations

from workbench.errors import WorkbenchError

__all__ = ["CarmenError", "RecordingImportError", "ThreeDTKError"]


class RecordingImportError(WorkbenchError, ValueError):
    """A foreign recording could not be read; the message names the file and the line."""


class ThreeDTKError(RecordingImportError):
    """A 3DTK uos scan (or its .pose) is malformed or is not a nodding 2D-scanner scan."""


class CarmenError(RecordingImportError):
    """A CARMEN log is malformed or its beam layout is unknown."""
