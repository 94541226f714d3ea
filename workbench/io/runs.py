"""What a run directory holds (range log, cloud, map, ground truth, manifest), and the export
bundle: every planner/GIS/3D format that fits the run, written in one go.
"""

from __future__ import annotations

import logging
import zipfile
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from workbench.errors import MissingFileError

__all__ = ["BUNDLE", "RunContents", "export_bundle", "find_run"]

log = logging.getLogger(__name__)

#: the export bundle: (file name inside the export folder, format, options)
BUNDLE: tuple[tuple[str, str, dict[str, Any]], ...] = (
    ("cloud.ply", "ply", {}),
    ("cloud.pcd", "pcd", {}),
    ("cloud.las", "las", {}),
    ("height.tif", "geotiff", {"layer_names": ("height", "height_smoothed", "memory")}),
    ("height.asc", "asc", {}),
    ("height16.png", "png16", {}),
    ("height.png", "height-png", {}),
    ("obstacles.png", "obstacles-png", {}),
    ("nav2/obstacles.yaml", "nav2", {}),
    ("nav2/memory_raw.yaml", "nav2-raw", {}),
    ("nav2/memory_scale.yaml", "nav2-scale", {}),
    ("obstacles.json", "obstacles-json", {}),
    ("obstacles.geojson", "geojson", {}),
    ("obstacles.gpkg", "gpkg", {}),
    ("terrain.ply", "mesh-ply", {}),
    ("terrain.glb", "glb", {}),
    ("terrain.obj", "obj", {}),
    ("terrain.stl", "stl", {}),
)


@dataclass
class RunContents:
    """The files of a run directory that the outputs build on (None where absent)."""

    run_dir: Path
    manifest: dict[str, Any] = field(default_factory=dict)
    range_log: Path | None = None
    cloud: Path | None = None
    map: Path | None = None
    ground_truth: Path | None = None
    _cache: dict[str, Any] = field(default_factory=dict, repr=False)

    def load_block(self) -> Any:
        from workbench.rangelog import load_range_log

        if self.range_log is None:
            return None
        if "block" not in self._cache:
            self._cache["block"] = load_range_log(self.range_log)
        return self._cache["block"]

    def time_origin(self) -> float | None:
        """Unix seconds of scan time 0 (the run's start minus its first scan time), None when
        the run has no wall-clock start: what makes LAS times adjusted standard GPS time."""
        started = self.manifest.get("started")
        if started is None:
            return None
        t0 = float(self.load_block().t[0]) if self.range_log is not None else 0.0
        return float(started) - t0

    def load_map(self) -> Any:
        from workbench.io.mapfile import load_map

        if self.map is None:
            return None
        if "map" not in self._cache:
            self._cache["map"] = load_map(self.map)
        return self._cache["map"]

    def load_cloud(
        self, mount: Any = None, default_mount: Any = None
    ) -> dict[str, np.ndarray] | None:
        """The run's cloud (cloud.ply, else built from the range log with `mount`, else the
        log's own, else ``default_mount(source)``), with the obstacle-map `class` and `obstacle`
        fields when the run has a map."""
        if "cloud" in self._cache:
            return self._cache["cloud"]
        cloud = None
        if self.cloud is not None:
            from workbench.io.ply import read_ply

            cloud = read_ply(self.cloud)
        elif self.range_log is not None:
            from workbench.cloud import block_to_cloud
            from workbench.mount import resolve_mount

            block = self.load_block()
            mount = resolve_mount(
                block.meta, mount, source=str(self.range_log), default=default_mount
            )
            cloud = block_to_cloud(block, mount)
        layers = self.load_map()
        if cloud is not None and layers is not None and "memory" in layers.layers:
            from workbench.io.clouds import classify_points

            cloud = dict(cloud)
            cloud["class"], cloud["obstacle"] = classify_points(cloud, layers)
        self._cache["cloud"] = cloud
        return cloud


def _npz_keys(path: Path) -> set[str]:
    try:
        with np.load(path, allow_pickle=False) as npz:
            return set(npz.files)
    except (OSError, ValueError, EOFError, zipfile.BadZipFile):
        return set()


def find_run(run_dir: str | Path) -> RunContents:
    """Look into `run_dir`: manifest.json, the range log (scans.npz or any `.npz` with `ranges`),
    the cloud (cloud.ply), the map (an output of kind "map", map.npz, or any `.npz` with map
    layers) and ground_truth.npz."""
    run_dir = Path(run_dir)
    if not run_dir.is_dir():
        msg = f"{run_dir}: not a run directory"
        raise MissingFileError(msg)
    manifest: dict[str, Any] = {}
    if (run_dir / "manifest.json").exists():
        from workbench.io.manifest import load_manifest

        manifest = load_manifest(run_dir)  # the documented schema only (InputError otherwise)
    run = RunContents(run_dir=run_dir, manifest=manifest)
    outputs = manifest.get("outputs", {})
    by_kind: dict[str, list[Path]] = {}
    for rel, info in sorted(outputs.items()):
        p = run_dir / rel
        if p.exists():
            by_kind.setdefault(str(info.get("kind", "")), []).append(p)
    if (run_dir / "scans.npz").exists():
        run.range_log = run_dir / "scans.npz"
    if (run_dir / "cloud.ply").exists():
        run.cloud = run_dir / "cloud.ply"
    if (run_dir / "ground_truth.npz").exists():
        run.ground_truth = run_dir / "ground_truth.npz"
    for p in by_kind.get("map", []):
        if p.suffix == ".npz":
            run.map = p
            break
    if run.map is None and (run_dir / "map.npz").exists():
        run.map = run_dir / "map.npz"
    for p in sorted(run_dir.glob("*.npz")):
        if p.name in ("ground_truth.npz",):
            continue
        keys = _npz_keys(p)
        if run.map is None and "layer_height" in keys:
            run.map = p
        if run.range_log is None and "ranges" in keys:
            run.range_log = p
    return run


def export_bundle(
    run_dir: str | Path,
    out_dir: str | Path | None = None,
    *,
    mount: Any = None,
    default_mount: Any = None,
    georef: Any = None,
) -> list[Any]:
    """Write every format of `BUNDLE` that the run can give into `out_dir` (default
    RUN_DIR/exports). Cloud formats need a cloud or range log, the others a map. Returns the
    `Exported` records; formats without their input are skipped (and logged).

    `georef` (`workbench.io.georef.Georef`) places every GIS output — GeoTIFF, ASCII grid, LAS,
    GeoJSON, GeoPackage — in its CRS (default: the local frame for all); a rotated one skips the
    ASCII grid, which cannot be rotated. LAS times are GPS times from the run's start."""
    from workbench.io.georef import georef_of, georeference
    from workbench.io.registry import export

    run = find_run(run_dir)
    out_dir = Path(out_dir) if out_dir is not None else run.run_dir / "exports"
    cloud = run.load_cloud(mount, default_mount)
    layers = run.load_map()
    if layers is not None and georef is not None:
        layers = georeference(layers, georef)
    time_origin = run.time_origin()
    done = []
    for name, fmt, options in BUNDLE:
        source = cloud if fmt in ("ply", "pcd", "las") else layers
        if source is None:
            log.info("export bundle: no %s for %s", "cloud" if source is cloud else "map", name)
            continue
        if fmt == "geojson" and georef_of(source).is_local:
            log.info("export bundle: %s skipped: GeoJSON needs a CRS (--crs)", name)
            continue
        if fmt == "asc" and georef is not None and georef.rotated:
            log.warning("export bundle: %s skipped: an ASCII grid cannot be rotated", name)
            continue
        if fmt == "las":
            options = {**options, "georef": georef, "time_origin": time_origin}
        done.append(export(source, out_dir / name, fmt=fmt, **options))
    return done
