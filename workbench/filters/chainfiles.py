"""Filter files read at the composition root: chain TOMLs and the σ(ρ) tables they name.

The filters themselves (`workbench.filters`) take plain values — a σ in metres or a
`SigmaTable` — and never open a file; the commands, the pipeline's callers and the experiments
read the files here and hand the filters the values. A ``sigma = "FILE"`` in a chain or a
``--param sigma=FILE`` becomes the ``{edges, sigma}`` table of that file (plain data, so chains
stay JSON-ready), looked up relative to the chain file, then as given, then under ``configs/``.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from workbench.filters import DEFAULT_MOTION_CHAIN, _member
from workbench.filters.sigma import SigmaTable
from workbench.resources import CONFIG_DIR
from workbench.schema import ConfigError, load_config, read_toml

__all__ = [
    "chosen_chain",
    "default_motion_chain",
    "load_chain",
    "load_sigma_table",
    "resolve_sigma_file",
]


@dataclass(frozen=True)
class _SigmaFile:
    sigma: SigmaTable
    calibration: dict = field(default_factory=dict)


def _find(path: str | Path, base: Path | None) -> Path:
    path = Path(path)
    if path.is_absolute():
        return path
    for candidate in (base / path if base is not None else None, path, CONFIG_DIR / path):
        if candidate is not None and candidate.exists():
            return candidate
    return path


def load_sigma_table(path: str | Path, *, base: str | Path | None = None) -> SigmaTable:
    """Read the σ(ρ) TOML written by `workbench calibrate` (table ``[sigma]`` with ``edges`` and
    ``sigma``; an optional ``[calibration]`` table records how it was made).

    A relative path is looked up under `base` (a chain file's folder), as given, and under the
    shipped ``configs/``; errors are `ConfigError`s naming the file and the key.
    """
    return load_config(_find(path, Path(base) if base is not None else None), _SigmaFile).sigma


def resolve_sigma_file(
    entry: Mapping[str, Any],
    *,
    base: str | Path | None = None,
    source: str = "<params>",
    prefix: str = "",
) -> dict[str, Any]:
    """`entry` (a filter's parameters, possibly with ``method``) with a ``sigma`` that names a
    file replaced by that file's table ``{"edges": [...], "sigma": [...]}``; other values as
    they are. An unreadable file is a `ConfigError` naming `source` and ``prefix.sigma``."""
    entry = dict(entry)
    sigma = entry.get("sigma")
    if isinstance(sigma, str | Path):
        try:
            table = load_sigma_table(sigma, base=base)
        except ConfigError as err:
            key = f"{prefix}.sigma" if prefix else "sigma"
            raise ConfigError(source, key, f"cannot read the σ table: {err}") from err
        entry["sigma"] = {"edges": list(table.edges), "sigma": list(table.sigma)}
    return entry


def load_chain(path: str | Path) -> list[dict[str, Any]]:
    """Read a chain from TOML: an array of tables ``[[filters]]`` each with ``method = "..."`` and
    that filter's parameters. Every entry is validated now (errors name the file and the key,
    e.g. ``filters[1].sigma``); a σ-table path is read (relative to the chain file first)."""
    path = Path(path)
    source = str(path)
    data = read_toml(path)
    if "filters" not in data:
        raise ConfigError(source, "filters", "missing array of tables [[filters]] (required)")
    unknown = sorted(set(data) - {"filters", "description"})
    if unknown:
        raise ConfigError(source, unknown[0], "unknown key; a chain file has [[filters]] tables")
    entries = data["filters"]
    if not isinstance(entries, list) or not entries:
        raise ConfigError(
            source, "filters", f"expected a non-empty array of tables, got {entries!r}"
        )
    chain = []
    for i, entry in enumerate(entries):
        prefix = f"filters[{i}]"
        if isinstance(entry, Mapping):
            entry = resolve_sigma_file(entry, base=path.parent, source=source, prefix=prefix)
        _member(entry, source=source, prefix=prefix)
        chain.append(entry)
    return chain


def default_motion_chain() -> list[dict[str, Any]]:
    """The chain `workbench map` and `workbench drive` use when none is given
    (`workbench.filters.DEFAULT_MOTION_CHAIN` under ``configs/filters/``)."""
    return load_chain(CONFIG_DIR / "filters" / DEFAULT_MOTION_CHAIN)


def chosen_chain(name: str | None = None, path: str | Path | None = None) -> list[dict[str, Any]]:
    """The chain a command's ``--filters TOML`` (`path`) or ``--filter NAME`` (`name`, with its
    default parameters) selects; neither: the default motion chain (the DAF in motion)."""
    if path is not None:
        return load_chain(path)
    return [{"method": name}] if name else default_motion_chain()
