"""Shared by `workbench survey`, `workbench drive` and `workbench demo`: run an acquisition with
a progress bar and write its run directory (range log, cloud, ground truth, manifest), optionally
mapping it live (`LiveMap`: every block into a `workbench.app.root.MapPipeline` as it arrives)."""

from __future__ import annotations

import argparse
import math
import time
from pathlib import Path
from typing import Any

#: what a run directory holds (docs/simulator.md)
OUTPUTS = {
    "scans.npz": "range log: ranges, codes, labels (0 valid, 1 mixed, 2 impulse, 3 dropout), "
    "per-beam times, turret encoder angles, odometry poses",
    "cloud.ply": "world points with time range angle pan tilt beam scan label keep",
    "ground_truth.npz": "true height field, obstacle cells (+1/-1), object ids on a 0.03 m grid "
    "over the observed area; true ranges and poses per scan",
    "map.npz": "live map (drive): height, height_smoothed, gradient, memory, hits, last_hit, "
    "unknown (workbench-map/1)",
    "obstacles.json": "live map (drive): the segmented obstacles",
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
    from workbench.io.rundirs import add_force_argument

    add_force_argument(p, what="a run directory of the same command")


def lidar_overrides(items: list[str]) -> dict[str, Any]:
    """`--lidar KEY=VALUE` options as a dict (validated later against BeamModel)."""
    from drivers.sim.simulated import parse_value
    from workbench.app.commands import CommandError

    out = {}
    for item in items:
        key, sep, value = item.partition("=")
        if not sep or not key.strip():
            msg = f"--lidar expects KEY=VALUE, got {item!r}"
            raise CommandError(msg)
        out[key.strip()] = parse_value(value.strip())
    return out


def default_scene() -> Path:
    from workbench.resources import CONFIG_DIR

    return CONFIG_DIR / "scenes" / "yard.toml"


def add_map_arguments(p: argparse.ArgumentParser) -> None:
    """`--filter/--filters`, `--map-config`, `--no-map`: the live map of an acquisition."""
    group = p.add_mutually_exclusive_group()
    group.add_argument(
        "--filter",
        "-f",
        default=None,
        metavar="NAME",
        help="filter of the live map with its default parameters; 'none' maps every reading "
        "(default: the DAF in motion, configs/filters/daf-pose-sigma-table.toml)",
    )
    group.add_argument(
        "--filters", type=Path, metavar="TOML", help="filter chain of the live map: [[filters]]"
    )
    p.add_argument(
        "--map-config",
        type=Path,
        default=None,
        metavar="TOML",
        help="map config of the live map (default configs/maps/default.toml)",
    )
    p.add_argument(
        "--no-map",
        action="store_true",
        help="no live map (no DIR/map.npz, DIR/obstacles.json)",
    )


class LiveMap:
    """The command-line side of a live map (a `workbench.maps.MapPipeline`, which builds it): the
    map config and chain from the flags, `push` every block as it arrives, the progress bar's
    counts, and DIR/map.npz and DIR/obstacles.json at the end (the writers of `workbench map`, so
    `workbench map --input DIR/scans.npz` with the same filter gives the same layers).

    Parameters
    ----------
    robot : RobotConfig — the mount for the per-beam geometry.
    config : path of a map config TOML, or None (the defaults).
    filter_name : one filter with its default parameters (default ``daf``), or
    filters_path : a filter chain TOML (``[[filters]]``); wins over `filter_name`.
    """

    #: seconds of wall time between two segmentations for the progress bar
    SEGMENT_EVERY = 1.0

    def __init__(
        self,
        robot: Any,
        config: Path | None = None,
        *,
        filter_name: str | None = None,
        filters_path: Path | None = None,
    ) -> None:
        from workbench.app.commands import CommandError
        from workbench.maps import MapPipeline, load_map_config

        self.robot = robot
        self.config_path = config
        self.config = load_map_config(config)
        from workbench.filters.chainfiles import chosen_chain

        chain = chosen_chain(filter_name, filters_path)
        try:
            self.pipe = MapPipeline(robot, self.config, chain)
        except ValueError as err:
            raise CommandError(str(err)) from err
        self.seconds = 0.0
        self.obstacles = 0
        self.summary: dict[str, Any] | None = None
        self.paths: tuple[Path, Path] | None = None
        self._segmented_at = -math.inf

    def push(self, block: Any) -> None:
        start = time.perf_counter()
        self.pipe.push(block)
        self.seconds += time.perf_counter() - start

    def obstacle_cells(self) -> int:
        """Cells whose memory (eq. 13) is at least the obstacle threshold, now."""
        import numpy as np

        memory = self.pipe.memory.grid.data["memory"]
        return int(np.count_nonzero(memory >= self.config.obstacles.min_memory))

    def postfix(self) -> dict[str, int]:
        """What the progress bar shows: obstacle cells (every block) and segmented obstacles
        (at most every SEGMENT_EVERY s of wall time: a labelling of the memory)."""
        now = time.perf_counter()
        if now - self._segmented_at >= self.SEGMENT_EVERY:
            self._segmented_at = now
            self.obstacles = self._count_obstacles()
        return {"obstacles": self.obstacles, "obstacle_cells": self.obstacle_cells()}

    def _count_obstacles(self) -> int:
        import numpy as np
        from scipy import ndimage

        total = 0
        for bounds in self.pipe.height_map.regions():  # never one box over far-apart patches
            obst = self.pipe.memory.values(bounds) >= self.config.obstacles.min_memory
            eight = self.config.obstacles.connectivity == 8
            labels, count = ndimage.label(obst, structure=np.ones((3, 3)) if eight else None)
            if count == 0 or self.config.obstacles.min_cells <= 1:
                total += int(count)
                continue
            sizes = np.bincount(labels.ravel())[1:]
            total += int((sizes >= self.config.obstacles.min_cells).sum())
        return total

    def write(self, out_dir: Path, manifest: Any, *, source: str) -> dict[str, Any]:
        """Finish the map, write DIR/map.npz and DIR/obstacles.json, record them in `manifest`
        and return the summary (also put in ``manifest.results["map"]``)."""
        from workbench.io.mapfile import save_map
        from workbench.io.obstacles import write_obstacles_json
        from workbench.maps import DROP_COUNTS, map_counts

        start = time.perf_counter()
        layers = self.pipe.finish()
        self.seconds += time.perf_counter() - start
        stats = self.pipe.stats
        layers.meta.update({"input": source, "robot": self.robot.name, "live": True})
        map_path = save_map(Path(out_dir) / "map.npz", layers)
        obstacles_path = write_obstacles_json(Path(out_dir) / "obstacles.json", layers)
        manifest.add_output(map_path, "height map (workbench-map/1 .npz)")
        manifest.add_output(obstacles_path, "obstacle list (JSON)")
        manifest.config["map"] = {
            "config": self.config.to_dict(),
            "config_file": None if self.config_path is None else str(self.config_path),
            "filters": layers.meta.get("filters"),
        }
        summary = {
            "live": True,
            "filters": " + ".join(f.get("method", "?") for f in layers.meta.get("filters", []))
            or "none",
            "scans": stats.scans_mapped,
            "points": stats.points,
            "ticks": stats.ticks,
            **map_counts(layers, self.config.obstacles.min_memory),
            "dropped": {name: getattr(stats, name) for name in DROP_COUNTS},
            "seconds": round(self.seconds, 3),
            "scans_per_s": round(stats.scans_mapped / self.seconds, 1) if self.seconds else None,
        }
        manifest.results["map"] = summary
        self.summary, self.paths = summary, (map_path, obstacles_path)
        return summary


def _save_npz_atomic(path: Path, arrays: dict[str, Any]) -> Path:
    import numpy as np

    from workbench.atomic import atomic_path

    with atomic_path(path) as tmp, tmp.open("wb") as fh:
        np.savez_compressed(fh, **arrays)
    return path


def acquire_and_write(
    acq: Any,
    out_dir: Path,
    *,
    command: str,
    via: str,
    inputs: dict[str, str],
    quiet: bool = False,
    live_map: LiveMap | None = None,
    publisher: Any = None,
    force: bool = False,
) -> dict[str, Any]:
    """Run `acq` (a `drivers.acquire.Acquisition`) via `via`, write the run directory, return
    the results recorded in the manifest.

    With `live_map`, every block the acquisition yields is mapped as it arrives (the bar shows
    the obstacles so far); DIR/map.npz and DIR/obstacles.json are written at the end and the
    map's summary is ``manifest.results["map"]`` (and `live_map.summary`). A `publisher`
    (`workbench.app.commands._foxglove.RunPublisher`, --live) gets every block after the map and
    the finished map at the end.

    An existing non-empty `out_dir` is refused before the acquisition starts unless `force`
    (and then only a run of the same `command`: a drive never replaces a survey's scans); the
    directory is written beside it and renamed into place at the end (`workbench.io.rundirs`)."""
    from workbench.io.rundirs import run_directory

    with run_directory(out_dir, command=command, force=force) as stage:
        return _acquire_and_write(
            acq,
            stage,
            command=command,
            via=via,
            inputs=inputs,
            quiet=quiet,
            live_map=live_map,
            publisher=publisher,
        )


def _acquire_and_write(
    acq: Any,
    out_dir: Path,
    *,
    command: str,
    via: str,
    inputs: dict[str, str],
    quiet: bool = False,
    live_map: LiveMap | None = None,
    publisher: Any = None,
) -> dict[str, Any]:
    import numpy as np

    from drivers.acquire import observed_ground_truth
    from workbench.cloud import block_to_cloud
    from workbench.io import progress, write_ply
    from workbench.io.manifest import Manifest
    from workbench.rangelog import save_range_log
    from workbench.scan import LABEL_NAMES

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    sim = via in ("pty", "inprocess")
    bar = progress.bar(
        total=acq.n_scans, unit="scan", desc=f"{command} ({via})", disable=quiet, leave=False
    )
    on_block = None
    if live_map is not None or publisher is not None:

        def on_block(blk: Any) -> None:
            if live_map is not None:
                live_map.push(blk)
                if not quiet:
                    bar.set_postfix(live_map.postfix(), refresh=False)
            if publisher is not None:
                publisher.push(blk)

    from workbench.app.kernels import prepare

    # compiled (or loaded) before the first telegram: no scan waits for a compile
    mapping = live_map is not None
    kernel_seconds = prepare(maps=mapping, filters=mapping, lms2xx=via != "inprocess")
    start = time.perf_counter()
    try:
        block = acq.run(via, on_block=on_block, progress=bar.update)
    finally:
        bar.close()
    elapsed = time.perf_counter() - start
    from workbench.mount import rig_meta

    meta = {**block.meta, **rig_meta(acq.robot_config), "via": via, "command": command}
    block = block.replace(meta=meta)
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
        "kernel_seconds": None if kernel_seconds is None else round(kernel_seconds, 3),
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
    if live_map is not None:
        live_map.write(out_dir, manifest, source=f"live {command} ({via})")
        if publisher is not None:
            publisher.finish(live_map.pipe.finish())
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


def print_map_summary(live_map: LiveMap) -> None:
    """The live map's line: cells, obstacles, filters and the pipeline's own time."""
    summary = live_map.summary
    if summary is None:
        return
    n_x, n_y = summary["cells"]
    names = summary["filters"]
    rate = summary["scans_per_s"]
    print(
        f"  live map ({names}): {n_x} x {n_y} cells, {summary['cells_known']} known, "
        f"{summary['obstacle_cells']} obstacle cells, {summary['obstacles']} obstacles; "
        f"{summary['scans']} scans mapped in {summary['seconds']:.2f} s"
        + (f" ({rate:,.0f} scans/s)" if rate else "")
    )
