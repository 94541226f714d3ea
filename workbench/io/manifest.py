"""`manifest.json`: what a run read, how it was configured, and every file it wrote (with hash).

Every command that writes a run directory records it through `Manifest`, so a run can be
reproduced (seeds, config, versions) and its outputs checked (sha256).
"""

from __future__ import annotations

import hashlib
import json
import math
import platform
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from workbench.errors import InputError, MissingFileError

__all__ = [
    "MAX_DEPTH",
    "SCHEMA",
    "Manifest",
    "check_manifest",
    "file_sha256",
    "jsonable",
    "load_manifest",
]


def file_sha256(path: str | Path) -> str:
    h = hashlib.sha256()
    with Path(path).open("rb") as fh:
        for chunk in iter(lambda: fh.read(1 << 20), b""):
            h.update(chunk)
    return h.hexdigest()


def jsonable(value: Any) -> Any:
    """`value` with numpy scalars and arrays turned into Python values, tuples into lists, dict
    keys into strings and non-finite floats into None, so `json.dumps(..., allow_nan=False)`
    writes it as standard JSON."""
    if hasattr(value, "tolist") and hasattr(value, "dtype"):  # numpy array or scalar
        return jsonable(value.tolist())
    if isinstance(value, float):
        return value if math.isfinite(value) else None
    if isinstance(value, dict):
        return {str(k): jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v) for v in value]
    return value


def _versions() -> dict[str, str]:
    from importlib.metadata import PackageNotFoundError, version

    out = {"python": platform.python_version()}
    for dist in (
        "turret-workbench",
        "numpy",
        "scipy",
        "open3d-cpu",
        "open3d",
        "trimesh",
        "pyserial",
    ):
        try:
            out[dist] = version(dist)
        except PackageNotFoundError:
            continue
    return out


@dataclass
class Manifest:
    """Collects a run's provenance; `write()` puts it in `run_dir/manifest.json` atomically."""

    run_dir: Path
    command: str
    inputs: dict[str, Any] = field(default_factory=dict)
    config: dict[str, Any] = field(default_factory=dict)
    seeds: dict[str, int] = field(default_factory=dict)
    outputs: dict[str, dict[str, Any]] = field(default_factory=dict)
    results: dict[str, Any] = field(default_factory=dict)
    started: float = field(default_factory=time.time)

    def __post_init__(self) -> None:
        self.run_dir = Path(self.run_dir)
        existing = self.run_dir / "manifest.json"
        if existing.exists():
            # several commands may write into one run directory (demo): keep what is recorded
            try:
                old = json.loads(existing.read_text())
            except (OSError, ValueError):  # unreadable, not JSON, not UTF-8: replaced
                old = {}
            if not isinstance(old, dict):  # e.g. a list: nothing to keep
                old = {}
            first = old.get("command")
            later = first is not None and first != self.command
            for key in ("inputs", "config", "seeds", "outputs", "results"):
                merged = dict(old.get(key, {}))
                mine = getattr(self, key)
                if later and key in ("inputs", "config") and mine:
                    # a later command adding to a run (export, render, report …): the run keeps
                    # the command that made it, and the newcomer's settings go under its name
                    merged[self.command] = mine
                else:
                    merged.update(mine)
                setattr(self, key, merged)
            entry = {"command": self.command, "started": self.started}
            self._history = [*old.get("history", []), entry] if later else old.get("history", [])
            if later:
                self.command, self.started = first, old.get("started", self.started)
        else:
            self._history = []

    def add_output(self, path: str | Path, kind: str, **info: Any) -> Path:
        """Record a file written by the run (hashed now), keyed by its path relative to run_dir."""
        from workbench.io.rundirs import final_path

        path = Path(path)
        try:  # keyed where the file ends up (a staged run directory is renamed into place)
            key = str(final_path(path).resolve().relative_to(final_path(self.run_dir).resolve()))
        except ValueError:
            key = str(path)
        self.outputs[key] = {
            "kind": kind,
            "bytes": path.stat().st_size,
            "sha256": file_sha256(path),
            **info,
        }
        return path

    def to_dict(self) -> dict[str, Any]:
        return {
            "command": self.command,
            "argv": sys.argv,
            "started": self.started,
            "finished": time.time(),
            "versions": _versions(),
            "inputs": self.inputs,
            "config": self.config,
            "seeds": self.seeds,
            "outputs": self.outputs,
            "results": self.results,
            "history": self._history,
        }

    def write(self) -> Path:
        """Write `run_dir/manifest.json` atomically as standard JSON (NaN and ±inf as ``null``,
        paths and other objects as strings), readable by everyone like the other outputs."""
        from workbench.atomic import write_text_atomic
        from workbench.io.rundirs import unstage

        # paths name the files where they end up, not the staging directory they are written in
        doc = unstage(jsonable(self.to_dict()))
        text = json.dumps(doc, indent=2, sort_keys=True, allow_nan=False, default=str)
        return write_text_atomic(self.run_dir / "manifest.json", text + "\n")


def load_manifest(run_dir: str | Path) -> dict[str, Any]:
    path = Path(run_dir) / "manifest.json"
    try:
        doc = json.loads(path.read_text())
    except FileNotFoundError as err:
        msg = f"{path}: no manifest (is {run_dir} a run directory?)"
        raise MissingFileError(msg) from err
    except UnicodeDecodeError as err:
        msg = f"{path}: not UTF-8 text (byte offset {err.start})"
        raise InputError(msg) from err
    except json.JSONDecodeError as err:
        msg = f"{path}: not valid JSON: {err}"
        raise InputError(msg) from err
    except RecursionError as err:
        msg = f"{path}: nested deeper than a manifest can be (more than {MAX_DEPTH} levels)"
        raise InputError(msg) from err
    return check_manifest(doc, path)


#: how deep a manifest's values may nest (ours: 4 levels)
MAX_DEPTH = 64
#: the documented keys of a manifest and the JSON type each must have
SCHEMA: dict[str, tuple[type, ...]] = {
    "command": (str,),
    "argv": (list,),
    "started": (int, float),
    "finished": (int, float),
    "versions": (dict,),
    "inputs": (dict,),
    "config": (dict,),
    "seeds": (dict,),
    "outputs": (dict,),
    "results": (dict,),
    "history": (list,),
}


def check_manifest(doc: Any, path: str | Path) -> dict[str, Any]:
    """`doc` when it follows the manifest schema (`SCHEMA`: each documented key of its type,
    every output an object with a string `kind`, every history entry an object, no nesting
    deeper than `MAX_DEPTH`); an `InputError` naming the file and the key otherwise."""
    if not isinstance(doc, dict):
        msg = f"{path}: expected a JSON object, got {type(doc).__name__}"
        raise InputError(msg)
    stack: list[tuple[Any, int]] = [(doc, 1)]
    while stack:  # iteratively: a lying manifest must not exhaust the recursion limit
        value, depth = stack.pop()
        if depth > MAX_DEPTH:
            msg = f"{path}: nested deeper than a manifest can be (more than {MAX_DEPTH} levels)"
            raise InputError(msg)
        if isinstance(value, dict):
            stack.extend((v, depth + 1) for v in value.values())
        elif isinstance(value, list):
            stack.extend((v, depth + 1) for v in value)
    for key, types in SCHEMA.items():
        if key in doc and doc[key] is not None and not isinstance(doc[key], types):
            want = " or ".join(_JSON_NAMES[t] for t in types)
            msg = f"{path}: key {key!r} must be {want}, got {_JSON_NAMES.get(type(doc[key]), type(doc[key]).__name__)}"
            raise InputError(msg)
    for rel, info in (doc.get("outputs") or {}).items():
        if not isinstance(info, dict) or not isinstance(info.get("kind", ""), str):
            msg = f"{path}: key 'outputs.{rel}' must be an object with a string 'kind'"
            raise InputError(msg)
    for k, entry in enumerate(doc.get("history") or []):
        if not isinstance(entry, dict):
            msg = f"{path}: key 'history[{k}]' must be an object"
            raise InputError(msg)
    return doc


_JSON_NAMES = {
    str: "a string",
    list: "an array",
    dict: "an object",
    int: "a number",
    float: "a number",
    bool: "true/false",
    type(None): "null",
}
