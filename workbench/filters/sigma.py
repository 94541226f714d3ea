"""σ(ρ): the range noise of the scanner as a table of range bands (PAPER §4, eq. 10).

The DAF's acceptance threshold starts from the standard deviation of a reading at its range;
`workbench calibrate` estimates it per band from a static recording and writes a TOML that the
composition root reads back (`workbench.filters.chainfiles.load_sigma_table`). Pure numpy:
the filters take a number or a `SigmaTable`, never a file.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from workbench.schema import ConfigValueError, spec

__all__ = ["SigmaLike", "SigmaTable", "resolve_sigma", "sigma_at"]


@dataclass(frozen=True)
class SigmaTable:
    """σ(ρ) as a piecewise-constant function of range: one value per range band.

    Parameters
    ----------
    edges : (n_bands + 1,) float — metres, strictly increasing, >= 0. Band k is
        ``edges[k] <= ρ < edges[k + 1]``; a range below the first edge takes the first band's σ,
        one at or above the last edge the last band's (the table is clamped, never NaN).
    sigma : (n_bands,) float — metres, >= 0.

    Examples
    --------
    >>> table = SigmaTable(edges=(0.0, 4.0, 82.0), sigma=(0.01, 0.02))
    >>> table(np.array([1.0, 4.0, 100.0])).tolist()
    [0.01, 0.02, 0.02]
    """

    edges: tuple[float, ...] = field(metadata=spec(doc="band edges in metres"))
    sigma: tuple[float, ...] = field(metadata=spec(doc="σ per band in metres"))

    def __post_init__(self) -> None:
        edges = tuple(float(e) for e in self.edges)
        sigma = tuple(float(s) for s in self.sigma)
        object.__setattr__(self, "edges", edges)
        object.__setattr__(self, "sigma", sigma)
        if len(edges) < 2:
            raise ConfigValueError("edges", f"needs at least 2 band edges, got {list(edges)}")
        if len(sigma) != len(edges) - 1:
            raise ConfigValueError(
                "sigma",
                f"needs one value per band ({len(edges) - 1} for {len(edges)} edges), "
                f"got {len(sigma)}: {list(sigma)}",
            )
        if not all(np.isfinite(edges)) or edges[0] < 0 or any(np.diff(edges) <= 0):
            raise ConfigValueError(
                "edges", f"must be finite, >= 0 and strictly increasing, got {list(edges)}"
            )
        if not all(np.isfinite(sigma)) or min(sigma) < 0:
            raise ConfigValueError("sigma", f"must be finite and >= 0, got {list(sigma)}")
        # the arrays every user of the table reads (the numpy σ(ρ), the DAF's kernels), made once
        values, inner = np.array(sigma), np.array(edges[1:-1])
        values.flags.writeable = inner.flags.writeable = False
        object.__setattr__(self, "_values", values)
        object.__setattr__(self, "_inner", inner)

    @property
    def n_bands(self) -> int:
        return len(self.sigma)

    @property
    def values(self) -> np.ndarray:
        """(n_bands,) float64 — σ per band, metres (read-only)."""
        return self._values

    @property
    def inner(self) -> np.ndarray:
        """(n_bands − 1,) float64 — the inner band edges, metres (read-only): the band of ρ is
        the number of inner edges ≤ ρ."""
        return self._inner

    def __call__(self, rho: np.ndarray | float) -> np.ndarray:
        """σ at range `rho` (any shape, metres); NaN ranges get the first band's σ."""
        rho = np.asarray(rho, dtype=np.float64)
        band = np.searchsorted(self._inner, np.nan_to_num(rho, nan=0.0), side="right")
        return self._values[band]


#: what the filters' `sigma` parameter is typed as: metres or a table. A string (a file path)
#: passes the config type check only so that it can be refused with a hint: the filters read no
#: file — the composition root replaces it by its table (`workbench.filters.chainfiles`).
SigmaLike = float | SigmaTable | str


def sigma_at(rho: np.ndarray | float, sigma: float | SigmaTable | np.ndarray) -> np.ndarray | float:
    """σ(ρ) for a number (returned as is) or a `SigmaTable`."""
    if isinstance(sigma, SigmaTable):
        return sigma(rho)
    if isinstance(sigma, str | Path):
        raise ConfigValueError("sigma", _file_message(sigma, "sigma"))
    return sigma


def _file_message(path: str | Path, key: str) -> str:
    return (
        f"{key} = {str(path)!r} names a file, and the filters read no files: load it with "
        "workbench.filters.chainfiles.load_sigma_table (chain files and `workbench filter "
        "--param` do) and pass the SigmaTable"
    )


def resolve_sigma(sigma: SigmaLike | Path, *, key: str = "sigma") -> float | SigmaTable:
    """A filter parameter `sigma` made concrete: a table as is, a number checked (>= 0).

    Raises `ConfigValueError` (carrying `key`) so that a config loader names the key; a path is
    refused with the hint to load it first."""
    if isinstance(sigma, SigmaTable):
        return sigma
    if isinstance(sigma, str | Path):
        raise ConfigValueError(key, _file_message(sigma, key))
    if isinstance(sigma, bool) or not isinstance(sigma, int | float | np.floating | np.integer):
        msg = f"{key} must be metres or a SigmaTable, got {sigma!r}"
        raise ConfigValueError(key, msg)
    value = float(sigma)
    if not np.isfinite(value) or value < 0:
        raise ConfigValueError(key, f"{key} must be a finite number >= 0 (metres), got {sigma!r}")
    return value
