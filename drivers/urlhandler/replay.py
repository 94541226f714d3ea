"""``replay://run.mcap`` (or a bare ``run.mcap``): a recording — our MCAP (the telegrams decoded
again), a ROS 1 ``.bag``, a ROS 2 bag or ``.db3``, a range log — as one-scan blocks."""

from __future__ import annotations

import contextlib
import math
from collections.abc import Iterator

from drivers.recording import RecordingError, read_recording
from workbench.scan import ScanBlock

__all__ = ["open_url"]


@contextlib.contextmanager
def open_url(target: str, query: dict[str, str]) -> Iterator[Iterator[ScanBlock]]:
    """``?tilt_deg=D``: the fixed tilt (degrees, negative looks down) of a ROS bag without
    JointState messages."""
    unknown = sorted(set(query) - {"tilt_deg"})
    if unknown:
        msg = f"replay://{target}: unknown option {', '.join(unknown)} (known: tilt_deg)"
        raise RecordingError(msg)
    tilt = None
    if "tilt_deg" in query:
        try:
            tilt = math.radians(float(query["tilt_deg"]))
        except ValueError:
            tilt = math.nan
        if not math.isfinite(tilt):
            msg = f"replay://{target}: tilt_deg must be a number of degrees, got {query['tilt_deg']!r}"
            raise RecordingError(msg)
    yield read_recording(target, tilt=tilt)
