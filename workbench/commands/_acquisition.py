"""Shared by `workbench survey`, `workbench drive` and `workbench demo`: run an acquisition with
a progress bar and write its run directory (range log, cloud, ground truth, manifest)."""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

#: what a run directory holds (README: "Simulator, scenes, turret and acquisition")
OUTPUTS = {
    "scans.npz": "range log: ranges, codes, labels (0 valid, 1 mixed, 2 impulse, 3 dropout), "
    "per-beam times, turret encoder angles, odometry poses",
    "cloud.ply": "world points with time range angle pan tilt beam scan label keep",
    "ground_truth.npz": "true height field, obstacle cells (+1/-1), object ids on a 0.03 m grid "
    "over the observed area; true ranges and poses per scan",
    "manifest.json": "inputs, config, versions, seeds, outputs (sha256), results",
}


def add_common_arguments(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--scene",
        type=Path,
        default=None,
        help="scene TOML (default configs/scenes/yard.toml)",
    )
    p.add_argument(
        "--via",
        choices=("pty", "inprocess"),
        default="pty",
        help="pty: the virtual LMS291 on a pseudo-terminal read by the real client (default); "
        "inprocess: the same simulator called directly (faster, identical data)",
    )
    p.add_argument(
        "--port",
        default=None,
        metavar="URL",
        help="a real LMS2xx instead of the simulator (lms:///dev/ttyUSB0?baud=500000, "
        "lms+socket://host:port); the turret is the virtual one (no labels, no ground truth)",
    )
    p.add_argument("--seed", type=int, default=0, help="simulator seed (0)")
    p.add_argument(
        "--lidar",
        action="append",
        default=[],
        metavar="KEY=VALUE",
        help="override a beam-model knob (repeatable), e.g. impulse_rate=0.01, mixed_prob=0.5, "
        "footprint_scale=2, dropout_rate=0.02, units=mm",
    )
    p.add_argument("--robot", type=Path, default=None, help="robot TOML (default morcs1)")
    p.add_argument("--out", "-o", type=Path, required=True, help="run directory to write")


def lidar_overrides(items: list[str]) -> dict[str, Any]:
    """`--lidar KEY=VALUE` options as a dict (validated later against BeamModel)."""
    from drivers.sim.source import parse_value
    from workbench.cli import CommandError

    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            msg = f"--lidar expects KEY=VALUE, got {item!r}"
            raise CommandError(msg)
        out[key.strip()] = parse_value(value.strip())
    return out


def default_scene() -> Path:
    from workbench.config import CONFIG_DIR

    return CONFIG_DIR / "scenes" / "yard.toml"


def _save_npz_atomic(path: Path, arrays: dict[str, Any]) -> Path:
    import numpy as np

    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=".tmp", dir=path.parent)
    try:
        with os.fdopen(fd, "wb") as fh:
            np.savez_compressed(fh, **arrays)
        umask = os.umask(0)
        os.umask(umask)
        os.chmod(tmp, 0o666 & ~umask)  # mkstemp makes 0600; run outputs are for sharing
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise
    return path


def acquire_and_write(
    acq: Any,
    out_dir: Path,
    *,
    command: str,
    via: str,
    inputs: dict[str, str],
    quiet: bool = False,
) -> dict[str, Any]:
    """Run `acq` (a `drivers.acquire.Acquisition`) via `via`, write the run directory, return
    the results recorded in the manifest."""
    import numpy as np
    from tqdm import tqdm

    from drivers.acquire import observed_ground_truth
    from workbench.cloud import block_to_cloud
    from workbench.io import save_range_log, write_ply
    from workbench.manifest import Manifest
    from workbench.scan import LABEL_NAMES

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    sim = via in ("pty", "inprocess")
    bar = tqdm(
        total=acq.n_scans,
        unit="scan",
        desc=f"{command} ({via})",
        file=sys.stderr,
        disable=quiet,
        leave=False,
    )
    start = time.perf_counter()
    try:
        block = acq.run(via, progress=bar.update)
    finally:
        bar.close()
    elapsed = time.perf_counter() - start
    block = block.replace(meta={**block.meta, "via": via, "command": command})
    manifest = Manifest(
        out_dir,
        command,
        inputs=inputs,
        config=acq.config_dict(),
        seeds={"simulator": acq.seed},
    )
    scans = save_range_log(out_dir / "scans.npz", block)
    manifest.add_output(scans, "range-log")
    fields = block_to_cloud(block, acq.mount)
    cloud = write_ply(
        out_dir / "cloud.ply",
        fields,
        comments=(f"workbench {command}: scene {acq.scene.name}, seed {acq.seed}, via {via}",),
    )
    manifest.add_output(cloud, "cloud", points=int(fields["x"].size))
    results: dict[str, Any] = {
        "scans": block.n_scans,
        "beams": block.n_beams,
        "readings": int(block.ranges.size),
        "points": int(fields["x"].size),
        "data_seconds": round(block.n_scans * acq.layout.scan_period, 4),
        "wall_seconds": round(elapsed, 3),
        "realtime_ratio": round(block.n_scans * acq.layout.scan_period / max(elapsed, 1e-9), 2),
        "via": via,
    }
    if sim and block.labels is not None:
        counts = np.bincount(block.labels.ravel(), minlength=5)
        results["labels"] = {LABEL_NAMES[k]: int(v) for k, v in enumerate(counts)}
        truth = observed_ground_truth(acq.scene, block, acq.mount)
        truth["t"] = block.t
        truth["true_pose"] = acq.true_poses(block.t)
        truth["true_ranges"] = acq.true_ranges.astype(np.float32)
        gt = _save_npz_atomic(out_dir / "ground_truth.npz", truth)
        manifest.add_output(
            gt,
            "ground-truth",
            shape=list(truth["heights"].shape),
            cell=float(truth["cell"]),
            origin=[float(v) for v in truth["origin"]],
        )
        results["ground_truth"] = {
            "shape": list(truth["heights"].shape),
            "obstacle_cells": int((truth["obstacle"] == 1).sum()),
            "negative_cells": int((truth["obstacle"] == -1).sum()),
        }
    manifest.results.update({command: results})
    manifest.write()
    return results


def print_summary(out_dir: Path, results: dict[str, Any]) -> None:
    labels = results.get("labels")
    label_text = ""
    if labels:
        total = max(1, sum(labels.values()))
        label_text = ", ".join(f"{k} {100 * v / total:.2f}%" for k, v in labels.items() if v)
    print(
        f"{out_dir}: {results['scans']} scans x {results['beams']} beams, "
        f"{results['points']:,} points, {results['data_seconds']:.1f} s of data in "
        f"{results['wall_seconds']:.1f} s ({results['realtime_ratio']:.1f}x real time, "
        f"{results['via']})"
    )
    if label_text:
        print(f"  labels: {label_text}")
    for name in OUTPUTS:
        if (Path(out_dir) / name).exists():
            print(f"  {name}")
