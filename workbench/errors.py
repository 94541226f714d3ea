"""The one error base: every failure the workbench can name for its user derives from
`WorkbenchError` (bad input, a refused option, a file that is not what it says).

The command line prints a `WorkbenchError` as one line, ``workbench: error: …``; anything else
that escapes a command is a bug and is shown with its traceback. A core leaf: stdlib only.
"""

from __future__ import annotations

__all__ = ["InputError", "MissingFileError", "WorkbenchError"]


class WorkbenchError(Exception):
    """A failure the user can act on: its message names the file, field, key or value at fault."""


class InputError(WorkbenchError, ValueError):
    """A value, option or file content the workbench refuses, with a message naming it (where a
    module has no error class of its own)."""


class MissingFileError(WorkbenchError, FileNotFoundError):
    """A file or directory the command needs is not there (the message names it)."""
