"""Filters on range images: the paper's DAF (eq. 8–10) and the baselines, by name, in chains.

Every filter is one module with a batch function ``fn(block, *, params...) -> keep`` and a
streaming class ``Filter(params).push(block) -> ScanBlock | None`` / ``flush()`` equal to it
(DESIGN §4). `get(name)` returns the registry entry; `build_chain` / `apply_chain` run an
ordered list of filters whose decisions are ANDed. Importing this package does not import Open3D
(only `sor` / `ror` do, when they run). The filters themselves read no files: chain TOMLs and
σ tables are read by `workbench.filters.chainfiles` (`load_chain`, `default_motion_chain`,
`load_sigma_table`), as `workbench.maps.config` reads the map TOMLs.
Threshold ties on quantised ranges follow one rule, `workbench.filters.exact`.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

import numpy as np

from workbench.errors import InputError
from workbench.filters import cas, daf, median, none, ror, shadow, sor, speckle, temporal_median
from workbench.filters._registry import FilterSpec, Stream, params_to_dict
from workbench.filters._stream import _concat, _slice, with_keep
from workbench.filters.daf import DafParams, DynamicAdaptiveFilter, threshold
from workbench.filters.sigma import SigmaTable
from workbench.geometry import Mount
from workbench.scan import ScanBlock
from workbench.schema import ConfigError

__all__ = [
    "DEFAULT_MOTION_CHAIN",
    "REGISTRY",
    "DafParams",
    "DynamicAdaptiveFilter",
    "FilterChain",
    "FilterSpec",
    "SigmaTable",
    "Stream",
    "apply_chain",
    "build_chain",
    "get",
    "names",
    "params_to_dict",
    "threshold",
]

#: name -> FilterSpec, in the order of DESIGN §4
REGISTRY: dict[str, FilterSpec] = {
    m.SPEC.name: m.SPEC
    for m in (daf, cas, median, temporal_median, shadow, speckle, sor, ror, none)
}


def names() -> list[str]:
    """The registered filter names."""
    return list(REGISTRY)


def get(name: str) -> FilterSpec:
    """The registry entry for `name` (``daf``, ``cas``, ``median``, ``temporal-median``,
    ``shadow``, ``speckle``, ``sor``, ``ror``, ``none``)."""
    try:
        return REGISTRY[name]
    except (KeyError, TypeError):
        msg = f"unknown filter {name!r}; known filters: {', '.join(REGISTRY)}"
        raise InputError(msg) from None


def _member(entry: Mapping[str, Any], *, source: str, prefix: str) -> tuple[FilterSpec, Any]:
    if not isinstance(entry, Mapping):
        raise ConfigError(source, prefix, f"expected a table with a 'method' key, got {entry!r}")
    if "method" not in entry:
        raise ConfigError(source, f"{prefix}.method", "missing key (required)")
    method = entry["method"]
    if not isinstance(method, str) or method not in REGISTRY:
        raise ConfigError(
            source,
            f"{prefix}.method",
            f"unknown filter {method!r}; known filters: {', '.join(REGISTRY)}",
        )
    spec = REGISTRY[method]
    values = {k: v for k, v in entry.items() if k != "method"}
    return spec, spec.make_params(values, source=source, prefix=prefix)


class FilterChain:
    """An ordered list of filters run on one stream; `keep` is the AND of their decisions.

    Every member sees the same readings (a member's rejections do not hide readings from the
    next one), so the order does not change the result; the chain emits a scan once every
    member has decided it, so its delay is the largest member's. An incoming block's own
    `keep` is ANDed in as well. A chain of one filter whose stream sets ``emits_input_scans``
    (its `push` returns the pushed scans themselves, the block's keep ANDed in: `daf`, `none`)
    returns that filter's output as it is, without the chain's per-push bookkeeping.

    Parameters
    ----------
    members : sequence of (FilterSpec, params)
    mount : Mount — for the filters that work on world points (cas, sor, ror).
    """

    def __init__(self, members: Sequence[tuple[FilterSpec, Any]], *, mount: Mount | None = None):
        if not members:
            msg = "a filter chain needs at least one filter (use method 'none' to keep everything)"
            raise InputError(msg)
        self.mount = mount or Mount()
        self.members = [(spec, spec._params(p)) for spec, p in members]
        self._streams = [spec.stream(p, mount=self.mount) for spec, p in self.members]
        self._inputs: list[ScanBlock] = []
        self._decided: list[list[np.ndarray]] = [[] for _ in self._streams]
        # one member that emits the pushed scans themselves with the block's keep ANDed in
        # (`emits_input_scans`): its output is the chain's, without the chain's bookkeeping
        only = self._streams[0] if len(self._streams) == 1 else None
        self._direct = only if getattr(only, "emits_input_scans", False) else None

    @property
    def names(self) -> list[str]:
        return [spec.name for spec, _ in self.members]

    @property
    def latency_scans(self) -> int | None:
        """The chain's worst-case delay in scans (None: some member waits for the end)."""
        delays = [getattr(s, "latency_scans", 0) for s in self._streams]
        return None if any(d is None for d in delays) else max(delays)

    def describe(self) -> list[dict[str, Any]]:
        """The chain as `[{"method": name, **params}, ...]` (JSON-ready, for metadata)."""
        return [{"method": spec.name, **params_to_dict(p)} for spec, p in self.members]

    def batch(self, block: ScanBlock) -> np.ndarray:
        """keep : (n_scans, n_beams) bool — the AND of every member's batch decision."""
        keep = np.ones(block.ranges.shape, dtype=bool)
        for spec, p in self.members:
            keep &= spec.batch(block, p, mount=self.mount)
        return keep

    def push(self, block: ScanBlock) -> ScanBlock | None:
        """Feed a block; returns the scans every member has decided, or None."""
        if self._direct is not None:
            out = self._direct.push(block)
            return out if out is not None and out.n_scans else None
        self._inputs.append(block)
        for k, stream in enumerate(self._streams):
            out = stream.push(block)
            if out is not None and out.n_scans:
                self._decided[k].append(out.keep)
        return self._release()

    def flush(self) -> ScanBlock | None:
        """The end of the stream: every held scan, decided."""
        if self._direct is not None:
            out = self._direct.flush()
            return out if out is not None and out.n_scans else None
        for k, stream in enumerate(self._streams):
            out = stream.flush()
            if out is not None and out.n_scans:
                self._decided[k].append(out.keep)
        result = self._release()
        self._inputs, self._decided = [], [[] for _ in self._streams]
        return result

    def _release(self) -> ScanBlock | None:
        ready = min(sum(len(k) for k in queue) for queue in self._decided)
        if ready == 0:
            return None
        keep = None
        for k, queue in enumerate(self._decided):
            joined = queue[0] if len(queue) == 1 else np.concatenate(queue)
            part, rest = joined[:ready], joined[ready:]
            self._decided[k] = [rest] if len(rest) else []
            keep = part if keep is None else keep & part
        rows, m = 0, 0
        while rows < ready:
            rows += self._inputs[m].n_scans
            m += 1
        head = _concat(self._inputs[:m])
        rest_blocks = self._inputs[m:]
        if rows > ready:
            rest_blocks.insert(0, _slice(head, ready, None))
            head = _slice(head, 0, ready)
        self._inputs = rest_blocks
        return with_keep(head, keep)


def build_chain(
    chain: Sequence[Mapping[str, Any]],
    *,
    mount: Mount | None = None,
    source: str = "filter chain",
) -> FilterChain:
    """A `FilterChain` from ``[{"method": name, **params}, ...]`` (parameters validated; errors
    name `source` and the entry, e.g. ``filters[1].sigma``)."""
    if isinstance(chain, Mapping):
        chain = [chain]
    members = [
        _member(entry, source=source, prefix=f"filters[{i}]") for i, entry in enumerate(chain)
    ]
    return FilterChain(members, mount=mount)


#: the chain `workbench map` and `workbench drive` use when none is given: the DAF as the paper
#: runs it on a moving robot, δ = σ(ρ) + (|v_target| + |v_robot|)·T with the LMS291 σ(ρ) table,
#: pedestrians at 1 m/s and the robot's speed from its poses (configs/filters/; read by
#: `default_motion_chain` at the composition root)
DEFAULT_MOTION_CHAIN = "daf-pose-sigma-table.toml"


def apply_chain(
    block: ScanBlock,
    chain: Sequence[Mapping[str, Any]] | FilterChain,
    *,
    mount: Mount | None = None,
) -> np.ndarray:
    """keep : (n_scans, n_beams) bool — a chain's batch decision on a whole block."""
    if not isinstance(chain, FilterChain):
        chain = build_chain(chain, mount=mount)
    return chain.batch(block)
