"""Reading a LAS/LAZ file someone else wrote, safely (issue 26): the public header checked
against the file's size before laspy allocates anything, and a LAZ decoded in a worker process.

- `check_las_header` reads the public header block itself (ASPRS LAS 1.0-1.4, R15 §2.4) and
  refuses, naming the file, the field and the number found: a header or point offset beyond the
  file, more VLRs than the bytes before the points can hold (54 bytes each), a point count the
  point data cannot hold (LAS: `count x record length`; LAZ: more than 1000 times the compressed
  bytes), EVLRs beyond the file, a zero or non-finite scale or offset (laspy divides by them).
- `read_las_fields` reads an uncompressed LAS here (laspy's every failure, lazrs' `PanicException`
  a `BaseException` included, becomes one `LasReadError`) and a LAZ in a worker process
  (`workbench.io.worker`, forkserver): lazrs aborts the process (SIGABRT) on some corrupt chunk
  tables and allocates from their sizes; in a worker that is one line naming the file.
"""

from __future__ import annotations

import math
import struct
from pathlib import Path
from typing import Any

import numpy as np

from workbench.io.errors import FormatError

__all__ = ["LAZ_TIME_LIMIT_S", "LasReadError", "check_las_header", "read_las_fields"]

#: the public header's fixed part every version has (LAS 1.0-1.2: 227 bytes)
_MIN_HEADER = 227
_VLR_HEADER = 54
_EVLR_HEADER = 60
#: the most a LAZ's points may inflate (LASzip reaches 5-15 times on real data)
_LAZ_RATIO = 1000
#: seconds a LAZ decode may take per MB of file (plus a fixed allowance) before it is stopped
LAZ_TIME_LIMIT_S = (30.0, 10.0)
_STANDARD = ("intensity", "classification", "return_number", "number_of_returns")


class LasReadError(FormatError):
    """A LAS/LAZ file is malformed or its points cannot be decoded; names the file and field."""


def check_las_header(path: str | Path) -> dict[str, Any]:
    """The public header's counts of `path`, each checked against the file's size."""
    path = Path(path)
    size = path.stat().st_size
    with path.open("rb") as fh:
        head = fh.read(375)
    if len(head) < _MIN_HEADER or head[:4] != b"LASF":
        msg = f"{path}: not a LAS/LAZ file (no 'LASF' signature and {_MIN_HEADER}-byte header)"
        raise LasReadError(msg, path=path, field="signature", offset=0)
    major, minor = head[24], head[25]
    header_size, point_offset, n_vlrs = struct.unpack_from("<HII", head, 94)
    fmt, record_length, legacy_count = struct.unpack_from("<BHI", head, 104)
    scale = struct.unpack_from("<3d", head, 131)
    offset = struct.unpack_from("<3d", head, 155)

    def refuse(field: str, at: int, text: str) -> LasReadError:
        return LasReadError(
            f"{path}: LAS header {field}: {text}", path=path, field=field, offset=at
        )

    if (major, minor) < (1, 0) or (major, minor) > (1, 4):
        raise refuse("version", 24, f"{major}.{minor} is not a LAS version (1.0-1.4)")
    if not _MIN_HEADER <= header_size <= point_offset <= size:
        raise refuse(
            "offset_to_point_data",
            96,
            f"header size {header_size}, point data at {point_offset}, file size {size}",
        )
    if n_vlrs * _VLR_HEADER > point_offset - header_size:
        raise refuse(
            "number_of_vlrs",
            100,
            f"{n_vlrs} VLRs need at least {n_vlrs * _VLR_HEADER} bytes, the file has "
            f"{point_offset - header_size} between the header and the points",
        )
    if record_length < 20:
        raise refuse("point_data_record_length", 105, f"{record_length} bytes (at least 20)")
    for k, axis in enumerate("xyz"):
        if not (math.isfinite(scale[k]) and scale[k] != 0 and math.isfinite(offset[k])):
            raise refuse(f"{axis}_scale", 131 + 8 * k, f"scale {scale[k]!r} offset {offset[k]!r}")
    count = legacy_count
    if (major, minor) >= (1, 4) and header_size >= 375 and len(head) >= 375:
        evlr_start, n_evlrs, count64 = struct.unpack_from("<QIQ", head, 235)
        count = count64 or legacy_count
        if n_evlrs and not (evlr_start <= size and n_evlrs * _EVLR_HEADER <= size - evlr_start):
            raise refuse(
                "number_of_evlrs",
                243,
                f"{n_evlrs} EVLRs from byte {evlr_start} of a {size}-byte file",
            )
    compressed = bool(fmt & 0x80) or path.suffix.lower() == ".laz"
    body = size - point_offset
    room = body * _LAZ_RATIO if compressed else body
    if count * record_length > room:
        raise refuse(
            "point_count",
            107 if count == legacy_count else 247,
            f"{count} points of {record_length} bytes, the point data has {body} bytes"
            + (f" (a LAZ inflates at most {_LAZ_RATIO} times)" if compressed else ""),
        )
    return {"count": count, "compressed": compressed, "record_length": record_length}


def _las_fields_here(path: str) -> dict[str, np.ndarray]:
    """laspy.read + `las_fields`, every failure of laspy/lazrs one `LasReadError`."""
    import laspy

    from workbench.io.las import las_fields

    try:
        return las_fields(laspy.read(path), _STANDARD)
    except (KeyboardInterrupt, SystemExit):
        raise
    except BaseException as err:  # laspy's, numpy's, lazrs' LazrsError and PanicException
        msg = f"{path}: not a readable LAS/LAZ file: {type(err).__name__}: {err}"
        raise LasReadError(msg, path=path) from err


def _laz_fields_quiet(path: str) -> dict[str, np.ndarray]:
    """`_las_fields_here` in the worker with its standard error closed: lazrs' Rust panic
    hook prints the panic (and, with RUST_BACKTRACE set, some 80 lines of Rust backtrace) to
    file descriptor 2 before Python sees the `PanicException` whose message we report."""
    import os

    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 2)
    finally:
        os.close(devnull)
    return _las_fields_here(path)


def read_las_fields(path: str | Path) -> dict[str, np.ndarray]:
    """{field: array} of a LAS/LAZ file (see `workbench.io.las.las_fields`), header checked
    first; a LAZ decoded in a worker process with a time limit."""
    path = Path(path)
    info = check_las_header(path)
    if not info["compressed"]:
        return _las_fields_here(str(path))
    from workbench.io.worker import WorkerError, run_in_worker

    base, per_mb = LAZ_TIME_LIMIT_S
    limit = base + per_mb * path.stat().st_size / 1e6
    try:
        return run_in_worker(
            _laz_fields_quiet,
            {"path": str(path)},
            timeout=limit,
            what=f"{path}: decoding the LAZ points",
            context="forkserver",
            preload=("laspy", "lazrs", "workbench.io.las", "workbench.io.lasguard"),
        )
    except WorkerError as err:
        msg = f"{err} (a corrupt LAZ)"
        raise LasReadError(msg, path=path) from err
