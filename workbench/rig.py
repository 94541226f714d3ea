"""A recording's geometry travels with it: the mount (and sensor settings) in a range log's `meta`.

Every range log and recording that the workbench writes carries ``meta["mount"] = {"d0", "d1",
"d2"}`` (metres, PAPER §2), ``meta["robot"]`` (the robot's name) and, when known,
``meta["lms"]`` (the scanner's settings). Every command that turns readings into points
(convert, filter, map, export, render, view, register) takes the mount from there; ``--robot``
overrides it explicitly; a log without a mount gets the default robot
(`configs/robot/morcs1.toml`) with a one-line notice.

The root-side helpers here (`resolve_rig`, `default_mount`) read robot configs; the meta
helpers (`mount_to_meta`, `mount_from_meta`) are pure.
"""

from __future__ import annotations

import dataclasses
import json
import logging
import math
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from workbench.geometry import Mount

__all__ = [
    "Rig",
    "RigError",
    "default_mount",
    "mount_from_meta",
    "mount_to_meta",
    "resolve_mount",
    "resolve_rig",
    "rig_meta",
]

log = logging.getLogger(__name__)

_KEYS = ("d0", "d1", "d2")


class RigError(ValueError):
    """A recording's `meta["mount"]` is malformed: the message names the source and the key."""


@dataclass(frozen=True)
class Rig:
    """The geometry a command uses for one input.

    mount : the scanner's mount; name : the robot's name ("recording" when only the meta's mount
    is known); origin : where it came from — ``"--robot PATH"``, ``"recording"`` or
    ``"default PATH"`` (no mount in the input).
    """

    mount: Mount
    name: str
    origin: str

    def as_dict(self) -> dict[str, Any]:
        return {"mount": mount_to_meta(self.mount), "robot": self.name, "origin": self.origin}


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


def _default_robot_path() -> Path:
    from workbench.config import CONFIG_DIR

    return CONFIG_DIR / "robot" / "morcs1.toml"


def default_mount(source: str = "recording") -> Mount:
    """The default robot's mount, with the one-line notice that `source` carries none."""
    from workbench.config import load_robot

    robot = load_robot()
    mount = robot.mount.to_mount()
    log.warning(
        "%s has no mount in its meta: using the default robot %s (%s: d0 %g, d1 %g, d2 %g m); "
        "pass --robot to choose",
        source,
        robot.name,
        _default_robot_path().name,
        mount.d0,
        mount.d1,
        mount.d2,
    )
    return mount


def resolve_mount(
    meta: Mapping[str, Any] | None, mount: Mount | None = None, *, source: str = "recording"
) -> Mount:
    """`mount` when given (an explicit override), else the meta's, else the default (notice)."""
    if mount is not None:
        return mount
    found = mount_from_meta(meta, source=source)
    return found if found is not None else default_mount(source)


def resolve_rig(
    meta: Mapping[str, Any] | None,
    robot: str | Path | None = None,
    *,
    source: str = "recording",
) -> Rig:
    """The rig for one input: ``--robot`` (`robot`, a TOML path) overrides; else the mount in
    `meta`; else the default robot with a one-line notice."""
    from workbench.config import load_robot

    if robot is not None:
        cfg = load_robot(robot)
        mount = cfg.mount.to_mount()
        found = None
        try:
            found = mount_from_meta(meta, source=source)
        except RigError:
            found = None
        if found is not None and found != mount:
            log.info("%s: --robot %s overrides the recording's mount %s", source, robot, found)
        return Rig(mount, cfg.name, f"--robot {robot}")
    found = mount_from_meta(meta, source=source)
    if found is not None:
        name = str(meta.get("robot") or "recording") if meta else "recording"
        return Rig(found, name, "recording")
    mount = default_mount(source)
    return Rig(mount, load_robot().name, f"default {_default_robot_path()}")
