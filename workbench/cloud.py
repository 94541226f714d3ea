"""Range images ⇄ point clouds with per-point fields (one point per finite reading).

The per-point fields keep each point's origin (scan, beam, time, range, turret angles), so a
cloud can be traced back to the reading it came from and rebuilt into a range image.
"""

from __future__ import annotations

import numpy as np

from workbench.errors import WorkbenchError
from workbench.geometry import Mount, scan_to_world
from workbench.scan import ScanBlock

__all__ = ["CloudError", "block_to_cloud", "cloud_to_block"]


class CloudError(WorkbenchError, ValueError):
    """A cloud lacks the per-point fields needed to rebuild a range image."""


def block_to_cloud(
    block: ScanBlock, mount: Mount, *, points: np.ndarray | None = None
) -> dict[str, np.ndarray]:
    """Every finite reading of `block` as a world point with its fields.

    Returns {name: (n_points,) array}: x, y, z (float64, m), time (float64, s), range (float32,
    m), angle, pan, tilt (float32, rad), beam, scan (int32), label (uint8, 255 = unlabelled),
    keep (uint8, 1 = kept or no filter ran).
    """
    xyz = scan_to_world(block, mount) if points is None else points
    scan_idx, beam_idx = np.nonzero(block.valid())
    times = block.beam_times()
    out = {
        "x": xyz[scan_idx, beam_idx, 0],
        "y": xyz[scan_idx, beam_idx, 1],
        "z": xyz[scan_idx, beam_idx, 2],
        "time": times[scan_idx, beam_idx],
        "range": block.ranges[scan_idx, beam_idx].astype(np.float32),
        "angle": block.angles[beam_idx].astype(np.float32),
        "pan": block.pan[scan_idx].astype(np.float32),
        "tilt": block.tilt[scan_idx].astype(np.float32),
        "beam": beam_idx.astype(np.int32),
        "scan": scan_idx.astype(np.int32),
        "label": (
            block.labels[scan_idx, beam_idx]
            if block.labels is not None
            else np.full(scan_idx.size, 255, np.uint8)
        ),
        "keep": (
            block.keep[scan_idx, beam_idx].astype(np.uint8)
            if block.keep is not None
            else np.ones(scan_idx.size, np.uint8)
        ),
    }
    return out


def cloud_to_block(fields: dict[str, np.ndarray], *, source: str = "cloud") -> ScanBlock:
    """Rebuild a range image from a cloud written by `block_to_cloud`.

    Readings without a point become NaN. Scan times are the earliest point time of each scan
    minus its beam's offset; scans with no point at all are interpolated between their
    neighbours. The robot pose is not stored per point and is not recovered.
    """
    need = ("scan", "beam", "range", "angle", "time", "pan", "tilt")
    for name in need:
        if name not in fields:
            msg = f"{source}: field {name!r} missing; a cloud needs {', '.join(need)} to become a range log"
            raise CloudError(msg)
    scan = np.asarray(fields["scan"], dtype=np.int64)
    beam = np.asarray(fields["beam"], dtype=np.int64)
    if scan.size == 0:
        msg = f"{source}: the cloud has no points"
        raise CloudError(msg)
    if scan.min() < 0 or beam.min() < 0:
        msg = f"{source}: negative scan or beam index"
        raise CloudError(msg)
    n, b = int(scan.max()) + 1, int(beam.max()) + 1
    ranges = np.full((n, b), np.nan)
    ranges[scan, beam] = fields["range"]
    angles = _per_index(beam, np.asarray(fields["angle"], np.float64), b)
    pan = _per_index(scan, np.asarray(fields["pan"], np.float64), n)
    tilt = _per_index(scan, np.asarray(fields["tilt"], np.float64), n)
    time = np.asarray(fields["time"], np.float64)
    # beam offsets: the median over scans of time - (time of beam 0 ... ) is unknown without the
    # scan time, so take each scan's earliest point as reference and the median residual per beam
    t_first = np.full(n, np.inf)
    np.minimum.at(t_first, scan, time)
    rel = time - t_first[scan]
    beam_time = np.zeros(b)
    for j in np.unique(beam):
        beam_time[j] = np.median(rel[beam == j])
    beam_time -= beam_time.min()
    t_scan = np.full(n, np.nan)
    offsets = time - beam_time[beam]
    np.fmin.at(t_scan, scan, offsets)
    have = np.isfinite(t_scan)
    if not have.all():
        idx = np.arange(n)
        t_scan = np.interp(idx, idx[have], t_scan[have])
        pan = np.interp(idx, idx[have], pan[have]) if np.isnan(pan).any() else pan
        tilt = np.interp(idx, idx[have], tilt[have]) if np.isnan(tilt).any() else tilt
    angles = _fill_angles(angles)
    labels = keep = None
    if "label" in fields and not (np.asarray(fields["label"]) == 255).all():
        labels = np.full((n, b), 3, np.uint8)  # no point: a dropout
        labels[scan, beam] = fields["label"]
    if "keep" in fields:
        keep = np.zeros((n, b), bool)
        keep[scan, beam] = np.asarray(fields["keep"]).astype(bool)
    return ScanBlock(
        t=t_scan,
        ranges=ranges,
        angles=angles,
        pan=pan,
        tilt=tilt,
        beam_time=beam_time,
        labels=labels,
        keep=keep,
        meta={"source": source},
    )


def _per_index(index: np.ndarray, values: np.ndarray, size: int) -> np.ndarray:
    out = np.full(size, np.nan)
    out[index] = values
    return out


def _fill_angles(angles: np.ndarray) -> np.ndarray:
    """Beams that never returned: interpolate their angle from the uniform beam spacing."""
    have = np.isfinite(angles)
    if have.all():
        return angles
    idx = np.arange(angles.size)
    if have.sum() < 2:
        msg = "cannot infer beam angles from fewer than two beams with points"
        raise CloudError(msg)
    slope, icpt = np.polyfit(idx[have], angles[have], 1)
    return np.where(have, angles, icpt + slope * idx)
