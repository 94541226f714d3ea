"""The planner check before and after the segmentation for avoidance (issue 22), on seeded
random ray-cast scenes and on the demo's yard drive.

Each random scene is the yard's walled ground with 8 boxes of 3–40 cm at random places and
orientations 0.6–1.8 m beside a 10 m straight drive along y = 0 (tilt −45°, 0.25 m/s), and a
10 cm deep ditch; the simulator's beam model (σ = 1 cm, mixed pixels, impulses). Every map is
the default map (`configs/maps/default.toml`) through the DAF of `experiments.maps_groundtruth`,
scored twice by `workbench.metrics`: with its raw eq. (13) memory ("before") and with its
avoidance layer ("after", what the Nav2 export writes): the planner check on the export read
back (0.15 m robot, from the drive's route), strict detection of the obstacles ≥ 5 cm, false
obstacle cells on free ground.

    python -m experiments.planner_scenes [--seeds 0-7] [--yard] [--out runs/planner_scenes]
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

import numpy as np

from experiments.seeds import parse_seeds

REPO = Path(__file__).resolve().parents[1]
YARD = REPO / "configs" / "scenes" / "yard.toml"
HEIGHTS = (0.03, 0.05, 0.06, 0.08, 0.10, 0.12, 0.20, 0.40)
DAF = [{"method": "daf", "sigma": 0.012, "v_target": 1.0, "v_robot": "pose"}]

__all__ = ["main", "random_scene", "score"]


def random_scene(seed: int) -> dict[str, Any]:
    """The scene mapping of seed `seed` (module docstring)."""
    from workbench.schema import read_toml

    gen = np.random.default_rng(seed)
    data = read_toml(YARD)
    walls = [o for o in data["objects"] if o["kind"] == "wall"]
    objects: list[dict[str, Any]] = []
    centres: list[tuple[float, float]] = []
    ditch_x = float(gen.uniform(1.5, 7.5))
    ditch_y = float(gen.choice([-1.0, 1.0]) * gen.uniform(1.3, 1.7))
    centres.append((ditch_x, ditch_y))
    for k, h in enumerate(gen.permutation(HEIGHTS)):
        for _ in range(200):
            x, y = float(gen.uniform(0.8, 8.5)), float(gen.choice([-1, 1]) * gen.uniform(0.6, 1.8))
            if all(
                np.hypot(x - a, (y - b) * (0.5 if a == ditch_x else 1.0)) > 1.0 for a, b in centres
            ):
                break
        centres.append((x, y))
        side = float(gen.uniform(0.3, 0.5))
        objects.append(
            {
                "kind": "box",
                "name": f"box-{round(100 * h)}cm-{k}",
                "center": [x, y],
                "size": [side, float(gen.uniform(0.3, 0.5)), float(h)],
                "yaw_deg": float(gen.uniform(0.0, 90.0)),
                "reflectivity": 0.5,
            }
        )
    objects.append(
        {
            "kind": "ditch",
            "name": "ditch",
            "center": [ditch_x, ditch_y],
            "size": [1.5, 0.4, 0.10],
            "reflectivity": 0.2,
        }
    )
    data = dict(data, name=f"planner-{seed}", objects=objects + walls)
    data["description"] = f"issue 22 planner scene, seed {seed}"
    return data


def score(layers: Any, truth: Any, route: np.ndarray) -> dict[str, Any]:
    """Before (raw memory) and after (avoidance layer): planner check and map scores."""
    from workbench.io.nav2 import exported_occupancy
    from workbench.metrics import map_metrics, planner_metrics

    out = {}
    for name, layer in (("before", "memory"), ("after", "avoidance")):
        occ, doc = exported_occupancy(layers, layer=layer)
        p = planner_metrics(
            occ, truth, origin=doc["origin"][:2], resolution=doc["resolution"], start=route
        )
        m = map_metrics(layers, truth, layer=layer)
        out[name] = {
            "reachable": p["planner_reachable"],
            "counted": p["planner_counted"],
            "blocked": p["planner_blocked"],
            "passable": p["planner_passable"],
            "low": p["planner_low"],
            "strict": m["objects_found_strict"],
            "found": m["objects_found"],
            "seen": m["objects_seen"],
            "false_obstacles": m["false_obstacles"],
            "free_cells": m["free_cells"],
            "height_rmse_m": m["height_rmse_m"],
        }
    return out


def _map(scene: Any, seed: int, *, yard: bool) -> tuple[Any, Any, np.ndarray]:
    from dataclasses import replace

    from scipy import ndimage

    from drivers.acquire import Acquisition
    from experiments.maps_groundtruth import _walker_trail
    from workbench.app.root import build_map
    from workbench.maps.config import MapConfig
    from workbench.metrics import map_truth

    acq = Acquisition.drive(scene, speed=0.25 if not yard else None, tilt_deg=-45.0, seed=seed)
    block = acq.run("inprocess")
    layers = build_map(block, mount=acq.mount, filters=DAF, config=MapConfig())
    truth = map_truth(acq.scene, layers)
    if yard:
        walker, _ = _walker_trail(acq.scene, layers, block.t[::4])
        truth = replace(truth, moving=ndimage.binary_dilation(walker, np.ones((3, 3), bool)))
    return layers, truth, block.pose[:, :2]


def main(argv: list[str] | None = None) -> int:
    from drivers.sim.scene import scene_from_mapping

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="0-7")
    ap.add_argument("--yard", action="store_true", help="also the demo's yard drive (seed 0)")
    ap.add_argument("--out", type=Path, default=REPO / "runs" / "planner_scenes")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    results: dict[str, Any] = {}
    jobs = [(f"scene-{s}", s) for s in parse_seeds(args.seeds)]
    if args.yard:
        jobs.insert(0, ("yard", 0))
    for name, seed in jobs:
        if name == "yard":
            layers, truth, route = _map(YARD, seed, yard=True)
        else:
            scene = scene_from_mapping(random_scene(seed), source=name)
            layers, truth, route = _map(scene, seed, yard=False)
        results[name] = score(layers, truth, route)
        b, a = results[name]["before"], results[name]["after"]
        print(
            f"{name}: reachable before {b['reachable']} after {a['reachable']}; strict "
            f"{b['strict']}/{b['seen']} -> {a['strict']}/{a['seen']}; false cells "
            f"{b['false_obstacles']} -> {a['false_obstacles']} of {a['free_cells']}; bumps "
            f"passable {b['passable']}/{b['low']} -> {a['passable']}/{a['low']}",
            flush=True,
        )
        (args.out / "results.json").write_text(json.dumps(results, indent=2, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
