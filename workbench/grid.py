"""Moved to `workbench.study.grid` (the experiment grid is a study); this name stays importable."""

from workbench.study.grid import (
    LOCAL_SCHEDULERS,
    CellError,
    CellFailure,
    GridError,
    cell_seed,
    run_grid,
    with_seeds,
)

__all__ = [
    "LOCAL_SCHEDULERS",
    "CellError",
    "CellFailure",
    "GridError",
    "cell_seed",
    "run_grid",
    "with_seeds",
]
