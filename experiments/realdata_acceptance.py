"""Acceptance on the public data: the real recordings through the command line as a user would
(the mount each range log carries, `map --input` for the airborne PCDs, `register` for the 3DTK
stations); `python -m experiments.realdata --acceptance` (make paper) runs it."""

from __future__ import annotations

import json
import math
from pathlib import Path
from typing import Any

import numpy as np

from experiments.realdata_recordings import DEFAULT_DATA, NEAR_M
from workbench.atomic import write_text_atomic
from workbench.io.manifest import jsonable

# -- acceptance: the real recordings through the command line ------------------------------------
#: one setting for every airborne sample (not tuned per sample): cells of 2 m (the ISPRS point
#: spacing is 1-1.5 m and the float32 UTM northings step by 0.5 m), a 1 m step between
#: neighbouring cells is a non-ground edge (a 27° slope over 2 m stays ground)
AIRBORNE_CELL_M = 2.0
AIRBORNE_THRESHOLD_M = 1.0
ISPRS_SAMPLES = ("samp11", "samp21", "samp41")
CARMEN_CAVEAT = (
    "CARMEN logs are 2D scans (tilt 0) of moving robots, one scan per pose node of a SLAM "
    "graph: no range image of a surface, so they test the importers, the per-beam filters and "
    "the time handling, not the height map or the obstacle memory of the paper."
)


def _cli(args: list[str]) -> None:
    from workbench.app.cli import main as workbench

    code = workbench([str(a) for a in args])
    if code != 0:
        msg = f"workbench {' '.join(map(str, args))} exited with {code}"
        raise RuntimeError(msg)


def _rows(fields: dict[str, np.ndarray]) -> np.ndarray:
    xyz = np.column_stack([np.asarray(fields[a], np.float32) for a in "xyz"])
    return (
        np.ascontiguousarray(xyz)
        .view([("x", np.float32), ("y", np.float32), ("z", np.float32)])
        .ravel()
    )


def score_airborne(
    full: dict[str, np.ndarray], ground: dict[str, np.ndarray], layers: Any
) -> dict[str, Any]:
    """Precision/recall of the map's non-ground (memory ≥ 1) against the labelled bare earth.

    Points: a point is non-ground when it is not in the ground subset; it is predicted
    non-ground when its cell's memory is ≥ 1. Cells: a cell is non-ground when most of its
    points are; predicted as the memory says (cells without a memory value are left out)."""
    is_ground = np.isin(_rows(full), _rows(ground))
    x = np.asarray(full["x"], np.float64)
    y = np.asarray(full["y"], np.float64)
    m = np.floor((x - layers.origin[0]) / layers.cell).astype(np.int64)
    n = np.floor((y - layers.origin[1]) / layers.cell).astype(np.int64)
    mem = layers.layers["memory"]
    inside = (m >= 0) & (m < mem.shape[0]) & (n >= 0) & (n < mem.shape[1])
    cell_mem = np.full(x.size, -1)
    cell_mem[inside] = mem[m[inside], n[inside]]
    known = cell_mem >= 0
    truth = ~is_ground
    pred = cell_mem >= 1

    def pr(t: np.ndarray, p: np.ndarray) -> dict[str, Any]:
        tp = int((t & p).sum())
        fp = int((~t & p).sum())
        fn = int((t & ~p).sum())
        return {
            "precision": tp / (tp + fp) if tp + fp else math.nan,
            "recall": tp / (tp + fn) if tp + fn else math.nan,
            "tp": tp,
            "fp": fp,
            "fn": fn,
        }

    points = pr(truth[known], pred[known])
    flat = m * (mem.shape[1] + 1) + n
    keys, inv = np.unique(flat[known], return_inverse=True)
    share = np.bincount(inv, weights=truth[known].astype(float)) / np.bincount(inv)
    cell_pred = np.zeros(keys.size, bool)
    cell_pred[inv] = pred[known]
    cells = pr(share > 0.5, cell_pred)
    return {
        "points": int(x.size),
        "ground_points": int(is_ground.sum()),
        "points_in_known_cells": int(known.sum()),
        "point_scores": points,
        "cell_scores": cells,
        "cells_scored": int(keys.size),
    }


def acceptance(out: Path, *, data_dir: Path = DEFAULT_DATA) -> dict[str, Any]:
    """The real recordings through the command line, as a user would: the 3DTK scans through
    import → filter → map → export with the mount their range logs carry (and converted back to
    their own x y z), then registered from their .pose guesses; the ISPRS airborne samples
    through `workbench map --input sampNN-utm.pcd` scored against their ground subsets. Writes
    OUT/acceptance.md and OUT/acceptance.json."""
    from drivers.importers import THREEDTK_NO_RETURN_M, threedtk_to_robot
    from workbench.io.cloud_readers import read_cloud
    from workbench.io.manifest import Manifest
    from workbench.io.mapfile import load_map
    from workbench.io.ply import read_ply

    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    data_dir = Path(data_dir)
    report: dict[str, Any] = {"threedtk": [], "isprs": [], "carmen_caveat": CARMEN_CAVEAT}
    uos = sorted((data_dir / "3dtk-nodding-sick").glob("scan*.3d"))
    logs = []
    for path in uos:
        d = out / "3dtk" / path.stem
        d.mkdir(parents=True, exist_ok=True)
        bare = d / f"{path.stem}.3d"  # the points in the scan's own frame (no .pose beside)
        bare.write_bytes(path.read_bytes())
        _cli(["import", "-f", "3dtk", bare, "-o", d / "own.npz"])
        _cli(["convert", d / "own.npz", "-o", d / "own.ply"])
        truth = threedtk_to_robot(np.loadtxt(path))
        truth = truth[np.linalg.norm(truth, axis=1) < THREEDTK_NO_RETURN_M - 5e-4]
        got = read_ply(d / "own.ply")
        err = float(np.abs(np.column_stack([got[a] for a in "xyz"]) - truth).max())
        _cli(["import", "-f", "3dtk", path, "-o", d / "scans.npz"])  # with its .pose
        _cli(["filter", "-i", d / "scans.npz", "-o", d / "filtered.npz", "--method", "daf"])
        _cli(["map", "--input", d / "filtered.npz", "--out", d / "map", "-f", "none"])
        _cli(["export", d / "map", "--out", d / "map" / "height.tif"])
        _cli(["export", d / "filtered.npz", "--out", d / "cloud.pcd", "--pcd-compression", "lzf"])
        manifest = json.loads((d / "map" / "manifest.json").read_text())
        layers = load_map(d / "map" / "map.npz")
        report["threedtk"].append(
            {
                "scan": path.stem,
                "round_trip_max_error_m": err,
                "mount": layers.meta.get("rig", {}).get("mount"),
                "mount_origin": layers.meta.get("rig", {}).get("origin"),
                "points_mapped": manifest["results"]["map"]["points"],
                "cells_known": manifest["results"]["map"]["cells_known"],
                "obstacles": manifest["results"]["map"]["obstacles"],
            }
        )
        logs.append(d / "scans.npz")
    if len(logs) >= 2:
        reg = out / "3dtk" / "registered"
        _cli(["register", *logs, "--out", reg, "--voxel", "0.05", "--min-range", str(NEAR_M)])
        report["threedtk_registration"] = json.loads((reg / "stations.json").read_text())
    for name in ISPRS_SAMPLES:
        src = data_dir / "isprs-terrain" / f"{name}-utm.pcd"
        ground = data_dir / "isprs-terrain" / f"{name}-utm-ground.pcd"
        if not (src.exists() and ground.exists()):
            continue
        d = out / "isprs" / name
        _cli(
            [
                "map",
                "--input",
                src,
                "--out",
                d,
                "--cell",
                AIRBORNE_CELL_M,
                "--threshold",
                AIRBORNE_THRESHOLD_M,
            ]
        )
        _cli(["export", d, "--out", d / "dem.tif"])
        scores = score_airborne(read_cloud(src), read_cloud(ground), load_map(d / "map.npz"))
        report["isprs"].append({"sample": name, **scores})
    report["airborne_setting"] = {
        "cell_m": AIRBORNE_CELL_M,
        "threshold_m": AIRBORNE_THRESHOLD_M,
        "note": "one setting for all samples, not tuned per sample; airborne terrain is outside "
        "the paper's setting (a ground robot's 3 cm cells and 4 cm steps): eq. (12) marks the "
        "edges of buildings and trees, not the inside of a flat roof",
    }
    text = acceptance_markdown(report)
    write_text_atomic(out / "acceptance.md", text)
    write_text_atomic(out / "acceptance.json", json.dumps(jsonable(report), indent=1) + "\n")
    manifest = Manifest(out, "experiments/realdata.py --acceptance", inputs={"data": str(data_dir)})
    manifest.add_output(out / "acceptance.md", "table")
    manifest.add_output(out / "acceptance.json", "table")
    manifest.results["acceptance"] = {
        "threedtk_scans": len(report["threedtk"]),
        "isprs_samples": len(report["isprs"]),
    }
    manifest.write()
    return report


def _pct(v: float) -> str:
    return "n/a" if v is None or not math.isfinite(v) else f"{100 * v:.1f} %"


def acceptance_markdown(report: dict[str, Any]) -> str:
    lines = ["# Real data through the command line", ""]
    if report["threedtk"]:
        lines += [
            "## 3DTK nodding SICK scans: import → filter (daf) → map → export",
            "",
            "| scan | mount (from the range log) | convert vs original x y z | points mapped | known cells | obstacles |",
            "|---|---|---|---|---|---|",
        ]
        for r in report["threedtk"]:
            mnt = r["mount"] or {}
            lines.append(
                f"| {r['scan']} | d0 {mnt.get('d0')} d1 {mnt.get('d1')} d2 {mnt.get('d2')} m "
                f"({r['mount_origin']}) | {1000 * r['round_trip_max_error_m']:.3f} mm max | "
                f"{r['points_mapped']} | {r['cells_known']} | {r['obstacles']} |"
            )
        reg = report.get("threedtk_registration")
        if reg:
            lines += [
                "",
                f"Registration of the scans from their `.pose` guesses ({reg['method']} ICP, "
                f"voxel {reg['voxel_m']} m): overlap RMSE of each scan against the others, "
                "nearest neighbour and point-to-plane, before → after.",
                "",
                "| scan | correction | fitness | NN RMSE | point-to-plane RMSE |",
                "|---|---|---|---|---|",
            ]
            for s in reg["stations"]:
                c = s["correction"]
                lines.append(
                    f"| {s['name']} | {100 * c['translation_m']:.1f} cm, {c['rotation_deg']:.2f}° | "
                    f"{s['fitness']:.3f} | {1000 * s['rmse_before_m']:.1f} → "
                    f"{1000 * s['rmse_after_m']:.1f} mm | {1000 * s['plane_rmse_before_m']:.1f} → "
                    f"{1000 * s['plane_rmse_after_m']:.1f} mm |"
                )
    if report["isprs"]:
        st = report["airborne_setting"]
        lines += [
            "",
            "## ISPRS airborne samples: `workbench map --input sampNN-utm.pcd`",
            "",
            f"Cells {st['cell_m']} m, threshold {st['threshold_m']} m: {st['note']}. "
            "Non-ground = the full sample minus its labelled ground subset.",
            "",
            "| sample | points | ground | non-ground precision (points) | recall (points) | precision (cells) | recall (cells) |",
            "|---|---|---|---|---|---|---|",
        ]
        for r in report["isprs"]:
            p, c = r["point_scores"], r["cell_scores"]
            lines.append(
                f"| {r['sample']} | {r['points']} | {r['ground_points']} | {_pct(p['precision'])} | "
                f"{_pct(p['recall'])} | {_pct(c['precision'])} | {_pct(c['recall'])} |"
            )
    lines += ["", "## CARMEN logs", "", report["carmen_caveat"], ""]
    return "\n".join(lines)
