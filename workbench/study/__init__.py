"""Studies: the comparative filter study (`workbench compare`) and the experiment grid that runs
it locally or on a Dask cluster. A study is built on the core and the simulator; nothing in the
core or the drivers imports it."""

from workbench.study.compare import (
    SCORE_KEYS,
    ArtifactLevel,
    CompareConfig,
    FilterSweep,
    load_compare_config,
    run_compare,
)
from workbench.study.grid import CellFailure, GridError, cell_seed, run_grid, with_seeds

__all__ = [
    "SCORE_KEYS",
    "ArtifactLevel",
    "CellFailure",
    "CompareConfig",
    "FilterSweep",
    "GridError",
    "cell_seed",
    "load_compare_config",
    "run_compare",
    "run_grid",
    "with_seeds",
]
