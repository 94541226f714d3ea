"""``lms+socket://host:port?…``: an LMS2xx behind a serial-to-Ethernet converter (the options of
``lms://``)."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

from drivers.urlhandler import lms
from workbench.scan import ScanBlock

__all__ = ["open_url"]


@contextlib.contextmanager
def open_url(target: str, query: dict[str, str]) -> Iterator[Iterator[ScanBlock]]:
    with lms.open_url(f"socket://{target}", query) as scans:
        yield scans
