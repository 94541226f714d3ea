"""The filter registry entry: a name, a parameter dataclass, a batch and a streaming form."""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, Protocol

import numpy as np

from workbench.geometry import Mount
from workbench.scan import ScanBlock
from workbench.schema import from_mapping

__all__ = ["FilterSpec", "Stream", "params_to_dict"]


class Stream(Protocol):
    """A streaming filter: `push` returns decided scans (with `keep`) or None; `flush` the rest."""

    def push(self, block: ScanBlock) -> ScanBlock | None: ...

    def flush(self) -> ScanBlock | None: ...


@dataclass(frozen=True)
class FilterSpec:
    """A registered filter.

    Attributes
    ----------
    name : the registry name (``daf``, ``cas``, …).
    params : the frozen dataclass of its parameters; defaults from the reference.
    summary : one line for ``--help`` and tables.
    latency : how the streaming form delays its output, in words.
    """

    name: str
    params: type
    summary: str
    latency: str
    run_batch: Callable[[ScanBlock, Any, Mount], np.ndarray]
    run_stream: Callable[[Any, Mount], Stream]
    uses_mount: bool = False

    def make_params(
        self,
        values: Mapping[str, Any] | None = None,
        *,
        source: str = "<params>",
        prefix: str = "",
    ) -> Any:
        """Parameters from a mapping (a TOML table, ``--param`` pairs), checked like a config:
        unknown keys, wrong types and out-of-range values raise `ConfigError` naming the key."""
        return from_mapping(dict(values or {}), self.params, source=source, prefix=prefix)

    def _params(self, params: Any) -> Any:
        if params is None:
            return self.params()
        if isinstance(params, self.params):
            return params
        if isinstance(params, Mapping):
            return self.make_params(params, source=f"{self.name} parameters")
        msg = f"{self.name}: params must be a {self.params.__name__} or a mapping, got {type(params).__name__}"
        raise TypeError(msg)

    def batch(self, block: ScanBlock, params: Any = None, *, mount: Mount | None = None):
        """keep : (n_scans, n_beams) bool — the filter's decision on the whole block."""
        if not isinstance(block, ScanBlock):
            msg = f"{self.name}: expected a ScanBlock, got {type(block).__name__}"
            raise TypeError(msg)
        keep = self.run_batch(block, self._params(params), mount or Mount())
        return np.asarray(keep, dtype=bool)

    def stream(self, params: Any = None, *, mount: Mount | None = None) -> Stream:
        """A fresh streaming object (`push` / `flush`) equal to `batch` on the same data."""
        return self.run_stream(self._params(params), mount or Mount())


def params_to_dict(params: Any) -> dict[str, Any]:
    """A parameter dataclass as a JSON-ready dict (tuples become lists)."""

    def plain(value: Any) -> Any:
        if isinstance(value, tuple | list):
            return [plain(v) for v in value]
        if isinstance(value, dict):
            return {k: plain(v) for k, v in value.items()}
        return value

    return {k: plain(v) for k, v in dataclasses.asdict(params).items()}
