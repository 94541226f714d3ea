"""URL handlers, one module per scheme, found by name as pyserial finds `protocol_<name>`.

`drivers.url.open_source("lms+socket://host:4001")` imports `drivers.urlhandler.lms_socket`
(the scheme with every character that is not a letter or a digit made `_`) and calls its
`open_url(target, query)`, a context manager yielding an iterator of `ScanBlock`s. A new scheme
is a new module here; there is no table to edit. This package's face holds what the handlers and
the opener share (the URL's parts, its error) and imports no handler.
"""

from __future__ import annotations

import re
from pathlib import Path
from urllib.parse import parse_qsl, urlsplit

from workbench.errors import WorkbenchError

__all__ = ["SourceError", "handler_name", "split_url"]


class SourceError(WorkbenchError, ValueError):
    """A source URL is malformed or names an unknown scheme."""


def handler_name(scheme: str) -> str:
    """The handler module's name for `scheme`: every character but letters and digits → `_`."""
    return re.sub(r"[^0-9a-z]", "_", scheme.lower())


def split_url(url: str) -> tuple[str, str, dict[str, str]]:
    """`scheme://target?k=v` → (scheme, target, {k: v}); a bare `.npz` path is `npz://`, a bare
    recording (`.mcap`, `.bag`, `.db3`, a ROS 2 bag directory) `replay://`."""
    if "://" not in url:
        if url.endswith(".npz"):
            return "npz", url, {}
        if url.endswith((".mcap", ".bag", ".db3")) or (Path(url) / "metadata.yaml").is_file():
            return "replay", url, {}  # a recording: ours, a ROS 1 bag, a ROS 2 bag (or its .db3)
        msg = f"source {url!r}: expected scheme://target (npz://, sim://, lms://, replay://) or a .npz/.mcap/.bag path or a ROS 2 bag directory"
        raise SourceError(msg)
    parts = urlsplit(url)
    target = (parts.netloc + parts.path) if parts.netloc else parts.path
    return parts.scheme, target, dict(parse_qsl(parts.query))
