"""The SICK LMS2xx (LMS291): binary protocol, pyserial client, virtual device, mirror timing.

One job per module:

- the telegrams, pure (`protocol` re-exports them all): `telegram` the codes, CRC and framing;
  `commands` the requests; `replies` the replies; `measurement` the B0 values; `parser` the
  incremental parser; `_kernels` their compiled hot path (``WORKBENCH_LMS2XX_KERNELS=0``: numpy);
- `assembler` B0 telegrams → one-scan `ScanBlock`s (shared by the client and the replay of a
  recording); `timing.beam_layout` when each beam is measured (75 Hz mirror, 0.5° interlace);
- the client: `transport` the pyserial port and its timeouts; `client.LMS2xx` over any pyserial
  URL, its parts `transactions` (ACK/NAK, replies, retries), `settings` (queries, modes,
  variant, configuration), `probe` (speed probing, connect, reset) and `stream` (continuous
  output, silence recovery, reconnect); `config.LMSConfig` the settings;
- the virtual LMS291: `device` its state machine (bytes in, bytes out, no threads); `faults`
  its fault injection; `serve.VirtualLMS291` the device served on a pseudo-terminal or TCP;
  `rangesources` what feeds it (the built-in room, a range log).

Names are imported on first use (PEP 562), so `import drivers.lms2xx.protocol` (a replay) never
imports pyserial.
"""

from __future__ import annotations

import importlib
from typing import Any

#: public name → the module that defines it
_WHERE = {
    "PROBE_ORDER": "client",
    "DeviceInfo": "client",
    "LMS2xx": "client",
    "ClientCounters": "assembler",
    "ScanAssembler": "assembler",
    "ChecksumError": "errors",
    "ConnectionLost": "errors",
    "DriverError": "errors",
    "DriverTimeout": "errors",
    "ProtocolError": "errors",
    "RefusedError": "errors",
    "ConfigBlock": "replies",
    "Control": "telegram",
    "DeviceStatus": "replies",
    "MeasurementTelegram": "measurement",
    "Telegram": "telegram",
    "TelegramParser": "parser",
    "crc16": "telegram",
    "decode_measurement": "measurement",
    "frame": "telegram",
    "parse_frame": "telegram",
    "ROTATION_HZ": "timing",
    "BeamLayout": "timing",
    "beam_layout": "timing",
    "LMSConfig": "config",
    "DeviceCounters": "device",
    "LMS291Device": "device",
    "LogRangeSource": "rangesources",
    "RoomSource": "rangesources",
    "VirtualLMS291": "serve",
}

__all__ = sorted(_WHERE)


def __getattr__(name: str) -> Any:
    try:
        module = _WHERE[name]
    except KeyError:
        msg = f"module 'drivers.lms2xx' has no attribute {name!r}"
        raise AttributeError(msg) from None
    value = getattr(importlib.import_module(f"drivers.lms2xx.{module}"), name)
    globals()[name] = value
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(_WHERE))
