"""``sim://configs/scenes/yard.toml?mode=drive&seconds=10&seed=1``: the simulator as a source.

mode survey|drive; survey: plan=TOML; drive: path=TOML, speed, seconds, tilt_deg; both: seed,
layout_seed (the scene's random layout drawn with that seed, `drivers.sim.layout`), scans per
block, via=inprocess|pty, robot=TOML (default the paper's MORCS-1), and any field of the beam
model (``impulse_rate=0.01``). Relative paths that do not exist are looked up among the
shipped configs.
"""

from __future__ import annotations

import contextlib
import dataclasses
from collections.abc import Iterator
from typing import Any

from drivers import acquire
from drivers.robot_config import load_robot_config
from drivers.sim.beam import BeamModel
from drivers.sim.scene import load_scene
from drivers.urlhandler import SourceError
from drivers.urlhandler._query import parse_value
from workbench.resources import resolve_shipped

__all__ = ["open_url"]

_QUERY_KEYS = {
    "mode",
    "seed",
    "layout_seed",
    "seconds",
    "speed",
    "tilt_deg",
    "plan",
    "path",
    "scans",
    "via",
    "robot",
}


@contextlib.contextmanager
def open_url(target: str, query: dict[str, str]) -> Iterator[Iterator[Any]]:
    model_keys = {f.name for f in dataclasses.fields(BeamModel)}
    unknown = sorted(set(query) - _QUERY_KEYS - model_keys)
    if unknown:
        known = ", ".join(sorted(_QUERY_KEYS))
        msg = f"sim://{target}: unknown option {unknown[0]!r} (known: {known} and the beam model's fields)"
        raise SourceError(msg)
    overrides = {k: parse_value(v) for k, v in query.items() if k in model_keys}
    mode = query.get("mode", "drive")
    if mode not in ("survey", "drive"):
        msg = f"sim://{target}: mode must be 'survey' or 'drive', got {mode!r}"
        raise SourceError(msg)
    try:
        seed = int(query.get("seed", 0))
        scans = int(query.get("scans", 1))
        seconds = float(query["seconds"]) if "seconds" in query else None
        speed = float(query["speed"]) if "speed" in query else None
        tilt_deg = float(query["tilt_deg"]) if "tilt_deg" in query else None
        layout_seed = int(query["layout_seed"]) if "layout_seed" in query else None
    except ValueError as err:
        msg = f"sim://{target}: {err}"
        raise SourceError(msg) from err
    scene = load_scene(resolve_shipped(target), seed=layout_seed)
    robot_cfg = load_robot_config(query.get("robot"))
    via = query.get("via", "inprocess")
    if mode == "survey":
        plan_cfg = acquire.load_plan(resolve_shipped(query["plan"])) if "plan" in query else None
        run = acquire.Acquisition.survey(
            scene, plan_cfg, robot=robot_cfg, seed=seed, seconds=seconds, model=overrides
        )
    else:
        path_cfg = (
            acquire.default_path(scene)
            if "path" not in query
            else acquire.load_path(resolve_shipped(query["path"]))
        )
        run = acquire.Acquisition.drive(
            scene,
            path_cfg,
            speed=speed,
            seconds=seconds,
            tilt_deg=tilt_deg,
            robot=robot_cfg,
            seed=seed,
            model=overrides,
        )
    with run.stream(via=via, scans_per_block=scans) as blocks:
        yield blocks
