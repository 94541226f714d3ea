"""Sources opened by URL, as pyserial's `serial_for_url`: each yields `ScanBlock`s.

`open_source("npz://log.npz")` (or a bare path ending in .npz / .mcap) opens the handler module of
the URL's scheme, `drivers.urlhandler.<name>` (``lms+socket`` → ``lms_socket``), and calls its
`open_url(target, query)`. Every source is a context manager. An unknown scheme is an error
that lists every scheme; a handler that fails to import raises its own error.
"""

from __future__ import annotations

import contextlib
import importlib
import pkgutil
from collections.abc import Iterator

from drivers import urlhandler
from drivers.urlhandler import SourceError, handler_name, split_url
from workbench.scan import ScanBlock

__all__ = ["open_source", "schemes"]


def schemes() -> list[str]:
    """Every scheme a handler module exists for (``_`` in a module name reads as ``+``)."""
    return sorted(
        m.name.replace("_", "+")
        for m in pkgutil.iter_modules(urlhandler.__path__)
        if not m.name.startswith("_")
    )


def open_source(url: str) -> contextlib.AbstractContextManager[Iterator[ScanBlock]]:
    scheme, target, query = split_url(url)
    name = handler_name(scheme)
    known = {m.name for m in pkgutil.iter_modules(urlhandler.__path__)}
    if name.startswith("_") or name not in known:
        msg = f"source {url!r}: unknown scheme {scheme!r} (known: {', '.join(schemes())})"
        raise SourceError(msg)
    handler = importlib.import_module(f"drivers.urlhandler.{name}")  # a broken import raises
    return handler.open_url(target, query)
