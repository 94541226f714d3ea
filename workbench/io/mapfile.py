"""Terrain maps as `.npz`: every layer, the grid's georeference and the obstacle list.

Format workbench-map/1: ``layer_<name>`` arrays, ``origin``, ``cell``, ``quantum``, and JSON
``obstacles`` and ``meta``. A sparse map (`MapLayers.regions`) is written as workbench-map/2:
the main region under the /1 keys (so a /1 reader reads the main region, intact) and every
other region i = 1, 2, … under ``region<i>_layer_<name>``, ``region<i>_origin``,
``region<i>_obstacles``, ``region<i>_meta``. `load_map` reads both.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from workbench.atomic import atomic_path
from workbench.io.errors import FormatError
from workbench.maps.layers import LAYER_DTYPES, MapLayers, MapLayersError
from workbench.npzfile import open_npz, read_array

__all__ = ["MapFileError", "load_map", "save_map"]

FORMAT = "workbench-map/1"
#: the format of a map with several regions
FORMAT_REGIONS = "workbench-map/2"


class MapFileError(FormatError):
    """A map file is unreadable or malformed; names the file and the key."""


def save_map(path: str | Path, layers: MapLayers) -> Path:
    path = Path(path)
    arrays = {f"layer_{k}": v for k, v in layers.layers.items()}
    arrays["origin"] = layers.origin
    arrays["cell"] = np.array(layers.cell)
    arrays["quantum"] = np.array(layers.quantum)
    arrays["obstacles"] = np.array(json.dumps(layers.obstacles))
    fmt = FORMAT_REGIONS if layers.regions else FORMAT
    arrays["meta"] = np.array(json.dumps({"format": fmt, **layers.meta}, sort_keys=True))
    for i, region in enumerate(layers.regions, start=1):
        arrays.update({f"region{i}_layer_{k}": v for k, v in region.layers.items()})
        arrays[f"region{i}_origin"] = region.origin
        arrays[f"region{i}_obstacles"] = np.array(json.dumps(region.obstacles))
        arrays[f"region{i}_meta"] = np.array(json.dumps(region.meta, sort_keys=True))
    with atomic_path(path) as tmp, tmp.open("wb") as fh:
        np.savez_compressed(fh, **arrays)
    return path


def load_map(path: str | Path) -> MapLayers:
    path = Path(path)
    with open_npz(path, MapFileError, "map file") as npz:
        return _read_map(path, npz)


def _array(path: Path, npz: Any, key: str) -> np.ndarray:
    return read_array(path, npz, key, MapFileError)


def _number(path: Path, npz: Any, key: str) -> float:
    value = _array(path, npz, key)
    if value.ndim != 0 or value.dtype.kind not in "iuf":
        msg = f"{path}: key {key!r} must be one number, got dtype {value.dtype} shape {value.shape}"
        raise MapFileError(msg, path=path, field=key)
    return float(value)


def _json(path: Path, npz: Any, key: str, kind: type) -> Any:
    if key not in npz.files:
        return kind()
    raw = _array(path, npz, key)
    if raw.dtype.kind != "U" or raw.ndim != 0:
        msg = f"{path}: key {key!r} must be a JSON string, got dtype {raw.dtype} shape {raw.shape}"
        raise MapFileError(msg, path=path, field=key)
    try:
        value = json.loads(str(raw))
    except json.JSONDecodeError as err:
        msg = f"{path}: key {key!r} is not valid JSON: {err}"
        raise MapFileError(msg, path=path, field=key) from err
    if not isinstance(value, kind):
        want = "object" if kind is dict else "array"
        msg = f"{path}: key {key!r} must be a JSON {want}, got {type(value).__name__}"
        raise MapFileError(msg, path=path, field=key)
    return value


def _read_map(path: Path, npz: Any) -> MapLayers:
    for key in ("origin", "cell", "quantum", "layer_height"):
        if key not in npz.files:
            msg = f"{path}: missing key {key!r}"
            raise MapFileError(msg, path=path)
    cell, quantum = _number(path, npz, "cell"), _number(path, npz, "quantum")
    regions = []
    while f"region{len(regions) + 1}_origin" in npz.files:  # workbench-map/2 (none in /1)
        k = len(regions) + 1
        regions.append(_read_region(path, npz, f"region{k}_", cell, quantum, f"region {k}: "))
    return _read_region(path, npz, "", cell, quantum, "", regions=regions)


def _read_region(
    path: Path,
    npz: Any,
    pre: str,
    cell: float,
    quantum: float,
    where: str,
    *,
    regions: list[MapLayers] | None = None,
) -> MapLayers:
    """The region whose keys start with `pre` ("" the main one), every key checked."""
    layers = {}
    for key in npz.files:
        if key.startswith(f"{pre}layer_"):
            name = key.removeprefix(f"{pre}layer_")
            if name not in LAYER_DTYPES:
                msg = f"{path}: unknown layer key {key!r}"
                raise MapFileError(msg, path=path, field=key)
            layers[name] = _array(path, npz, key)
            if layers[name].dtype.kind not in "biuf":
                msg = f"{path}: key {key!r} has dtype {layers[name].dtype}, expected numbers"
                raise MapFileError(msg, path=path, field=key)
    obstacles = _json(path, npz, f"{pre}obstacles", list)
    meta = _json(path, npz, f"{pre}meta", dict)
    meta.pop("format", None)
    origin = _array(path, npz, f"{pre}origin")
    if origin.shape != (2,) or origin.dtype.kind not in "iuf":
        msg = f"{path}: key '{pre}origin' must be 2 numbers (x, y), got dtype {origin.dtype} shape {origin.shape}"
        raise MapFileError(msg, path=path, field=f"{pre}origin")
    try:
        return MapLayers(
            origin=origin,
            cell=cell,
            quantum=quantum,
            layers=layers,
            obstacles=obstacles,
            meta=meta,
            **({"regions": regions} if regions else {}),
        )
    except (MapLayersError, ValueError) as err:
        msg = f"{path}: {where}{err}"
        raise MapFileError(msg, path=path) from err
