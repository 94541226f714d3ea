"""``uos://scan000.3d?scans=N&beams_per_line=B``: a 3DTK / Osnabrück `.3d` scan as a range image."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

from drivers.importers import RecordingImportError, load_3dtk_scan
from drivers.urlhandler._query import query_int
from workbench.scan import ScanBlock

__all__ = ["open_url"]


@contextlib.contextmanager
def open_url(target: str, query: dict[str, str]) -> Iterator[Iterator[ScanBlock]]:
    bpl = query_int(query, "beams_per_line", None, error=RecordingImportError)
    block = load_3dtk_scan(target, beams_per_line=bpl)
    step = query_int(query, "scans", block.n_scans, error=RecordingImportError) or block.n_scans
    yield (block.scans(slice(i, i + step)) for i in range(0, block.n_scans, step))
