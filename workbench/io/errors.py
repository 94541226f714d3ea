"""The one error base of `workbench.io`: every file that cannot be read or written says which.

Each format module raises its own subclass of `FormatError` (`PlyError`, `CloudFileError`,
`MeshError`, `MapFileError`, `RasterError`, `Nav2Error`, `ExportError`), so a caller can catch
one class for every bad file, or the one format it cares about. They are `ValueError`s, as
before. The message names the file and the field or byte offset; the same facts are attributes.
"""

from __future__ import annotations

from pathlib import Path

from workbench.errors import WorkbenchError

__all__ = ["FormatError"]


class FormatError(WorkbenchError, ValueError):
    """A file is malformed, or an object cannot be written in a format.

    Attributes
    ----------
    path : the file concerned (None when no file is involved yet).
    field : the header key, field, layer or option at fault (None when not one).
    offset : byte offset in the file where the fault was found (None when not known).
    """

    def __init__(
        self,
        message: str,
        *,
        path: str | Path | None = None,
        field: str | None = None,
        offset: int | None = None,
    ) -> None:
        super().__init__(message)
        self.path = Path(path) if path is not None else None
        self.field = field
        self.offset = offset
