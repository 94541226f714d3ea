"""Where the shipped configs are: `workbench/configs` inside an installed wheel (package data,
mapped from the repository's top-level `configs/`), else the repository's `configs/` beside the
packages (a source checkout). Stdlib only, no project imports.
"""

from __future__ import annotations

from importlib import resources
from pathlib import Path

__all__ = ["CONFIG_DIR", "resolve_shipped"]


def _config_dir() -> Path:
    shipped = resources.files("workbench") / "configs"
    if shipped.is_dir():
        return Path(str(shipped))
    return Path(__file__).resolve().parent.parent / "configs"


#: the shipped configs (`robot/`, `scenes/`, `paths/`, `plans/`, `filters/`, `maps/`, …)
CONFIG_DIR = _config_dir()


def resolve_shipped(target: str | Path) -> Path:
    """`target` as given when it exists (or is absolute); else the shipped file it names
    (``configs/scenes/yard.toml``) when that exists; else as given."""
    path = Path(target)
    if path.exists() or path.is_absolute():
        return path
    shipped = CONFIG_DIR.parent / path
    return shipped if shipped.exists() else path
