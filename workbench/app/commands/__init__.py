"""The subcommands of `workbench`: one module each, with `register(subparsers)` and the function
it runs. `CommandError` is their refusal of an option or an input (printed as one line)."""

from __future__ import annotations

from workbench.errors import WorkbenchError

__all__ = ["CommandError"]


class CommandError(WorkbenchError):
    """A user-facing failure of a command: printed as `workbench: error: ...`, exit status 2."""
