"""The shipped quick study: a valid config of a small grid (docs/study.md: `workbench compare` in under
a minute with configs/experiments/compare-quick.toml)."""

from __future__ import annotations

from workbench.resources import CONFIG_DIR
from workbench.study.compare import grid_cells, load_compare_config

QUICK = CONFIG_DIR / "experiments" / "compare-quick.toml"


def test_the_quick_study_is_a_small_grid_of_the_full_studys_kind() -> None:
    quick = load_compare_config(QUICK)
    full = load_compare_config(CONFIG_DIR / "experiments" / "compare.toml")
    drives, cells = grid_cells(quick)
    assert (len(drives), len(cells)) == (2, 14)
    full_drives, full_cells = grid_cells(full)
    # a third of the simulated data and an eighteenth of the cells of the full study
    assert sum(d["seconds"] for d in drives) * 3 <= sum(d["seconds"] for d in full_drives)
    assert len(cells) * 18 <= len(full_cells)
    assert {c["method"] for c in cells} <= {c["method"] for c in full_cells}
    assert {"none", "daf"} <= {c["method"] for c in cells}
