"""The SICK LMS2xx (LMS291): binary protocol, pyserial client, virtual device, mirror timing.

`protocol` is pure framing/CRC/decoding; `client.LMS2xx` talks to a device over any pyserial URL
and registers the ``lms://`` and ``lms+socket://`` source schemes; `virtual.VirtualLMS291`
serves the same protocol on a pseudo-terminal or TCP; `timing.beam_layout` says when each beam
is measured (75 Hz mirror, 0.5° interlace).
"""

from drivers.lms2xx.client import PROBE_ORDER, ClientCounters, DeviceInfo, LMS2xx, ScanAssembler
from drivers.lms2xx.errors import (
    ChecksumError,
    ConnectionLost,
    DriverError,
    DriverTimeout,
    ProtocolError,
    RefusedError,
)
from drivers.lms2xx.protocol import (
    ConfigBlock,
    Control,
    DeviceStatus,
    MeasurementTelegram,
    Telegram,
    TelegramParser,
    crc16,
    decode_measurement,
    frame,
    parse_frame,
)
from drivers.lms2xx.timing import ROTATION_HZ, BeamLayout, beam_layout
from drivers.lms2xx.virtual import DeviceCounters, LogRangeSource, RoomSource, VirtualLMS291

__all__ = [
    "PROBE_ORDER",
    "ROTATION_HZ",
    "BeamLayout",
    "ChecksumError",
    "ClientCounters",
    "ConfigBlock",
    "ConnectionLost",
    "Control",
    "DeviceCounters",
    "DeviceInfo",
    "DeviceStatus",
    "DriverError",
    "DriverTimeout",
    "LMS2xx",
    "LogRangeSource",
    "MeasurementTelegram",
    "ProtocolError",
    "RefusedError",
    "RoomSource",
    "ScanAssembler",
    "Telegram",
    "TelegramParser",
    "VirtualLMS291",
    "beam_layout",
    "crc16",
    "decode_measurement",
    "frame",
    "parse_frame",
]
