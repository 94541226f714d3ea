"""A recording's geometry travels with it: the mount (and sensor settings) in a range log's `meta`.

Every range log and recording that the workbench writes carries ``meta["mount"] = {"d0", "d1",
"d2"}`` (metres, PAPER §2), ``meta["robot"]`` (the robot's name) and, when known,
``meta["lms"]`` (the scanner's settings). Every command that turns readings into points
(convert, filter, map, export, render, view, register) takes the mount from there; ``--robot``
overrides it explicitly; a log without a mount gets the default robot
(`configs/robot/morcs1.toml`) with a one-line notice.

The meta helpers (`mount_to_meta`, `mount_from_meta`) are the core's `workbench.mount`; the
root-side helpers here (`resolve_rig`, `default_mount`) read robot configs.
"""

from __future__ import annotations

import logging
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from workbench import mount as _meta
from workbench.geometry import Mount
from workbench.mount import RigError, mount_from_meta, mount_to_meta

__all__ = ["Rig", "default_mount", "resolve_mount", "resolve_rig", "robot_mount"]

log = logging.getLogger(__name__)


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


def _default_robot_path() -> Path:
    from workbench.resources import CONFIG_DIR

    return CONFIG_DIR / "robot" / "morcs1.toml"


def default_mount(source: str = "recording") -> Mount:
    """The default robot's mount, with the one-line notice that `source` carries none."""
    from workbench.app.config import load_robot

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
    return _meta.resolve_mount(meta, mount, source=source, default=default_mount)


def resolve_rig(
    meta: Mapping[str, Any] | None,
    robot: str | Path | None = None,
    *,
    source: str = "recording",
) -> Rig:
    """The rig for one input: ``--robot`` (`robot`, a TOML path) overrides; else the mount in
    `meta`; else the default robot with a one-line notice."""
    from workbench.app.config import load_robot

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


def robot_mount(robot: str | Path | None) -> Mount | None:
    """The mount of ``--robot ROBOT.toml``, or None when the option is not given (then each
    input's own mount counts, else the default robot's)."""
    if robot is None:
        return None
    from workbench.app.config import load_robot

    return load_robot(robot).mount.to_mount()
