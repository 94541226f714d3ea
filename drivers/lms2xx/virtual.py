"""The virtual LMS291, now in rooms of one job: `device` (the state machine, no threads),
`faults` (fault injection), `serve` (the pty/TCP transports: `VirtualLMS291`) and
`rangesources` (the built-in room, a range-log player). This module keeps the old import path."""

from drivers.lms2xx.device import DEFAULT_CONFIG, TYPE_STRING, DeviceCounters, LMS291Device
from drivers.lms2xx.feeds import LogRangeSource, RoomSource
from drivers.lms2xx.serve import VirtualLMS291

__all__ = [
    "DEFAULT_CONFIG",
    "TYPE_STRING",
    "DeviceCounters",
    "LMS291Device",
    "LogRangeSource",
    "RoomSource",
    "VirtualLMS291",
]
