"""SICK LMS2xx measured values: B0 telegrams decoded (count word, value words masked by the
measuring mode, special codes, units, real-time indices) and encoded again. Pure: no I/O.

Ranges leave the decoder in metres (``value / 100.0`` in cm units, ``value / 1000.0`` in mm),
special codes (≥ mask − 8) as NaN with the code kept.
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

from drivers.lms2xx.errors import ProtocolError
from drivers.lms2xx.telegram import STATUS_OK, Reply, Telegram, reply
from workbench import switches
from workbench.errors import InputError

__all__ = [
    "VARIANT_BY_COUNT",
    "MeasurementTelegram",
    "decode_measurement",
    "decode_words",
    "distance_mask",
    "encode_measurement",
    "encode_ranges",
]

#: the number of values of a complete scan identifies the variant (fov_deg, resolution_deg)
VARIANT_BY_COUNT = {
    181: (180, 1.0),
    361: (180, 0.5),
    101: (100, 1.0),
    201: (100, 0.5),
    401: (100, 0.25),
}
_UNITS_BY_BITS = {0: "cm", 1: "mm"}
_SCALE = {"cm": 100.0, "mm": 1000.0}
#: measuring mode (config byte D) → distance mask (TK `_extractSickMeasurementValues`, [RL])
_MASKS = {
    0x00: 0x1FFF,
    0x01: 0x1FFF,
    0x02: 0x1FFF,
    0x03: 0x3FFF,
    0x04: 0x3FFF,
    0x05: 0x7FFF,
    0x06: 0x7FFF,
    0x0F: 0xFFFF,
}


def distance_mask(measuring_mode: int = 0) -> int:
    """The distance bits of a value word in a measuring mode (config byte D)."""
    try:
        return _MASKS[measuring_mode]
    except KeyError:
        hint = " (0x3F delivers reflectivity, not ranges)" if measuring_mode == 0x3F else ""
        msg = f"unsupported measuring mode 0x{measuring_mode:02X}{hint}; supported: {', '.join(f'0x{m:02X}' for m in _MASKS)}"
        raise ProtocolError(msg) from None


@dataclass(frozen=True, eq=False)
class MeasurementTelegram:
    """A decoded B0 telegram.

    ranges : (n,) float64 — metres (value / 100.0 in cm, / 1000.0 in mm); NaN for special codes.
    values : (n,) uint16 — the masked distance values in the device's units (codes included).
    codes : (n,) uint16 — the special code (≥ mask − 8) where `ranges` is NaN, 0 elsewhere.
    flags : (n,) uint16 — the bits above the mask (fields, reflector level, dazzle).
    """

    ranges: np.ndarray
    values: np.ndarray
    codes: np.ndarray
    flags: np.ndarray
    units: str
    partial: bool
    partial_index: int
    scan_index: int | None
    telegram_index: int | None
    status: int

    @property
    def n_values(self) -> int:
        return int(self.values.size)


_DECODE_TABLES: dict[tuple[int, str], tuple[np.ndarray, np.ndarray]] = {}


def _decode_tables(mask: int, units: str) -> tuple[np.ndarray, np.ndarray]:
    """For every 16-bit value word: its range in metres (NaN for a special code ≥ mask − 8)
    and its special code (0 elsewhere) — `decode_measurement` looks words up (one gather each
    instead of five passes; the same float64 division)."""
    key = (mask, units)
    tables = _DECODE_TABLES.get(key)
    if tables is None:
        values = (np.arange(0x10000, dtype=np.uint32) & mask).astype(np.uint16)
        special = values >= mask - 8
        ranges = values / _SCALE[units]
        ranges[special] = np.nan
        codes = np.where(special, values, 0).astype(np.uint16)
        ranges.flags.writeable = codes.flags.writeable = False
        tables = _DECODE_TABLES[key] = (ranges, codes)
    return tables


def decode_words(
    data: bytes, n: int, mask: int, units: str
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """The n value words after a B0 count word: (ranges m, masked values, special codes, flag
    bits) — the reference of the compiled `_kernels.decode_words`."""
    words = np.frombuffer(data, dtype="<u2", count=n, offset=2)
    values = (words & mask).astype(np.uint16, copy=False)
    range_of, code_of = _decode_tables(mask, units)
    ranges = range_of.take(words)  # = values / scale, NaN for the special codes
    codes = code_of.take(words)  # the special code, 0 elsewhere
    shift = mask.bit_length()
    flags = (words >> shift).astype(np.uint16) if shift < 16 else np.zeros(n, np.uint16)
    return ranges, values, codes, flags


def decode_measurement(tel: Telegram, *, measuring_mode: int = 0) -> MeasurementTelegram:
    """B0: count word, values (masked by the measuring mode), optional real-time indices.

    Parameters
    ----------
    tel : Telegram
        A B0 reply.
    measuring_mode : int
        Config byte D (`ConfigBlock.measuring_mode`): 0–2 13 bits, 3–4 14, 5–6 15, 0x0F 16.

    Raises
    ------
    ProtocolError
        Not a B0, or LEN disagrees with the count word, or the unit bits are unknown.
    """
    if tel.command != Reply.MEASUREMENT:
        msg = f"expected a B0 measurement, got 0x{tel.command:02X}"
        raise ProtocolError(msg)
    data = tel.data
    if len(data) < 2:
        msg = f"B0 telegram without a count word ({len(data)} data bytes)"
        raise ProtocolError(msg)
    cw = data[0] | data[1] << 8
    n = cw & 0x3FF
    extra = len(data) - 2 - 2 * n
    if extra not in (0, 2):
        msg = (
            f"B0 telegram: count word 0x{cw:04X} says {n} values ({2 + 2 * n} data bytes"
            f" or {4 + 2 * n} with real-time indices), the telegram carries {len(data)}"
        )
        raise ProtocolError(msg)
    unit_bits = cw >> 14
    if unit_bits not in _UNITS_BY_BITS:
        msg = f"B0 count word 0x{cw:04X}: unit bits {unit_bits} (only cm = 0 and mm = 1 are known)"
        raise ProtocolError(msg)
    units = _UNITS_BY_BITS[unit_bits]
    mask = distance_mask(measuring_mode)
    if switches.enabled(switches.LMS2XX):  # the compiled decoder, else the tables
        from drivers.lms2xx import _kernels

        ranges, values, codes, flags = _kernels.decode_words(
            np.frombuffer(data, np.uint8), n, mask, _SCALE[units]
        )
    else:
        ranges, values, codes, flags = decode_words(data, n, mask, units)
    return MeasurementTelegram(
        ranges=ranges,
        values=values,
        codes=codes,
        flags=flags,
        units=units,
        partial=bool(cw & 0x2000),
        partial_index=(cw >> 11) & 0x3,
        scan_index=data[-2] if extra else None,
        telegram_index=data[-1] if extra else None,
        status=tel.status if tel.status is not None else 0,
    )


def encode_ranges(
    ranges: np.ndarray,
    codes: np.ndarray | None = None,
    *,
    units: str = "cm",
    measuring_mode: int = 0,
) -> np.ndarray:
    """Metres → value words as the device sends them: ``round(r * 100)`` (cm) or
    ``round(r * 1000)`` (mm); NaN → its code (8191 'no echo' when none is given); a range beyond
    the mask → 'above maximum' (mask − 8).

    ranges : (n,) float64 — metres; NaN where the beam has no valid echo.
    codes : (n,) uint16 or None — special codes for the NaN beams, in 13-bit numbering
        (8183 … 8191) or already in the mode's numbering.
    """
    mask = distance_mask(measuring_mode)
    r = np.asarray(ranges, dtype=np.float64)
    nan = ~np.isfinite(r)
    scaled = np.rint(np.where(nan, 0.0, r) * _SCALE[units])
    over = scaled > mask - 9
    words = np.clip(scaled, 0, mask - 9).astype(np.uint16)
    words[over] = mask - 8
    if nan.any():
        c = (
            np.full(r.shape, 0x1FFF, np.int64)
            if codes is None
            else np.asarray(codes, np.int64).copy()
        )
        c[c == 0] = 0x1FFF
        c = np.where((c >= 0x1FF7) & (c <= 0x1FFF), c - 0x1FFF + mask, c)
        c = np.clip(c, mask - 8, mask)
        words[nan] = c[nan].astype(np.uint16)
    return words


def encode_measurement(
    words: np.ndarray,
    *,
    units: str = "cm",
    partial_index: int | None = None,
    scan_index: int | None = None,
    telegram_index: int | None = None,
    status: int = STATUS_OK,
) -> bytes:
    """A B0 telegram from value words (`encode_ranges`); indices are sent mod 256 when given."""
    w = np.asarray(words, dtype="<u2")
    n = w.size
    if not 1 <= n <= 0x3FF:
        msg = f"a B0 telegram carries 1 … 1023 values, got {n}"
        raise InputError(msg)
    cw = n | (0 if units == "cm" else 1) << 14
    if partial_index is not None:
        cw |= 0x2000 | (partial_index & 0x3) << 11
    data = struct.pack("<H", cw) + w.tobytes()
    if scan_index is not None or telegram_index is not None:
        data += bytes(((scan_index or 0) & 0xFF, (telegram_index or 0) & 0xFF))
    return reply(Reply.MEASUREMENT, data, status=status)
