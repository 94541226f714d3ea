"""A recording's geometry travels with it: the mount in a range log's `meta` (pure, no files).

Every range log and recording that the workbench writes carries ``meta["mount"] = {"d0", "d1",
"d2"}`` (metres, PAPER §2), ``meta["robot"]`` (the robot's name) and, when known,
``meta["lms"]`` (the scanner's settings). `mount_to_meta` / `mount_from_meta` convert; the
composition root (`workbench.app.rig`) adds ``--robot`` and the default robot.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable, Mapping
from typing import Any

from workbench.errors import WorkbenchError
from workbench.geometry import Mount

__all__ = ["RigError", "mount_from_meta", "mount_to_meta", "resolve_mount", "rig_meta"]

_KEYS = ("d0", "d1", "d2")


class RigError(WorkbenchError, ValueError):
    """A recording's `meta["mount"]` is malformed: the message names the source and the key."""


def mount_to_meta(mount: Mount) -> dict[str, float]:
    """`Mount` -> the JSON table stored as ``meta["mount"]``."""
    return {k: float(getattr(mount, k)) for k in _KEYS}


def mount_from_meta(meta: Mapping[str, Any] | None, *, source: str = "recording") -> Mount | None:
    """The mount a recording's meta carries, or None when it has none.

    Accepts the table itself or its JSON text (MCAP metadata stores strings). A mount that is
    there but malformed is an error naming `source` and the key.
    """
    if not meta or meta.get("mount") is None:
        return None
    raw = meta["mount"]
    if isinstance(raw, str):
        try:
            raw = json.loads(raw)
        except json.JSONDecodeError as err:
            msg = f"{source}: meta key 'mount' is not a JSON table: {err}"
            raise RigError(msg) from err
    if not isinstance(raw, Mapping):
        msg = f"{source}: meta key 'mount' must be a table d0, d1, d2 (m), got {type(raw).__name__}"
        raise RigError(msg)
    unknown = sorted(set(raw) - set(_KEYS))
    if unknown:
        msg = f"{source}: meta key 'mount.{unknown[0]}' is unknown (a mount has d0, d1, d2 in m)"
        raise RigError(msg)
    values = {}
    for k in _KEYS:
        if k not in raw:
            msg = f"{source}: meta key 'mount.{k}' is missing (a mount has d0, d1, d2 in m)"
            raise RigError(msg)
        v = raw[k]
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v):
            msg = f"{source}: meta key 'mount.{k}' must be a finite number of metres, got {v!r}"
            raise RigError(msg)
        values[k] = float(v)
    return Mount(**values)


def rig_meta(robot: Any) -> dict[str, Any]:
    """The meta entries that make a recording carry `robot`'s geometry: ``mount``, ``robot``
    (its name) and ``lms`` (its scanner settings) — `robot` a `RobotConfig` or a `Mount`."""
    if isinstance(robot, Mount):
        return {"mount": mount_to_meta(robot)}
    out: dict[str, Any] = {"mount": mount_to_meta(robot.mount.to_mount()), "robot": robot.name}
    lms = getattr(robot, "lms", None)
    if lms is not None and dataclasses.is_dataclass(lms):
        out["lms"] = dataclasses.asdict(lms)
    return out


def resolve_mount(
    meta: Mapping[str, Any] | None,
    mount: Mount | None = None,
    *,
    source: str = "recording",
    default: Callable[[str], Mount] | None = None,
) -> Mount:
    """`mount` when given (an explicit override), else the meta's, else ``default(source)`` (the
    composition root passes the default robot); with no default, an error naming `source`."""
    if mount is not None:
        return mount
    found = mount_from_meta(meta, source=source)
    if found is not None:
        return found
    if default is None:
        msg = f"{source} has no mount in its meta: pass a robot (--robot ROBOT.toml)"
        raise RigError(msg)
    return default(source)
