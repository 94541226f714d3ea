"""The scan model: a block of consecutive LMS scans as range images plus turret and robot poses.

Every source (driver, simulator, recording) yields `ScanBlock`s and every filter, map and export
consumes them (DESIGN.md §3). Arrays are validated on construction so that a bad block fails where
it is made, not three modules later.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from workbench.errors import WorkbenchError

__all__ = ["LABEL_NAMES", "Label", "ScanBlock", "ScanBlockError", "ScanStream"]


class Label:
    """Ground-truth classes of a reading (simulator labels, DESIGN.md §3)."""

    VALID = 0
    MIXED = 1
    IMPULSE = 2
    DROPOUT = 3
    GARBLED = 4


LABEL_NAMES = {0: "valid", 1: "mixed", 2: "impulse", 3: "dropout", 4: "garbled"}


class ScanBlockError(WorkbenchError, ValueError):
    """A ScanBlock was built from arrays of the wrong shape, dtype or content."""


def _as_float(name: str, value: Any, shape: tuple[int, ...]) -> np.ndarray:
    arr = np.asarray(value)
    if arr.dtype.kind not in "fiu":
        msg = f"ScanBlock.{name}: expected a real-valued array, got dtype {arr.dtype}"
        raise ScanBlockError(msg)
    arr = np.ascontiguousarray(arr, dtype=np.float64)
    if arr.shape != shape:
        msg = f"ScanBlock.{name}: expected shape {shape}, got {arr.shape}"
        raise ScanBlockError(msg)
    return arr


def _as_exact(name: str, value: Any, shape: tuple[int, ...], dtype: type) -> np.ndarray:
    arr = np.asarray(value)
    want = np.dtype(dtype)
    if arr.dtype != want:
        ok_cast = (
            (want.kind == "b" and arr.dtype.kind in "biu" and np.isin(arr, (0, 1)).all())
            or (
                want.kind == "u"
                and arr.dtype.kind in "iu"
                and arr.size
                and arr.min() >= 0
                and arr.max() <= np.iinfo(want).max
            )
            or (want.kind == "u" and arr.size == 0)
        )
        if not ok_cast:
            msg = f"ScanBlock.{name}: expected dtype {want}, got {arr.dtype}"
            raise ScanBlockError(msg)
    arr = np.ascontiguousarray(arr, dtype=want)
    if arr.shape != shape:
        msg = f"ScanBlock.{name}: expected shape {shape}, got {arr.shape}"
        raise ScanBlockError(msg)
    return arr


@dataclass(eq=False)
class ScanBlock:
    """N consecutive scans of B beams.

    Parameters
    ----------
    t : (n_scans,) float64
        Scan time in seconds (the time of beam offset 0), strictly increasing, finite.
    ranges : (n_scans, n_beams) float64
        Metres; NaN where the sensor gave no valid echo (never 0 or a code).
    angles : (n_beams,) float64
        Beam angle λ in radians: 0 straight ahead, positive to the left, −π/2 … +π/2.
    pan, tilt : (n_scans,) float64
        Turret angles in radians at time `t`; tilt < 0 looks down.
    beam_time : (n_beams,) float64, optional
        Each beam's time offset from `t` in seconds (per-beam time = t + beam_time).
    pose : (n_scans, 6) float64, optional
        Robot pose (x, y, z, heading, pitch, roll) in metres and radians at time `t`.
    codes : (n_scans, n_beams) uint16, optional
        Raw LMS values as received (13/14/15-bit, in the device's units).
    labels : (n_scans, n_beams) uint8, optional
        Ground truth: 0 valid, 1 mixed pixel, 2 impulse noise, 3 dropout, 4 garbled.
    keep : (n_scans, n_beams) bool, optional
        A filter's decision: True where the reading is kept.
    meta : dict
        JSON-serialisable metadata (sensor, units, source, config).
    """

    t: np.ndarray
    ranges: np.ndarray
    angles: np.ndarray
    pan: np.ndarray
    tilt: np.ndarray
    beam_time: np.ndarray | None = None
    pose: np.ndarray | None = None
    codes: np.ndarray | None = None
    labels: np.ndarray | None = None
    keep: np.ndarray | None = None
    meta: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        ranges = np.asarray(self.ranges)
        if ranges.ndim != 2:
            msg = f"ScanBlock.ranges: expected a 2-D (n_scans, n_beams) array, got shape {ranges.shape}"
            raise ScanBlockError(msg)
        n, b = ranges.shape
        self.ranges = _as_float("ranges", ranges, (n, b))
        self.t = _as_float("t", self.t, (n,))
        self.angles = _as_float("angles", self.angles, (b,))
        self.pan = _as_float("pan", self.pan, (n,))
        self.tilt = _as_float("tilt", self.tilt, (n,))
        if self.beam_time is not None:
            self.beam_time = _as_float("beam_time", self.beam_time, (b,))
        if self.pose is not None:
            self.pose = _as_float("pose", self.pose, (n, 6))
        if self.codes is not None:
            self.codes = _as_exact("codes", self.codes, (n, b), np.uint16)
        if self.labels is not None:
            self.labels = _as_exact("labels", self.labels, (n, b), np.uint8)
        if self.keep is not None:
            self.keep = _as_exact("keep", self.keep, (n, b), np.bool_)
        for name in ("t", "angles", "pan", "tilt", "beam_time", "pose"):
            arr = getattr(self, name)
            if arr is not None and not np.isfinite(arr).all():
                bad = int(np.flatnonzero(~np.isfinite(arr.ravel()))[0])
                msg = f"ScanBlock.{name}: must be finite, found {float(arr.ravel()[bad])} at flat index {bad}"
                raise ScanBlockError(msg)
        if n > 1 and not (np.diff(self.t) > 0).all():
            i = int(np.flatnonzero(np.diff(self.t) <= 0)[0])
            msg = (
                f"ScanBlock.t: must be strictly increasing, t[{i}]={float(self.t[i])!r} "
                f"then t[{i + 1}]={float(self.t[i + 1])!r}"
            )
            raise ScanBlockError(msg)
        if np.isinf(self.ranges).any() or (self.ranges < 0).any():
            msg = "ScanBlock.ranges: must be >= 0 or NaN (no return), found negative or infinite values"
            raise ScanBlockError(msg)
        if not isinstance(self.meta, dict):
            msg = f"ScanBlock.meta: expected a dict, got {type(self.meta).__name__}"
            raise ScanBlockError(msg)

    # -- shape -------------------------------------------------------------------------------
    @property
    def n_scans(self) -> int:
        return self.ranges.shape[0]

    @property
    def n_beams(self) -> int:
        return self.ranges.shape[1]

    def __len__(self) -> int:
        return self.n_scans

    # -- derived -----------------------------------------------------------------------------
    def beam_times(self) -> np.ndarray:
        """(n_scans, n_beams) float64 — absolute time of every reading in seconds."""
        offset = self.beam_time if self.beam_time is not None else np.zeros(self.n_beams)
        return self.t[:, None] + offset[None, :]

    def poses(self) -> np.ndarray:
        """(n_scans, 6) float64 — the robot pose, zeros when the block has none."""
        return self.pose if self.pose is not None else np.zeros((self.n_scans, 6))

    def valid(self) -> np.ndarray:
        """(n_scans, n_beams) bool — readings with an echo (finite range)."""
        return np.isfinite(self.ranges)

    # -- slicing and joining -----------------------------------------------------------------
    def scans(self, index: slice | np.ndarray | int) -> ScanBlock:
        """The scans selected by `index` (a slice, an int or an index/bool array) as a new block."""
        if isinstance(index, int | np.integer):
            index = slice(int(index), int(index) + 1 if index != -1 else None)
        per_scan = {}
        for f in ("t", "ranges", "pan", "tilt", "pose", "codes", "labels", "keep"):
            arr = getattr(self, f)
            per_scan[f] = None if arr is None else arr[index]
        return ScanBlock(
            angles=self.angles, beam_time=self.beam_time, meta=dict(self.meta), **per_scan
        )

    def __iter__(self) -> Iterator[ScanBlock]:
        for i in range(self.n_scans):
            yield self.scans(slice(i, i + 1))

    def replace(self, **changes: Any) -> ScanBlock:
        """A copy with some fields replaced (validated again)."""
        return dataclasses.replace(self, **changes)

    @classmethod
    def concat(cls, blocks: Iterable[ScanBlock]) -> ScanBlock:
        """Join consecutive blocks of the same beam layout into one."""
        blocks = list(blocks)
        if not blocks:
            msg = "ScanBlock.concat: no blocks given"
            raise ScanBlockError(msg)
        first = blocks[0]
        for k, blk in enumerate(blocks[1:], start=1):
            if blk.n_beams != first.n_beams or not np.array_equal(blk.angles, first.angles):
                msg = (
                    f"ScanBlock.concat: block {k} has a different beam layout ({blk.n_beams} beams)"
                )
                raise ScanBlockError(msg)
        out: dict[str, Any] = {}
        for f in ("t", "ranges", "pan", "tilt", "pose", "codes", "labels", "keep"):
            parts = [getattr(b, f) for b in blocks]
            present = [p is not None for p in parts]
            if all(present):
                out[f] = np.concatenate(parts)
            elif any(present):
                msg = (
                    f"ScanBlock.concat: field {f!r} is present in some blocks and missing in others"
                )
                raise ScanBlockError(msg)
            else:
                out[f] = None
        return cls(angles=first.angles, beam_time=first.beam_time, meta=dict(first.meta), **out)


ScanStream = Iterator[ScanBlock]
