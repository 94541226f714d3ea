"""The streaming DAF's decisions: scan i is decided once scan i + 1 has arrived, as the batch DAF
decides it on the window of its direct neighbours (scans i − 1, i, i + 1; eq. 9 reads no
other), so the stream's decisions do not depend on how it is cut into blocks.

Two interchangeable forms with the same `push(block) -> keep` / `flush() -> keep`:

- `ReferenceWindow` — the definition, in numpy: `daf.daf_reference` on each scan's window (a
  ScanBlock of up to three scans, with their codes when every scan of the window carries codes
  that are its readings, in the same units).
- `KernelWindow` — the compiled form (`workbench.filters._stream_kernels.daf_push`): one kernel
  call per push on preallocated ring buffers of the last scans; held to the reference by the
  oracle tests (tests/workbench/filters/test_stream_kernels.py).

Equal to the batch `daf` on the whole stream: Δρ_min and σ(ρ) read nothing beyond the window,
the scale (codes or metres) is the batch one wherever the stream's scans all carry their codes
(or none does), and ``v_robot = "pose"`` takes numpy.gradient on the window, as the batch does
inside a block (its uniform-spacing shortcut, taken per window here and per block there, can
move a speed by an ulp: below any threshold's tolerance).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from workbench.filters.exact import CODE_TOLERANCE, RANGE_TOLERANCE, UNITS_PER_METRE
from workbench.filters.sigma import SigmaTable
from workbench.scan import ScanBlock

__all__ = ["KernelWindow", "ReferenceWindow"]


def _units(block: ScanBlock) -> str | None:
    """The block's units when it carries codes in units the filters decide on, else None."""
    if block.codes is None or not block.meta:
        return None
    units = block.meta.get("units")
    return units if units in UNITS_PER_METRE else None


class ReferenceWindow:
    """The numpy reference: the last scans as one-scan blocks, each decided by `daf_reference`
    on its window once the next scan (or the end of the stream) is known."""

    def __init__(self, params: Any) -> None:
        self.params = params
        self._rows: list[ScanBlock] = []  # the undecided scan and the one before it

    def _row(self, block: ScanBlock, q: int) -> ScanBlock:
        units = _units(block)
        return ScanBlock(
            t=block.t[q : q + 1],
            ranges=block.ranges[q : q + 1],
            angles=block.angles,
            pan=block.pan[q : q + 1],
            tilt=block.tilt[q : q + 1],
            pose=block.poses()[q : q + 1],
            codes=None if units is None else block.codes[q : q + 1],
            meta={} if units is None else {"units": units},
        )

    def _decide(self, rows: list[ScanBlock], i: int) -> np.ndarray:
        from workbench.filters.daf import daf_reference

        window = rows[max(0, i - 1) : i + 2]
        units = {r.meta.get("units") for r in window}
        coded = len(units) == 1 and None not in units
        block = ScanBlock(
            t=np.concatenate([r.t for r in window]),
            ranges=np.concatenate([r.ranges for r in window]),
            angles=window[0].angles,
            pan=np.concatenate([r.pan for r in window]),
            tilt=np.concatenate([r.tilt for r in window]),
            pose=np.concatenate([r.pose for r in window]),
            codes=np.concatenate([r.codes for r in window]) if coded else None,
            meta={"units": units.pop()} if coded else {},
        )
        p = self.params
        keep = daf_reference(
            block,
            sigma=p.sigma,
            v_target=p.v_target,
            v_robot=p.v_robot,
            period=p.period,
            neighbourhood=p.neighbourhood,
        )
        return keep[i - max(0, i - 1)]

    def push(self, block: ScanBlock) -> np.ndarray:
        """(decided, n_beams) bool — the scans decided by this push, in stream order."""
        out = []
        rows = self._rows
        for q in range(block.n_scans):
            rows.append(self._row(block, q))
            if len(rows) >= 2:  # the scan before has its next scan
                out.append(self._decide(rows, len(rows) - 2))
            del rows[:-2]
        return np.array(out, dtype=bool).reshape(len(out), block.n_beams)

    def flush(self, n_beams: int) -> np.ndarray:
        """(0 or 1, n_beams) bool — the last scan, decided without a next one; starts afresh."""
        rows, self._rows = self._rows, []
        if not rows:  # the last of `rows` is the undecided scan
            return np.zeros((0, n_beams), bool)
        return self._decide(rows, len(rows) - 1)[None]


#: the units a ring row may be in: 0 metres, then `UNITS_PER_METRE` in order
_UNIT_INDEX = {name: i + 1 for i, name in enumerate(UNITS_PER_METRE)}
_PERS = np.array([1.0, *UNITS_PER_METRE.values()])
_NO_CODES = np.zeros((0, 0), np.uint16)
_NO_POSE = np.zeros((0, 6))


class KernelWindow:
    """The compiled form: ring buffers of the last `RING` scans and one `daf_push` per push."""

    def __init__(self, params: Any) -> None:
        from workbench.filters import _stream_kernels as sk

        self._kernel = sk.daf_push
        self._ring_size = sk.RING
        p = params
        self.flags = (sk.EIGHT if p.neighbourhood == 8 else 0) | (
            sk.POSE if p.v_robot == "pose" else 0
        )
        self._final = sk.FINAL
        self.use_pose = p.v_robot == "pose"
        v_target = abs(float(p.v_target))
        period = float(p.period)
        # eq. (10)'s motion term and σ in each units' image (`exact.RangeScale.length`, `le`)
        motion = 0.0 if self.use_pose else (v_target + abs(float(p.v_robot))) * period
        motions = [motion, *(motion * per for per in _PERS[1:])]
        self.par = np.array([v_target, period, *_PERS, *motions])
        table = p.sigma if isinstance(p.sigma, SigmaTable) else None
        sigmas = table.sigma if table is not None else (float(p.sigma),)
        inner = [*table.edges[1:-1], np.inf] if table is not None else [np.inf]
        self.table = np.array(
            [
                [s + RANGE_TOLERANCE for s in sigmas],
                *([s * per + CODE_TOLERANCE for s in sigmas] for per in _PERS[1:]),
                inner,
            ]
        )
        self.st = np.zeros(2, np.int64)  # the kernel's: scans seen, scans decided
        self._seen = 0
        self._beams = -1

    def _rings(self, n_beams: int) -> None:
        self.ring = np.zeros((2, self._ring_size, n_beams))
        self.scan = np.zeros((self._ring_size, 5))
        self._beams = n_beams

    def push(self, block: ScanBlock) -> np.ndarray:
        """(decided, n_beams) bool — the scans decided by this push, in stream order."""
        ranges = block.ranges
        k, beams = ranges.shape
        if beams != self._beams:
            self._rings(beams)
        keep = np.empty((k if self._seen else k - 1, beams), np.bool_)
        self._seen += k
        unit = 0
        codes = _NO_CODES
        if block.codes is not None and block.meta:
            unit = _UNIT_INDEX.get(block.meta.get("units"), 0)
            if unit:
                codes = block.codes
        pose = block.pose if self.use_pose and block.pose is not None else _NO_POSE
        # any memory layout: numba compiles one per layout (the blocks' arrays are C-contiguous)
        self._kernel(
            self.ring, self.scan, self.st, ranges, codes, unit, block.t, pose, self.flags,
            self.par, self.table, keep,
        )  # fmt: skip
        return keep

    def flush(self, n_beams: int) -> np.ndarray:
        """(0 or 1, n_beams) bool — the last scan, decided without a next one; starts afresh."""
        st = self.st
        keep = np.empty((1 if st[0] > st[1] else 0, n_beams), np.bool_)
        if keep.shape[0]:
            self._kernel(
                self.ring, self.scan, st, np.empty((0, n_beams)), _NO_CODES, 0, np.empty(0),
                _NO_POSE, self.flags | self._final, self.par, self.table, keep,
            )  # fmt: skip
        st[:] = 0
        self._seen = 0
        return keep
