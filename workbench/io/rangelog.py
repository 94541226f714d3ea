"""The range log moved to the core (`workbench.rangelog`: the `.npz` interchange imports no io);
this module keeps the old import path."""

from workbench.rangelog import (
    FORMAT,
    OPTIONAL,
    REQUIRED,
    RangeLogError,
    load_range_log,
    save_range_log,
)

__all__ = ["FORMAT", "OPTIONAL", "REQUIRED", "RangeLogError", "load_range_log", "save_range_log"]
