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
import re
from collections.abc import Iterator
from urllib.parse import parse_qsl, urlsplit

from drivers import urlhandler
from workbench.scan import ScanBlock

__all__ = ["SourceError", "handler_name", "open_source", "schemes", "split_url"]


class SourceError(ValueError):
    """A source URL is malformed or names an unknown scheme."""


def handler_name(scheme: str) -> str:
    """The handler module's name for `scheme`: every character but letters and digits → `_`."""
    return re.sub(r"[^0-9a-z]", "_", scheme.lower())


def schemes() -> list[str]:
    """Every scheme a handler module exists for (``_`` in a module name reads as ``+``)."""
    return sorted(
        m.name.replace("_", "+")
        for m in pkgutil.iter_modules(urlhandler.__path__)
        if not m.name.startswith("_")
    )


def split_url(url: str) -> tuple[str, str, dict[str, str]]:
    """`scheme://target?k=v` → (scheme, target, {k: v}); a bare `.npz` path is `npz://`."""
    if "://" not in url:
        if url.endswith(".npz"):
            return "npz", url, {}
        if url.endswith(".mcap"):
            return "replay", url, {}
        msg = f"source {url!r}: expected scheme://target (npz://, sim://, lms://, replay://) or a .npz/.mcap path"
        raise SourceError(msg)
    parts = urlsplit(url)
    target = (parts.netloc + parts.path) if parts.netloc else parts.path
    return parts.scheme, target, dict(parse_qsl(parts.query))


def open_source(url: str) -> contextlib.AbstractContextManager[Iterator[ScanBlock]]:
    scheme, target, query = split_url(url)
    name = handler_name(scheme)
    known = {m.name for m in pkgutil.iter_modules(urlhandler.__path__)}
    if name.startswith("_") or name not in known:
        msg = f"source {url!r}: unknown scheme {scheme!r} (known: {', '.join(schemes())})"
        raise SourceError(msg)
    handler = importlib.import_module(f"drivers.urlhandler.{name}")  # a broken import raises
    return handler.open_url(target, query)
