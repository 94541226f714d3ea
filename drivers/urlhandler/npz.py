"""``npz://log.npz?scans=N`` (or a bare ``log.npz``): a range log, N scans per block (default 1)."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator
from pathlib import Path

from drivers.urlhandler import SourceError
from workbench.rangelog import load_range_log
from workbench.scan import ScanBlock

__all__ = ["open_url"]


@contextlib.contextmanager
def open_url(target: str, query: dict[str, str]) -> Iterator[Iterator[ScanBlock]]:
    block = load_range_log(Path(target))
    step = int(query.get("scans", 1))
    if step < 1:
        msg = f"npz://{target}: scans must be >= 1, got {step}"
        raise SourceError(msg)
    yield (block.scans(slice(i, i + step)) for i in range(0, block.n_scans, step))
