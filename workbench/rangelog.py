"""The range log (`.npz`): the documented exchange format for range images (DESIGN.md §3).

Keys are exactly the `ScanBlock` fields (`t, ranges, angles, pan, tilt` required; `beam_time,
pose, codes, labels, keep` optional) plus `meta`, a JSON string. Written atomically (temporary
file, then rename), so an interrupted save never clobbers an existing log.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from workbench.atomic import atomic_path
from workbench.errors import WorkbenchError
from workbench.npzfile import open_npz, read_array
from workbench.scan import ScanBlock, ScanBlockError

__all__ = ["RangeLogError", "load_range_log", "save_range_log"]

REQUIRED = ("t", "ranges", "angles", "pan", "tilt")
OPTIONAL = ("beam_time", "pose", "codes", "labels", "keep")
FORMAT = "workbench-range-log/1"


class RangeLogError(WorkbenchError, ValueError):
    """A range log file is unreadable or malformed; the message names the file and the key."""


def save_range_log(path: str | Path, block: ScanBlock, *, compress: bool = True) -> Path:
    """Write `block` to `path` (`.npz`); returns the path written."""
    path = Path(path)
    arrays: dict[str, np.ndarray] = {k: getattr(block, k) for k in REQUIRED}
    for k in OPTIONAL:
        value = getattr(block, k)
        if value is not None:
            arrays[k] = value
    meta = {"format": FORMAT, **block.meta}
    try:
        arrays["meta"] = np.array(json.dumps(meta, sort_keys=True))
    except TypeError as err:
        msg = f"{path}: meta is not JSON-serialisable: {err}"
        raise RangeLogError(msg) from err
    with atomic_path(path) as tmp, tmp.open("wb") as fh:
        (np.savez_compressed if compress else np.savez)(fh, **arrays)
    return path


def load_range_log(path: str | Path) -> ScanBlock:
    """Read a range log written by `save_range_log` (or by anyone following DESIGN.md §3)."""
    path = Path(path)
    npz = open_npz(path, RangeLogError, "range log")
    with npz:
        keys = set(npz.files)
        for k in REQUIRED:
            if k not in keys:
                msg = f"{path}: missing key {k!r} (a range log needs {', '.join(REQUIRED)})"
                raise RangeLogError(msg)
        unknown = sorted(keys - set(REQUIRED) - set(OPTIONAL) - {"meta"})
        if unknown:
            msg = f"{path}: unknown key {unknown[0]!r} (known: {', '.join(REQUIRED + OPTIONAL)}, meta)"
            raise RangeLogError(msg)
        fields: dict[str, Any] = {
            k: read_array(path, npz, k, RangeLogError) for k in sorted(keys) if k != "meta"
        }
        meta: dict[str, Any] = {}
        if "meta" in keys:
            raw = read_array(path, npz, "meta", RangeLogError)
            if raw.dtype.kind != "U" or raw.ndim != 0:
                msg = f"{path}: key 'meta' must be a JSON string, got dtype {raw.dtype} shape {raw.shape}"
                raise RangeLogError(msg)
            try:
                meta = json.loads(str(raw))
            except json.JSONDecodeError as err:
                msg = f"{path}: key 'meta' is not valid JSON: {err}"
                raise RangeLogError(msg) from err
            if not isinstance(meta, dict):
                msg = f"{path}: key 'meta' must be a JSON object, got {type(meta).__name__}"
                raise RangeLogError(msg)
            meta.pop("format", None)
    for k, v in fields.items():
        if v.dtype.kind not in "biuf":
            msg = f"{path}: key {k!r} has dtype {v.dtype}, expected a numeric array"
            raise RangeLogError(msg)
    try:
        return ScanBlock(meta=meta, **fields)
    except ScanBlockError as err:
        key = str(err).split(":", 1)[0].removeprefix("ScanBlock.")
        msg = f"{path}: key {key!r}: {str(err).split(': ', 1)[-1]}"
        raise RangeLogError(msg) from err
