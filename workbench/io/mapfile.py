"""Terrain maps as `.npz`: every layer, the grid's georeference and the obstacle list."""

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


class MapFileError(FormatError):
    """A map file is unreadable or malformed; names the file and the key."""


def save_map(path: str | Path, layers: MapLayers) -> Path:
    path = Path(path)
    arrays = {f"layer_{k}": v for k, v in layers.layers.items()}
    arrays["origin"] = layers.origin
    arrays["cell"] = np.array(layers.cell)
    arrays["quantum"] = np.array(layers.quantum)
    arrays["obstacles"] = np.array(json.dumps(layers.obstacles))
    arrays["meta"] = np.array(json.dumps({"format": FORMAT, **layers.meta}, sort_keys=True))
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
        try:
            return MapLayers(
                origin=npz["origin"],
                cell=float(npz["cell"]),
                quantum=float(npz["quantum"]),
                layers=layers,
                obstacles=obstacles,
                meta=meta,
            )
        except MapLayersError as err:
            msg = f"{path}: {err}"
            raise MapFileError(msg, path=path) from err
