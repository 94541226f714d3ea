"""Sources opened by URL, as pyserial's `serial_for_url`: each yields `ScanBlock`s.

`open_source("npz://log.npz")` (or a bare path ending in .npz) replays a range log scan by
scan; other schemes (`lms://`, `lms+socket://`, `sim://`, `replay://`) are registered by the
modules that implement them with `register_scheme`. Every source is a context manager.
"""

from __future__ import annotations

import contextlib
import importlib
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import Any
from urllib.parse import parse_qsl, urlsplit

from workbench.scan import ScanBlock

__all__ = ["SourceError", "open_source", "register_scheme"]

Opener = Callable[[str, dict[str, str]], contextlib.AbstractContextManager[Iterator[ScanBlock]]]

_SCHEMES: dict[str, Opener] = {}
#: schemes whose implementing module registers itself on import
_LAZY = {
    "lms": "drivers.lms2xx.client",
    "lms+socket": "drivers.lms2xx.client",
    "sim": "drivers.sim.source",
    "replay": "drivers.recording",
    "uos": "drivers.importers",
    "carmen": "drivers.importers",
}


class SourceError(ValueError):
    """A source URL is malformed or names an unknown scheme."""


def register_scheme(scheme: str, opener: Opener) -> None:
    """`opener(target, query) -> context manager yielding an iterator of ScanBlocks`."""
    _SCHEMES[scheme] = opener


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
    if scheme not in _SCHEMES and scheme in _LAZY:
        importlib.import_module(_LAZY[scheme])  # a broken import is reported, not hidden
    if scheme not in _SCHEMES:
        known = ", ".join(sorted(set(_SCHEMES) | set(_LAZY)))
        msg = f"source {url!r}: unknown scheme {scheme!r} (known: {known})"
        raise SourceError(msg)
    return _SCHEMES[scheme](target, query)


@contextlib.contextmanager
def _open_npz(target: str, query: dict[str, Any]) -> Iterator[Iterator[ScanBlock]]:
    from workbench.io import load_range_log

    block = load_range_log(Path(target))
    step = int(query.get("scans", 1))
    if step < 1:
        msg = f"npz://{target}: scans must be >= 1, got {step}"
        raise SourceError(msg)
    yield (block.scans(slice(i, i + step)) for i in range(0, block.n_scans, step))


register_scheme("npz", _open_npz)
