"""The one encoded-message type: a message of a recording, an MCAP export or a live view, with its
channel. Drivers (`drivers.recording`) and outputs (`workbench.io.foxglove`, `workbench.app.live`)
both make and read it, so it lives in the core, a stdlib-only leaf that imports nothing else.
"""

from __future__ import annotations

from typing import NamedTuple

__all__ = ["Encoded"]


class Encoded(NamedTuple):
    """One message of a recording or a live view, encoded, with its channel.

    schema_encoding : 'ros2msg' (ROS 2 message definitions) or 'protobuf' (Foxglove schemas);
    message_encoding : 'cdr' or 'protobuf'; log_ns : log time, epoch nanoseconds.
    """

    topic: str
    schema_name: str
    schema_encoding: str
    schema: bytes
    message_encoding: str
    data: bytes
    log_ns: int
    sequence: int = 0
