"""SICK LMS2xx telegrams, the facade: every name of the protocol from one module. Pure: bytes
in, values out, no I/O.

One job per module (reference `lms2xx-protocol.md` §1–3):

==============  ===============================================================================
`telegram`      the codes, the CRC16 (`crc16`, its oracle `crc16_reference`, `crc16_frames`)
                and the framing: `frame`, `reply`, `parse_frame` → `Telegram`
`commands`      the requests, one builder per command (`request_status`, `request_baud`, …)
`replies`       the status byte, the mode/type/error/variant/configuration replies
                (`ConfigBlock`) and the B1 status telegram (`DeviceStatus`)
`measurement`   B0 measurements: `decode_measurement` → `MeasurementTelegram` (metres, special
                codes as NaN with the code kept, units, real-time indices) and `encode_ranges`,
                `encode_measurement` back to words and telegrams
`parser`        `TelegramParser`: bytes in any chunking → telegrams and ACK/NAK events,
                resynchronising after garbage
`_kernels`      the compiled CRC, decoder and screen (numba); ``WORKBENCH_LMS2XX_KERNELS=0``
                selects their numpy references, read on every call (`workbench.switches`)
==============  ===============================================================================

Examples
--------
>>> tel = parse_frame(request_baud(38400))
>>> hex(tel.command), tel.data.hex()
('0x20', '40')
"""

from __future__ import annotations

from drivers.lms2xx.commands import (
    request_baud,
    request_continuous,
    request_errors,
    request_installation_mode,
    request_mode,
    request_partial_continuous,
    request_read_config,
    request_reset,
    request_scan,
    request_status,
    request_stop_continuous,
    request_type,
    request_variant,
    request_write_config,
)
from drivers.lms2xx.errors import ChecksumError as ChecksumError
from drivers.lms2xx.errors import ProtocolError as ProtocolError
from drivers.lms2xx.measurement import (
    VARIANT_BY_COUNT,
    MeasurementTelegram,
    decode_measurement,
    distance_mask,
    encode_measurement,
    encode_ranges,
)
from drivers.lms2xx.measurement import decode_words as decode_words
from drivers.lms2xx.parser import ParserCounters, TelegramParser
from drivers.lms2xx.replies import B1_DATA_BYTES as B1_DATA_BYTES
from drivers.lms2xx.replies import (
    BAUD_WORDS,
    ConfigBlock,
    DeviceStatus,
    StatusByte,
    decode_config,
    decode_config_written,
    decode_errors,
    decode_mode_reply,
    decode_status,
    decode_status_byte,
    decode_type,
    decode_variant_reply,
)
from drivers.lms2xx.telegram import (
    ACK,
    BAUD_CODES,
    MAX_FRAME,
    MAX_LEN,
    NAK,
    STX,
    Command,
    Control,
    Mode,
    Reply,
    Telegram,
    crc16,
    crc16_frames,
    crc16_reference,
    frame,
    parse_frame,
    reply,
)
from drivers.lms2xx.telegram import HOST_ADDRESS as HOST_ADDRESS
from drivers.lms2xx.telegram import REPLY_FLAG as REPLY_FLAG
from drivers.lms2xx.telegram import STATUS_OK as STATUS_OK

#: the protocol's public names; those imported ``as`` themselves above are importable from here
#: too (the device, the tests and `_kernels`' docs use them)
__all__ = [
    "ACK",
    "BAUD_CODES",
    "BAUD_WORDS",
    "MAX_FRAME",
    "MAX_LEN",
    "NAK",
    "STX",
    "VARIANT_BY_COUNT",
    "Command",
    "ConfigBlock",
    "Control",
    "DeviceStatus",
    "MeasurementTelegram",
    "Mode",
    "ParserCounters",
    "Reply",
    "StatusByte",
    "Telegram",
    "TelegramParser",
    "crc16",
    "crc16_frames",
    "crc16_reference",
    "decode_config",
    "decode_config_written",
    "decode_errors",
    "decode_measurement",
    "decode_mode_reply",
    "decode_status",
    "decode_status_byte",
    "decode_type",
    "decode_variant_reply",
    "distance_mask",
    "encode_measurement",
    "encode_ranges",
    "frame",
    "parse_frame",
    "reply",
    "request_baud",
    "request_continuous",
    "request_errors",
    "request_installation_mode",
    "request_mode",
    "request_partial_continuous",
    "request_read_config",
    "request_reset",
    "request_scan",
    "request_status",
    "request_stop_continuous",
    "request_type",
    "request_variant",
    "request_write_config",
]
