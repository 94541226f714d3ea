"""The streaming DAF's decisions: scan i is decided once scan i + 1 has arrived, as the batch DAF
decides it on the window of its direct neighbours (scans i − 1, i, i + 1; eq. 9 reads no
other), so the stream's decisions do not depend on how it is cut into blocks.

Two interchangeable forms with the same `push(block) -> keep` / `flush() -> keep`:

- `ReferenceWindow` — the definition, in numpy: `daf.daf_reference` on each scan's window (a
  ScanBlock of up to three scans, with their codes when every scan of the window carries codes
  that are its readings, in the same units).
- `KernelWindow` — the compiled form (`workbench.filters._daf_kernels.daf_push`): one kernel
  call per push on preallocated ring buffers of the last scans; held to the reference by the
  oracle tests (tests/workbench/filters/test_stream_kernels.py).

Equal to the batch `daf` on the whole stream: Δρ_min and σ(ρ) read nothing beyond the window,
the scale (codes or metres) is the batch one wherever the stream's scans all carry their codes
(or none does), and ``v_robot = "pose"`` takes numpy.gradient on the window, as the batch does
inside a block (its uniform-spacing shortcut, taken per window here and per block there, can
move a speed by an ulp: below any threshold's tolerance).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from workbench.filters.exact import SCALES, UNITS_PER_METRE, RangeScale
from workbench.scan import ScanBlock

__all__ = ["KernelWindow", "ReferenceWindow"]

#: a units name -> the index of its scale in `exact.SCALES` (the kernels' scale index; 0: metres)
_SCALE_OF = {
    name: SCALES.index(RangeScale(per_metre=per, quantised=True))
    for name, per in UNITS_PER_METRE.items()
}


def _units(block: ScanBlock) -> str | None:
    """The block's units when it carries codes in units the filters decide on, else None."""
    if block.codes is None or not block.meta:
        return None
    units = block.meta.get("units")
    return units if units in UNITS_PER_METRE else None


class ReferenceWindow:
    """The numpy reference: the last scans as one-scan blocks, each decided by `decide` (the
    DAF's numpy reference with the filter's parameters) on its window once the next scan (or the
    end of the stream) is known."""

    def __init__(self, decide: Callable[[ScanBlock], np.ndarray]) -> None:
        self.decide = decide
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
        keep = self.decide(block)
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


_NO_CODES = np.zeros((0, 0), np.uint16)
_NO_POSE = np.zeros((0, 6))


class KernelWindow:
    """The compiled form: ring buffers of the last `RING` scans and one `daf_push` per push, on
    the parameters as one `_daf_kernels.Rule` (`daf.kernel_rule`)."""

    def __init__(self, rule: Any) -> None:
        from workbench.filters import _daf_kernels

        self._kernel = _daf_kernels.daf_push
        self._ring_size = _daf_kernels.RING
        self.rule = rule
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
        unit = _SCALE_OF.get(_units(block), 0)
        codes = block.codes if unit else _NO_CODES
        pose = block.pose if self.rule.pose and block.pose is not None else _NO_POSE
        # any memory layout: numba compiles one per layout (the blocks' arrays are C-contiguous)
        self._kernel(
            self.ring, self.scan, self.st, ranges, codes, unit, block.t, pose, False, self.rule,
            keep,
        )  # fmt: skip
        return keep

    def flush(self, n_beams: int) -> np.ndarray:
        """(0 or 1, n_beams) bool — the last scan, decided without a next one; starts afresh."""
        st = self.st
        keep = np.empty((1 if st[0] > st[1] else 0, n_beams), np.bool_)
        if keep.shape[0]:
            self._kernel(
                self.ring, self.scan, st, np.empty((0, n_beams)), _NO_CODES, 0, np.empty(0),
                _NO_POSE, True, self.rule, keep,
            )  # fmt: skip
        st[:] = 0
        self._seen = 0
        return keep
