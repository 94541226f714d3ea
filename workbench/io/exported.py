"""The records of the format table: a `Format` (name, suffixes, kind, writer, loader) and what an
export wrote (`Exported`). Shared by the table (`workbench.io.formats`) and the machinery that
picks from it (`workbench.io.registry`)."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["Exported", "Format"]


@dataclass(frozen=True)
class Exported:
    """What an export wrote: the format, the files (main file first) and facts for the manifest."""

    format: str
    paths: list[Path]
    info: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class Format:
    """A file format: its name, suffixes, the kind of object it stores, writer and loader.

    writer(obj_of_kind, path, **options) -> Exported; loader(path) -> object (or None).
    """

    name: str
    suffixes: tuple[str, ...]
    kind: str
    description: str
    writer: Callable[..., Exported]
    loader: Callable[[Path], Any] | None = None
    options: tuple[str, ...] = ()
