"""The paper's filter results (PAPER §4) reproduced on synthetic, labelled range images.

Three seeded scenes, ray cast here in numpy against analytic primitives (ground plane, boxes,
a walking cylinder) with the LMS291's 0.5° interlaced beam timing, a beam footprint of five
sub-rays (a footprint straddling a depth edge gives a mixed pixel: "a random value between"
the near and the far surface, PAPER §3.3, uniformly), σ = 1 cm range noise, impulse noise, dropouts and the cm quantum:

1. **Fig. 4** — static robot and target, δ = 1 cm: a box edge exactly in the λ = 2° direction;
   the paper says the DAF removes 98 % of the mixed-pixel readings.
2. **Fig. 5** — the turret panning at 16°/s over boxes on flat ground, δ = 3 cm: isolated
   scattered readings (impulses) are removed.
3. **Dynamic** — a pedestrian walking at 1 m/s, the robot driving at 0.25 m/s: the fraction of
   the pedestrian's valid readings lost without and with the velocity term of eq. (10).

Every filter of the registry is scored on the same data (`workbench.metrics`). If the project's
simulator (`drivers/sim`) provides a source, `simulated_variant()` scores the DAF on it too.

    python experiments/filters_paper.py [--quick] [--seed N] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

HERE = Path(__file__).resolve().parent
REPO = HERE.parent
if str(REPO) not in sys.path:  # run as a script
    sys.path.insert(0, str(REPO))

from drivers.lms2xx.timing import beam_layout  # noqa: E402
from workbench import filters  # noqa: E402
from workbench.geometry import Mount, scan_to_world  # noqa: E402
from workbench.metrics import format_comparison, reading_metrics  # noqa: E402
from workbench.scan import Label, ScanBlock  # noqa: E402

__all__ = [
    "BASELINES",
    "Scene",
    "dynamic_pedestrian",
    "dynamic_scene",
    "fig4_static_mixed",
    "fig5_turret",
    "main",
    "run_all",
    "simulated_variant",
    "static_scene",
    "turret_scene",
]

#: the paper's poll cycle: one scan every 40 ms (its 1/25 s)
PERIOD = 0.04
#: range noise of the synthetic LMS291 (datasheet order, reference/filters.md §2.3)
SIGMA = 0.01
#: half-angle of the beam footprint's sub-rays (rad): about half the 0.5° beam spacing
FOOTPRINT = np.deg2rad(0.12)
#: sub-ray ranges further apart than this make a mixed pixel (m)
EDGE_GAP = 0.05

#: every baseline on the same data (registry defaults, with the ROS speckle filter's max_range
#: lifted to the LMS291's range: its 2 m default would exempt almost every reading)
BASELINES: dict[str, list[dict[str, Any]]] = {
    "cas": [{"method": "cas"}],
    "median": [{"method": "median"}],
    "temporal-median": [{"method": "temporal-median"}],
    "shadow": [{"method": "shadow"}],
    "speckle": [{"method": "speckle", "max_range": 81.9}],
    "sor": [{"method": "sor"}],
    "ror": [{"method": "ror"}],
    "none": [{"method": "none"}],
}


# -- a small analytic ray caster --------------------------------------------------------------------


@dataclass(frozen=True)
class Box:
    """An axis-aligned box, world metres."""

    lo: tuple[float, float, float]
    hi: tuple[float, float, float]
    name: str = "box"
    obstacle: bool = True


@dataclass(frozen=True)
class Walker:
    """A vertical cylinder moving at constant velocity (a pedestrian's body), world metres."""

    start: tuple[float, float]
    velocity: tuple[float, float]
    radius: float = 0.2
    height: float = 1.8
    name: str = "pedestrian"
    obstacle: bool = True


@dataclass(frozen=True)
class Scene:
    """Ground plane z = 0 (id 0) plus objects (ids 1, 2, … in order); ranges beyond
    `max_range` are no return."""

    objects: tuple[Box | Walker, ...] = ()
    ground: bool = True
    max_range: float = 81.9
    names: tuple[str, ...] = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "names", ("ground", *(o.name for o in self.objects)))

    def cast(
        self, origin: np.ndarray, direction: np.ndarray, times: np.ndarray
    ) -> tuple[np.ndarray, np.ndarray]:
        """First hits of rays `origin + ρ·direction` (…, 3) at times (…): (ρ, object id; −1 none)."""
        best = np.full(origin.shape[:-1], np.inf)
        hit = np.full(origin.shape[:-1], -1, dtype=np.int64)
        with np.errstate(divide="ignore", invalid="ignore"):
            if self.ground:
                rho = -origin[..., 2] / direction[..., 2]
                better = (rho > 1e-6) & (rho < best)
                best[better], hit[better] = rho[better], 0
            for k, obj in enumerate(self.objects, start=1):
                rho = (
                    _hit_box(obj, origin, direction)
                    if isinstance(obj, Box)
                    else _hit_walker(obj, origin, direction, times)
                )
                better = rho < best
                best[better], hit[better] = rho[better], k
        far = best > self.max_range
        best[far], hit[far] = np.nan, -1
        return best, hit

    def is_obstacle(self, hit: np.ndarray) -> np.ndarray:
        flags = np.array([False, *(o.obstacle for o in self.objects)])
        return np.where(hit >= 0, flags[np.clip(hit, 0, None)], False)


def _hit_box(box: Box, o: np.ndarray, d: np.ndarray) -> np.ndarray:
    lo, hi = np.asarray(box.lo), np.asarray(box.hi)
    t1, t2 = (lo - o) / d, (hi - o) / d
    near = np.nanmax(np.minimum(t1, t2), axis=-1)
    far = np.nanmin(np.maximum(t1, t2), axis=-1)
    return np.where((far >= near) & (near > 1e-6), near, np.inf)


def _hit_walker(w: Walker, o: np.ndarray, d: np.ndarray, t: np.ndarray) -> np.ndarray:
    cx = w.start[0] + w.velocity[0] * t
    cy = w.start[1] + w.velocity[1] * t
    ox, oy = o[..., 0] - cx, o[..., 1] - cy
    a = d[..., 0] ** 2 + d[..., 1] ** 2
    b = 2 * (ox * d[..., 0] + oy * d[..., 1])
    c = ox**2 + oy**2 - w.radius**2
    disc = b**2 - 4 * a * c
    rho = (-b - np.sqrt(disc)) / (2 * a)
    z = o[..., 2] + rho * d[..., 2]
    ok = (disc >= 0) & (rho > 1e-6) & (z >= 0) & (z <= w.height)
    return np.where(ok, rho, np.inf)


def _rays(template: ScanBlock, mount: Mount, d_angle: float, d_tilt: float):
    """World origins and unit directions of every beam, its angle and tilt nudged (sub-rays)."""
    shifted = template.replace(
        angles=template.angles + d_angle,
        tilt=template.tilt + d_tilt,
        ranges=np.zeros_like(template.ranges),
    )
    origin = scan_to_world(shifted, mount)
    tip = scan_to_world(shifted.replace(ranges=np.ones_like(template.ranges)), mount)
    return origin, tip - origin


def render(
    template: ScanBlock,
    scene: Scene,
    mount: Mount,
    *,
    seed: int,
    sigma: float = SIGMA,
    impulse: float = 0.005,
    dropout: float = 0.005,
    quantum: float = 0.01,
) -> tuple[ScanBlock, np.ndarray, np.ndarray]:
    """Measure `scene` with the scans of `template` (its t, pan, tilt, pose, beam timing).

    Returns the block (ranges, labels), the obstacle mask (valid readings whose true hit is on
    an obstacle) and the id of the object each reading's central sub-ray hit (−1: none).
    """
    gen = np.random.default_rng(seed)
    times = template.beam_times()
    subs = [(0.0, 0.0), (FOOTPRINT, 0.0), (-FOOTPRINT, 0.0), (0.0, FOOTPRINT), (0.0, -FOOTPRINT)]
    ranges, ids = [], []
    for da, dt in subs:
        o, d = _rays(template, mount, da, dt)
        rho, hit = scene.cast(o, d, times)
        ranges.append(rho)
        ids.append(hit)
    sub_rho, sub_id = np.stack(ranges), np.stack(ids)  # (5, n_scans, n_beams)
    centre, centre_id = sub_rho[0], sub_id[0]
    seen = np.isfinite(sub_rho)
    near = np.min(np.where(seen, sub_rho, np.inf), axis=0)
    far = np.max(np.where(seen, sub_rho, -np.inf), axis=0)
    with np.errstate(invalid="ignore"):
        mixed = np.isfinite(centre) & (far - near > EDGE_GAP)
        # a mixed pixel: "a random value between" the near and the far surface (PAPER §3.3)
        mix = np.where(mixed, near + gen.uniform(0.0, 1.0, centre.shape) * (far - near), centre)
    truth = np.where(mixed, mix, centre)
    reading = truth + gen.normal(0.0, sigma, truth.shape)
    labels = np.zeros(truth.shape, np.uint8)
    gap = np.abs(mix[None] - np.where(seen, sub_rho, np.inf))
    labels[mixed & np.all(gap > 3 * sigma, axis=0)] = Label.MIXED
    # a mixed reading within 3σ of one surface is indistinguishable from it: valid, on that one
    nearest = np.argmin(gap, axis=0)
    owner = np.where(mixed, np.take_along_axis(sub_id, nearest[None], 0)[0], centre_id)
    hits = gen.random(truth.shape) < impulse
    reading[hits] = gen.uniform(0.3, 20.0, int(hits.sum()))
    labels[hits & np.isfinite(truth)] = Label.IMPULSE
    drops = (gen.random(truth.shape) < dropout) | ~np.isfinite(truth)
    reading[drops] = np.nan
    labels[drops] = Label.DROPOUT
    if quantum:
        reading = np.round(reading / quantum) * quantum
    reading = np.where(np.isfinite(reading), np.maximum(reading, 0.0), np.nan)
    block = template.replace(ranges=reading, labels=labels)
    obstacle = (labels == Label.VALID) & scene.is_obstacle(owner)
    return block, obstacle, np.where(labels == Label.VALID, owner, -1)


def _template(n_scans: int, *, pan=0.0, tilt=0.0, pose=None, period: float = PERIOD) -> ScanBlock:
    layout = beam_layout(180.0, 0.5)
    t = np.arange(n_scans) * period
    return ScanBlock(
        t=t,
        ranges=np.zeros((n_scans, layout.n_beams)),
        angles=layout.angles,
        pan=np.broadcast_to(np.asarray(pan, float), (n_scans,)).copy(),
        tilt=np.broadcast_to(np.asarray(tilt, float), (n_scans,)).copy(),
        beam_time=layout.beam_time,
        pose=pose,
        meta={"sensor": "synthetic LMS291 (experiments/filters_paper.py)"},
    )


# -- the three scenes ---------------------------------------------------------------------------------


def _room(back: float = 6.0, side: float = 5.0) -> tuple[Box, ...]:
    return (
        Box((back, -side, 0.0), (back + 0.2, side, 2.5), "back wall"),
        Box((-side, side, 0.0), (back, side + 0.2, 2.5), "left wall"),
        Box((-side, -side - 0.2, 0.0), (back, -side, 2.5), "right wall"),
    )


def static_scene(seed: int = 0, *, n_scans: int = 400, sigma: float = SIGMA):
    """Fig. 4: scanner still and level (tilt 0, 0.8 m up); a box whose left edge lies exactly in
    the λ = 2° direction 3 m ahead, walls behind. Returns (block, obstacle_mask, owner)."""
    edge_y = 3.0 * math.tan(math.radians(2.0))
    box = Box((3.0, -1.0, 0.0), (3.4, edge_y, 1.5), "target")
    scene = Scene(objects=(box, *_room()))
    return render(_template(n_scans), scene, Mount(), seed=seed, sigma=sigma)


def turret_scene(seed: int = 0, *, n_scans: int = 190):
    """Fig. 5: robot still, the turret panning at 16°/s (the paper's cap) from −60° at tilt
    −30°, over flat ground with boxes 5–40 cm high and a wall."""
    pan = np.deg2rad(-60.0 + 16.0 * np.arange(n_scans) * PERIOD)
    boxes = (
        Box((1.2, -0.9, 0.0), (1.6, -0.5, 0.05), "box 5 cm"),
        Box((1.6, 0.3, 0.0), (2.0, 0.7, 0.10), "box 10 cm"),
        Box((1.0, 1.0, 0.0), (1.3, 1.4, 0.20), "box 20 cm"),
        Box((2.2, -0.3, 0.0), (2.6, 0.1, 0.40), "box 40 cm"),
        Box((3.5, -4.0, 0.0), (3.7, 4.0, 2.0), "wall"),
    )
    scene = Scene(objects=boxes)
    return render(_template(n_scans, pan=pan, tilt=np.deg2rad(-30.0)), scene, Mount(), seed=seed)


def dynamic_scene(seed: int = 0, *, n_scans: int = 100, v_robot: float = 0.25):
    """The dynamic scene: the robot drives along +x at `v_robot`, scanner level; a pedestrian
    walks at 1 m/s diagonally towards the path; walls around."""
    t = np.arange(n_scans) * PERIOD
    pose = np.zeros((n_scans, 6))
    pose[:, 0] = v_robot * t
    walker = Walker(start=(4.0, 2.2), velocity=(-math.sqrt(0.5), -math.sqrt(0.5)))
    scene = Scene(objects=(walker, *_room(back=9.0, side=4.0)))
    return render(_template(n_scans, pose=pose), scene, Mount(), seed=seed)


# -- scoring -------------------------------------------------------------------------------------------


def _score(block, obstacle, chains: dict[str, list[dict[str, Any]]]) -> dict[str, dict[str, Any]]:
    finite = np.isfinite(block.ranges)
    out = {}
    for name, chain in chains.items():
        keep = filters.apply_chain(block, chain, mount=Mount())
        out[name] = reading_metrics(block.labels, keep, valid_mask=finite, obstacle_mask=obstacle)
        out[name]["_keep"] = keep
    return out


def _public(results: dict[str, dict[str, Any]]) -> dict[str, dict[str, Any]]:
    return {n: {k: v for k, v in m.items() if not k.startswith("_")} for n, m in results.items()}


def fig4_static_mixed(seed: int = 0, *, quick: bool = False) -> dict[str, Any]:
    """Fig. 4: the DAF with δ = 1 cm on a static scene with mixed pixels along λ = 2°."""
    block, obstacle, _ = static_scene(seed, n_scans=120 if quick else 400)
    chains = {"daf δ=1cm": [{"method": "daf", "sigma": 0.01}], **BASELINES}
    results = _score(block, obstacle, chains)
    beam = int(np.argmin(np.abs(block.angles - np.deg2rad(2.0))))
    along = np.isfinite(block.ranges[:, beam])
    daf_keep = results["daf δ=1cm"]["_keep"]
    figures = {
        "mixed_removed": results["daf δ=1cm"]["mixed_removed"],
        "valid_lost": results["daf δ=1cm"]["valid_lost"],
        "n_mixed": results["daf δ=1cm"]["n_mixed"],
        "lambda_2deg_removed": float((~daf_keep[along, beam]).mean()),
        "mixed_beams": sorted({int(j) for j in np.nonzero(block.labels == Label.MIXED)[1]}),
    }
    # sensitivity: the same δ = 1 cm on a quieter sensor (σ = 5 mm, the LMS200's mm-mode figure)
    quiet, quiet_obstacle, _ = static_scene(seed, n_scans=block.n_scans, sigma=0.005)
    q = _score(quiet, quiet_obstacle, {"daf": [{"method": "daf", "sigma": 0.01}]})["daf"]
    figures["noise_5mm_mixed_removed"] = q["mixed_removed"]
    figures["noise_5mm_valid_lost"] = q["valid_lost"]
    return {
        "name": "fig4",
        "claim": "static, δ = 1 cm: the DAF removes ≥ 98 % of the mixed-pixel readings (λ = 2°)",
        "figures": figures,
        "metrics": _public(results),
        "table": format_comparison(_public(results)),
        "scans": block.n_scans,
    }


def fig5_turret(seed: int = 0, *, quick: bool = False) -> dict[str, Any]:
    """Fig. 5: the turret panning at 16°/s; the DAF with δ = 3 cm (and δ = 1 cm for contrast)."""
    block, obstacle, _ = turret_scene(seed, n_scans=90 if quick else 190)
    chains = {
        "daf δ=3cm": [{"method": "daf", "sigma": 0.03}],
        "daf δ=1cm": [{"method": "daf", "sigma": 0.01}],
        **BASELINES,
    }
    results = _score(block, obstacle, chains)
    m = results["daf δ=3cm"]
    figures = {
        k: m[k]
        for k in (
            "impulse_removed",
            "mixed_removed",
            "valid_lost",
            "valid_lost_obstacle",
            "valid_lost_ground",
        )
    }
    figures["valid_lost_delta_1cm"] = results["daf δ=1cm"]["valid_lost"]
    # grazing beams (|λ| > 60°, ground beyond 3 m at 75°+) have neighbours that differ by more
    # than δ; the sector in front is where the map is made
    inner = np.abs(block.angles) <= np.deg2rad(60.0)
    valid = block.labels == Label.VALID
    keep = results["daf δ=3cm"]["_keep"]
    figures["valid_lost_within_60deg"] = float((~keep[:, inner][valid[:, inner]]).mean())
    return {
        "name": "fig5",
        "claim": "turret rotating, δ = 3 cm: isolated scattered readings are removed",
        "figures": figures,
        "metrics": _public(results),
        "table": format_comparison(_public(results)),
        "scans": block.n_scans,
    }


def dynamic_pedestrian(seed: int = 0, *, quick: bool = False) -> dict[str, Any]:
    """A pedestrian at 1 m/s, the robot at 0.25 m/s: the pedestrian's valid readings lost by the
    DAF without the velocity term (δ = σ) and with it (eq. 10), for σ = 1 cm and 3 cm."""
    block, obstacle, owner = dynamic_scene(seed, n_scans=60 if quick else 100)
    walker = owner == 1  # valid readings on the pedestrian
    variants = {
        "daf σ=1cm, no velocity term (δ=1cm)": [{"method": "daf", "sigma": 0.01}],
        "daf σ=1cm + (1.0+0.25 m/s)·40 ms (δ=6cm)": [
            {"method": "daf", "sigma": 0.01, "v_target": 1.0, "v_robot": 0.25}
        ],
        "daf σ=1cm, v_robot from poses": [
            {"method": "daf", "sigma": 0.01, "v_target": 1.0, "v_robot": "pose"}
        ],
        "daf σ=3cm, no velocity term (δ=3cm)": [{"method": "daf", "sigma": 0.03}],
        "daf σ=3cm worked example (δ=8cm)": [
            {"method": "daf", "sigma": 0.03, "v_target": 1.0, "v_robot": 0.25}
        ],
    }
    results = _score(block, obstacle, {**variants, **BASELINES})
    lost = {
        name: float((~m["_keep"][walker]).mean()) if walker.any() else float("nan")
        for name, m in results.items()
    }
    for name, m in results.items():
        m["pedestrian_lost"] = lost[name]
    names = list(variants)
    figures = {
        "pedestrian_readings": int(walker.sum()),
        "pedestrian_lost_without_velocity": lost[names[0]],
        "pedestrian_lost_with_velocity": lost[names[1]],
        "pedestrian_lost_pose_speed": lost[names[2]],
        "pedestrian_lost_sigma3_without": lost[names[3]],
        "pedestrian_lost_sigma3_worked_example": lost[names[4]],
        "impulse_removed_without_velocity": results[names[0]]["impulse_removed"],
        "impulse_removed_with_velocity": results[names[1]]["impulse_removed"],
    }
    rows = [f"{'filter':<44} {'pedestrian lost':>15} {'valid lost':>10} {'impulse removed':>15}"]
    for name, m in results.items():
        rows.append(
            f"{name:<44} {100 * lost[name]:14.2f}% {100 * m['valid_lost']:9.2f}% "
            f"{100 * m['impulse_removed']:14.2f}%"
        )
    return {
        "name": "dynamic",
        "claim": "pedestrian 1 m/s, robot 0.25 m/s: the velocity term keeps the pedestrian",
        "figures": figures,
        "metrics": _public(results),
        "table": "\n".join(rows),
        "scans": block.n_scans,
    }


def simulated_variant(seed: int = 0, *, quick: bool = False) -> dict[str, Any] | None:
    """The filters on the project simulator's labelled yard drive (`drivers/sim`, the paper's
    tilt −45° drive at 0.30 m/s past boxes of 3–40 cm, a ramp, a ditch, a post and a walker),
    with the obstacle split from the simulator's object ids. None (the reason logged) when the
    simulator is not available."""
    import logging

    log = logging.getLogger(__name__)
    try:
        from drivers import acquire

        run = acquire.Acquisition.drive(
            REPO / "configs" / "scenes" / "yard.toml",
            seconds=8.0 if quick else None,
            seed=seed,
            truth_fields=("true_range", "object_id"),
        )
        block = run.run(via="inprocess")
        object_id = run.truth("object_id")
        flags = np.array([False, *(bool(getattr(o, "obstacle", True)) for o in run.scene.objects)])
        obstacle = (object_id >= 1) & flags[np.clip(object_id, 0, len(flags) - 1)]
    except Exception as err:  # the simulator is another part of the project
        log.info("simulated variant skipped: %s", err)
        return None
    if block.labels is None:
        return None
    obstacle &= block.labels == Label.VALID
    chains = {
        "daf δ=1cm": [{"method": "daf", "sigma": 0.01}],
        "daf δ=3cm": [{"method": "daf", "sigma": 0.03}],
        "daf worked example (δ=8cm)": [
            {"method": "daf", "sigma": 0.03, "v_target": 1.0, "v_robot": 0.25}
        ],
        "daf σ=3cm, v_robot from poses": [{"method": "daf", "sigma": 0.03, "v_robot": "pose"}],
        **BASELINES,
    }
    results = _score(block, obstacle, chains)
    keys = (
        "mixed_removed",
        "impulse_removed",
        "valid_lost",
        "valid_lost_obstacle",
        "valid_lost_ground",
    )
    figures = {f"δ=3cm {k}": results["daf δ=3cm"][k] for k in keys}
    figures.update({f"δ=8cm {k}": results["daf worked example (δ=8cm)"][k] for k in keys})
    return {
        "name": "simulated",
        "claim": "the same filters on the simulator's labelled yard drive (tilt −45°, 0.30 m/s)",
        "figures": figures,
        "metrics": _public(results),
        "table": format_comparison(_public(results)),
        "scans": block.n_scans,
    }


def run_all(*, seed: int = 0, quick: bool = False) -> list[dict[str, Any]]:
    """Every study, in the paper's order (the simulated variant when available)."""
    out = [fig4_static_mixed(seed, quick=quick), fig5_turret(seed, quick=quick)]
    out.append(dynamic_pedestrian(seed, quick=quick))
    sim = simulated_variant(seed, quick=quick)
    if sim is not None:
        out.append(sim)
    return out


def _fmt(value: Any) -> str:
    if isinstance(value, float):
        return "—" if not math.isfinite(value) else f"{100 * value:.2f} %"
    return str(value)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--quick", action="store_true", help="fewer scans (a few seconds)")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--json", type=Path, help="write the figures and metrics as JSON")
    args = parser.parse_args(argv)
    studies = run_all(seed=args.seed, quick=args.quick)
    for study in studies:
        print(f"\n== {study['name']}: {study['claim']}  ({study['scans']} scans, seed {args.seed})")
        for key, value in study["figures"].items():
            print(f"   {key:<40} {_fmt(value)}")
        print()
        print(study["table"])
    if args.json:
        args.json.write_text(json.dumps(studies, indent=2, default=float))
    return 0


if __name__ == "__main__":
    sys.exit(main())
