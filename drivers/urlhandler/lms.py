"""``lms:///dev/ttyUSB0?baud=500000&fov=180&res=0.5&units=cm&count=N&clock=device``: a real (or
virtual) LMS2xx on anything pyserial opens, streamed as one-scan blocks."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

from drivers.lms2xx.client import LMS2xx
from drivers.urlhandler._query import query_float
from workbench.errors import InputError
from workbench.scan import ScanBlock

__all__ = ["open_url"]

_OPTIONS = {"baud", "fov", "res", "units", "count", "clock"}


@contextlib.contextmanager
def open_url(target: str, query: dict[str, str]) -> Iterator[Iterator[ScanBlock]]:
    unknown = sorted(set(query) - _OPTIONS)
    if unknown:
        msg = f"lms source {target!r}: unknown option {unknown[0]!r} (known: {', '.join(sorted(_OPTIONS))})"
        raise InputError(msg)
    baud = int(query["baud"]) if "baud" in query else None
    count = int(query["count"]) if "count" in query else None
    with LMS2xx(
        target,
        baud=baud,
        fov_deg=query_float(query, "fov"),
        res_deg=query_float(query, "res"),
        units=query.get("units"),
    ) as lms:
        yield lms.stream(count=count, clock=query.get("clock", "device"))
