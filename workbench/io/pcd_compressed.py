"""PCD ``DATA binary_compressed``: PCL's default for large clouds (LZF, fields stored column by
column), read and written with the LZF codec of `python-neo-lzf` (module `lzf`, liblzf 3.6).

Layout after the ``DATA binary_compressed`` line (PCL `pcd_io.cpp`): uint32 compressed size,
uint32 uncompressed size (little endian), then the LZF stream. The uncompressed bytes hold every
field's values for all points one field after the other (structure of arrays), each field
``SIZE × COUNT`` bytes per point, in the order of ``FIELDS``.
"""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np

from workbench.errors import WorkbenchError

__all__ = ["PCDCompressionError", "decode_binary_compressed", "encode_binary_compressed"]


class PCDCompressionError(WorkbenchError, ValueError):
    """A binary_compressed PCD body is malformed; the message names the file."""


def _lzf():
    try:
        import lzf
    except ImportError as err:  # pragma: no cover - a dependency of the package
        msg = "PCD binary_compressed needs the LZF codec: pip install python-neo-lzf"
        raise PCDCompressionError(msg) from err
    return lzf


def decode_binary_compressed(
    raw: bytes, offset: int, dtype: np.dtype, n_points: int, path: str | Path = "PCD"
) -> np.ndarray:
    """The (n_points,) structured table of a binary_compressed body starting at `offset`."""
    if len(raw) - offset < 8:
        msg = f"{path}: binary_compressed PCD: the 8-byte size header is cut short"
        raise PCDCompressionError(msg)
    compressed, uncompressed = struct.unpack_from("<II", raw, offset)
    need = n_points * dtype.itemsize
    if uncompressed != need:
        msg = (
            f"{path}: binary_compressed PCD: the header says {uncompressed} bytes uncompressed, "
            f"{n_points} points of {dtype.itemsize} bytes need {need}"
        )
        raise PCDCompressionError(msg)
    body = raw[offset + 8 : offset + 8 + compressed]
    if len(body) < compressed:
        msg = f"{path}: binary_compressed PCD: truncated: {compressed} compressed bytes, have {len(body)}"
        raise PCDCompressionError(msg)
    if uncompressed > 128 * max(compressed, 1):  # LZF expands at most ~100 times
        msg = (
            f"{path}: binary_compressed PCD: {compressed} compressed bytes cannot hold "
            f"{uncompressed} bytes (LZF inflates at most ~100 times)"
        )
        raise PCDCompressionError(msg)
    table = np.empty(n_points, dtype=dtype)
    if need == 0:
        return table
    try:
        data = _lzf().decompress(body, uncompressed)
    except ValueError as err:
        msg = f"{path}: binary_compressed PCD: the LZF data does not decompress: {err}"
        raise PCDCompressionError(msg) from err
    if data is None or len(data) != uncompressed:
        msg = f"{path}: binary_compressed PCD: LZF gave {0 if data is None else len(data)} bytes, expected {uncompressed}"
        raise PCDCompressionError(msg)
    pos = 0
    for name in dtype.names or ():
        field = dtype.fields[name][0]
        size = n_points * field.itemsize
        table[name] = np.frombuffer(
            data, dtype=field.base, count=n_points * max(1, _count(field)), offset=pos
        ).reshape(table[name].shape)
        pos += size
    return table


def _count(field: np.dtype) -> int:
    return int(np.prod(field.shape)) if field.shape else 1


def encode_binary_compressed(table: np.ndarray) -> bytes:
    """The binary_compressed body (size header + LZF stream) of a structured table."""
    soa = b"".join(np.ascontiguousarray(table[name]).tobytes() for name in table.dtype.names or ())
    if not soa:
        return struct.pack("<II", 0, 0)
    # incompressible input grows by at most len/32 + 1 bytes in LZF
    packed = _lzf().compress(soa, len(soa) + len(soa) // 32 + 64)
    if packed is None:  # pragma: no cover - the bound above always fits
        msg = "PCD binary_compressed: LZF could not encode the data"
        raise PCDCompressionError(msg)
    return struct.pack("<II", len(packed), len(soa)) + packed
