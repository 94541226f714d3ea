"""``replay://run.mcap`` (or a bare ``run.mcap``): a recording — our MCAP (the telegrams decoded
again), a ROS 1 ``.bag``, a ROS 2 bag or ``.db3``, a range log — as one-scan blocks."""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

from drivers.recording import RecordingError, read_recording
from workbench.scan import ScanBlock

__all__ = ["open_url"]


@contextlib.contextmanager
def open_url(target: str, query: dict[str, str]) -> Iterator[Iterator[ScanBlock]]:
    if query:
        msg = f"replay://{target}: takes no options, got {', '.join(sorted(query))}"
        raise RecordingError(msg)
    yield read_recording(target)
