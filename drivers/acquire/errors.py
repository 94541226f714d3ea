"""The acquisition error: a run that cannot go as asked."""

from __future__ import annotations

from workbench.errors import WorkbenchError

__all__ = ["AcquisitionError"]


class AcquisitionError(WorkbenchError, RuntimeError):
    """An acquisition cannot run as asked (a missing driver, a bad mode, a device failure)."""
