"""Moved to `workbench.study.compare` (a study, not core); this name stays importable."""

from workbench.study.compare import (
    SCORE_KEYS,
    ArtifactLevel,
    CompareConfig,
    FilterSweep,
    acquire_cell,
    evaluate_cell,
    grid_cells,
    load_compare_config,
    map_metrics,
    markdown_cells,
    markdown_summary,
    run_compare,
    summarise,
)

__all__ = [
    "SCORE_KEYS",
    "ArtifactLevel",
    "CompareConfig",
    "FilterSweep",
    "acquire_cell",
    "evaluate_cell",
    "grid_cells",
    "load_compare_config",
    "map_metrics",
    "markdown_cells",
    "markdown_summary",
    "run_compare",
    "summarise",
]
