"""``carmen://intel.log.gz?max_scans=100&scans=10&message=FLASER&pose=laser``: a CARMEN log."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

from drivers.importers import RecordingImportError, load_carmen_log
from drivers.urlhandler._query import query_int
from workbench.scan import ScanBlock

__all__ = ["open_url"]


@contextlib.contextmanager
def open_url(target: str, query: dict[str, str]) -> Iterator[Iterator[ScanBlock]]:
    block = load_carmen_log(
        target,
        query_int(query, "max_scans", None, error=RecordingImportError),
        message=query.get("message", "FLASER"),
        pose_fields=query.get("pose", "laser"),
    )
    step = query_int(query, "scans", 1, error=RecordingImportError) or 1
    yield (block.scans(slice(i, i + step)) for i in range(0, block.n_scans, step))
