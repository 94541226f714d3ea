"""Reading an `.npz` someone else wrote without trusting it (issue 26): every array's header is
read first and its size checked against the zip member's sizes before anything is allocated,
and every failure of zipfile, zlib or the .npy header becomes the caller's error class naming
the file and the key.

numpy's own `NpzFile[key]` allocates the array its header declares (a 60-byte header can ask
for 7 TiB) and lets `BadZipFile`, `zlib.error` and `EOFError` through; `read_array` here does
neither. A core leaf: numpy and the standard library only.
"""

from __future__ import annotations

import math
import struct
import tokenize
import zipfile
import zlib
from pathlib import Path
from typing import Any

import numpy as np

__all__ = ["NPZ_FAILURES", "open_npz", "read_array"]

#: what zipfile, zlib and numpy raise on a damaged archive or member
NPZ_FAILURES = (
    OSError,
    ValueError,
    EOFError,
    KeyError,
    zipfile.BadZipFile,
    zlib.error,
    struct.error,
    NotImplementedError,  # an unsupported compression method
    RuntimeError,  # an encrypted member
    SyntaxError,  # a .npy header that is not a Python literal
    tokenize.TokenError,  # ... or not even Python tokens
)
#: deflate inflates at most ~1032 times; a member claiming more is a lie (or a bomb)
_MAX_RATIO = 1100


def open_npz(path: Path, error: type[Exception], what: str) -> Any:
    """`np.load(path)` of an archive (no pickles); `error(message)` naming the file otherwise."""
    try:
        npz = np.load(path, allow_pickle=False)
    except FileNotFoundError as err:
        msg = f"{path}: no such {what}"
        raise error(msg) from err
    except NPZ_FAILURES as err:
        msg = f"{path}: not a {what} (.npz): {err or type(err).__name__}"
        raise error(msg) from err
    if not hasattr(npz, "zip"):  # a bare .npy, not an archive
        msg = f"{path}: not a {what} (.npz): a single .npy array"
        raise error(msg)
    return npz


def read_array(path: Path, npz: Any, key: str, error: type[Exception]) -> np.ndarray:
    """The array `key` of an open archive, its declared size checked first."""

    def fail(text: str, cause: BaseException | None = None) -> Exception:
        exc = error(f"{path}: key {key!r}: {text}")
        exc.__cause__ = cause
        return exc

    try:
        info = npz.zip.getinfo(f"{key}.npy")
    except KeyError as err:
        raise fail("no such array in the archive", err) from err
    try:
        with npz.zip.open(info) as fh:
            version = np.lib.format.read_magic(fh)
            if version == (1, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_1_0(fh)
            else:
                shape, fortran, dtype = np.lib.format.read_array_header_2_0(fh)
            if dtype.hasobject:
                raise fail(f"dtype {dtype} holds Python objects (not allowed)")
            if any(d < 0 for d in shape):
                raise fail(f"negative dimension in shape {shape}")
            need = math.prod(shape) * dtype.itemsize
            body = info.file_size - fh.tell()
            if need != body:
                raise fail(
                    f"the header declares shape {shape} of {dtype} ({need} bytes), "
                    f"the member holds {body} bytes"
                )
            if info.compress_type != zipfile.ZIP_STORED and info.file_size > _MAX_RATIO * max(
                info.compress_size, 1
            ):
                raise fail(
                    f"{info.compress_size} compressed bytes claim {info.file_size} "
                    f"(deflate inflates at most ~1032 times)"
                )
            data = bytearray(fh.read(need))
    except NPZ_FAILURES as err:
        if isinstance(err, error):  # one of the refusals above
            raise
        raise fail(f"corrupt array data: {err or type(err).__name__}", err) from err
    if len(data) != need:
        raise fail(f"the array data ends after {len(data)} of {need} bytes")
    array = np.frombuffer(data, dtype=dtype)
    return array.reshape(shape, order="F" if fortran else "C")
