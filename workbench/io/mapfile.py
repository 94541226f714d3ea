"""Terrain maps as `.npz`: every layer, the grid's georeference and the obstacle list.

Format workbench-map/1: ``layer_<name>`` arrays, ``origin``, ``cell``, ``quantum``, and JSON
``obstacles`` and ``meta``. A sparse map (`MapLayers.regions`) is written as workbench-map/2:
the main region under the /1 keys (so a /1 reader reads the main region, intact) and every
other region i = 1, 2, … under ``region<i>_layer_<name>``, ``region<i>_origin``,
``region<i>_obstacles``, ``region<i>_meta``. `load_map` reads both.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np

from workbench.atomic import atomic_path
from workbench.io.errors import FormatError
from workbench.maplayers import LAYER_DTYPES, MapLayers, MapLayersError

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
    try:
        npz = np.load(path, allow_pickle=False)
    except FileNotFoundError as err:
        msg = f"{path}: no such map file"
        raise MapFileError(msg, path=path) from err
    except (OSError, ValueError, zipfile.BadZipFile) as err:
        msg = f"{path}: not a map file (.npz): {err}"
        raise MapFileError(msg, path=path) from err
    with npz:
        for key in ("origin", "cell", "quantum", "layer_height"):
            if key not in npz.files:
                msg = f"{path}: missing key {key!r}"
                raise MapFileError(msg, path=path)
        layers = {}
        for key in npz.files:
            if key.startswith("layer_"):
                name = key.removeprefix("layer_")
                if name not in LAYER_DTYPES:
                    msg = f"{path}: unknown layer key {key!r}"
                    raise MapFileError(msg, path=path)
                layers[name] = npz[key]
        try:
            obstacles = json.loads(str(npz["obstacles"])) if "obstacles" in npz.files else []
            meta = json.loads(str(npz["meta"])) if "meta" in npz.files else {}
        except json.JSONDecodeError as err:
            msg = f"{path}: key 'obstacles' or 'meta' is not valid JSON: {err}"
            raise MapFileError(msg, path=path) from err
        meta.pop("format", None)
        regions = _regions(path, npz)
        try:
            return MapLayers(
                origin=npz["origin"],
                cell=float(npz["cell"]),
                quantum=float(npz["quantum"]),
                layers=layers,
                obstacles=obstacles,
                meta=meta,
                regions=regions,
            )
        except MapLayersError as err:
            msg = f"{path}: {err}"
            raise MapFileError(msg, path=path) from err


def _regions(path: Path, npz) -> list[MapLayers]:
    """The regions 1, 2, … of a workbench-map/2 file (none in a /1 file)."""
    regions = []
    while f"region{len(regions) + 1}_origin" in npz.files:
        pre = f"region{len(regions) + 1}_"
        layers = {}
        for key in npz.files:
            if key.startswith(f"{pre}layer_"):
                name = key.removeprefix(f"{pre}layer_")
                if name not in LAYER_DTYPES:
                    msg = f"{path}: unknown layer key {key!r}"
                    raise MapFileError(msg, path=path)
                layers[name] = npz[key]
        try:
            obstacles = (
                json.loads(str(npz[f"{pre}obstacles"])) if f"{pre}obstacles" in npz.files else []
            )
            meta = json.loads(str(npz[f"{pre}meta"])) if f"{pre}meta" in npz.files else {}
        except json.JSONDecodeError as err:
            msg = f"{path}: key '{pre}obstacles' or '{pre}meta' is not valid JSON: {err}"
            raise MapFileError(msg, path=path) from err
        try:
            regions.append(
                MapLayers(
                    origin=npz[f"{pre}origin"],
                    cell=float(npz["cell"]),
                    quantum=float(npz["quantum"]),
                    layers=layers,
                    obstacles=obstacles,
                    meta=meta,
                )
            )
        except MapLayersError as err:
            msg = f"{path}: region {len(regions) + 1}: {err}"
            raise MapFileError(msg, path=path) from err
    return regions
