"""The dynamic adaptive filter (DAF) of the paper, PAPER §4, eq. (8)–(10).

A reading ρ(i, j) (scan i, beam j) is noise when even its closest direct neighbour in the range
image — the same beam in scans i ± 1, beams j ± 1 in the same scan (eq. 9) — differs from it by
more than δ = σ(ρ) + (|v_target| + |v_robot|)·T (eq. 10; T = 0.04 s is the paper's 1/25).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from workbench import switches
from workbench.errors import InputError
from workbench.filters._daf_stream import KernelWindow, ReferenceWindow
from workbench.filters._registry import FilterSpec
from workbench.filters._stream import _Checker, _concat, _decided, _slice
from workbench.filters.exact import CODE_TOLERANCE, SCALES, RangeScale, decision_ranges
from workbench.filters.sigma import SigmaTable, resolve_sigma
from workbench.scan import ScanBlock
from workbench.schema import ConfigValueError, spec

__all__ = [
    "DafParams",
    "DynamicAdaptiveFilter",
    "daf",
    "daf_reference",
    "neighbour_dmin",
    "neighbour_dmin_reference",
    "robot_speed",
    "threshold",
]

#: the paper's poll cycle: the 1/25 s of eq. (10)
PAPER_PERIOD = 0.04


@dataclass(frozen=True)
class DafParams:
    """Parameters of the DAF (TOML table / ``--param`` keys).

    sigma : metres or a `SigmaTable` ``{edges = [...], sigma = [...]}`` (a σ TOML written by
        ``workbench calibrate`` is read by the caller: chain files and ``--param`` do). Default
        0.01 m: the paper's static δ of Fig. 4.
    v_target : m/s — the fastest target to keep (paper: pedestrians, < 1 m/s).
    v_robot : m/s, or ``"pose"`` for the robot's own speed per scan from the block's poses.
    period : s — the time between two scans of the filter's input (paper: 0.04 s).
    neighbourhood : 4 (eq. 9, the paper) or 8 (the whole 3×3 window of eq. 8).
    """

    sigma: float | SigmaTable | str = field(default=0.01, metadata=spec(lo=0.0))
    v_target: float = field(default=0.0, metadata=spec(lo=0.0, hi=100.0))
    v_robot: float | Literal["pose"] = field(default=0.0, metadata=spec(lo=0.0, hi=100.0))
    period: float = field(default=PAPER_PERIOD, metadata=spec(lo=0.0, hi=10.0, lo_open=True))
    neighbourhood: Literal[4, 8] = 4

    def __post_init__(self) -> None:
        object.__setattr__(self, "sigma", resolve_sigma(self.sigma))
        if self.neighbourhood not in (4, 8) or isinstance(self.neighbourhood, bool):
            raise ConfigValueError(
                "neighbourhood", f"neighbourhood must be 4 or 8, got {self.neighbourhood!r}"
            )
        if not (isinstance(self.period, int | float) and self.period > 0):
            raise ConfigValueError("period", f"period must be > 0 seconds, got {self.period!r}")


def threshold(
    rho: np.ndarray | float,
    *,
    sigma: float | SigmaTable,
    v_target: float,
    v_robot: float | np.ndarray,
    period: float = PAPER_PERIOD,
) -> np.ndarray | float:
    """Eq. (10) in SI units: δ = σ(ρ) + (|v_target| + |v_robot|)·period.

    Parameters
    ----------
    rho : float or (n_scans, n_beams) float — metres.
    sigma : metres or a `SigmaTable`.
    v_target : m/s.
    v_robot : m/s, a number or (n_scans,) — one speed per scan (row of `rho`).
    period : s — the paper's 1/25 s is its 40 ms poll cycle.

    Returns
    -------
    δ in metres, shaped like `rho` (a float for a scalar `rho` and scalar speeds).

    Examples
    --------
    The paper's worked example: σ = 3 cm, pedestrians < 1 m/s, robot 0.25 m/s, ρ = 4 m.

    >>> round(threshold(4.0, sigma=0.03, v_target=1.0, v_robot=0.25), 10)
    0.08
    """
    sigma = resolve_sigma(sigma)
    motion = _motion(v_target, v_robot, period, np.ndim(rho))
    if isinstance(sigma, SigmaTable):
        out = sigma(rho) + motion
    else:
        out = sigma + motion
    if np.ndim(rho):
        out = np.broadcast_to(out, np.shape(rho)).copy()
    return float(out) if np.ndim(out) == 0 else out


def _motion(v_target: float, v_robot: float | np.ndarray, period: float, ndim: int):
    if not period > 0:
        msg = f"period must be > 0 seconds, got {period!r}"
        raise InputError(msg)
    v_robot = np.asarray(v_robot, dtype=np.float64)
    if v_robot.ndim == 0:
        return (abs(float(v_target)) + abs(float(v_robot))) * period
    if v_robot.ndim != 1:
        msg = f"v_robot must be a number or (n_scans,), got shape {v_robot.shape}"
        raise InputError(msg)
    motion = (abs(float(v_target)) + np.abs(v_robot)) * period
    return motion[:, None] if ndim == 2 else motion


_ALL, _HEAD, _TAIL = slice(None), slice(1, None), slice(None, -1)
#: (reading, neighbour) index pairs: scans i and i − 1, beams j and j − 1 (and the diagonals)
_PAIRS_4 = (((_HEAD, _ALL), (_TAIL, _ALL)), ((_ALL, _HEAD), (_ALL, _TAIL)))
_PAIRS_8 = (*_PAIRS_4, ((_HEAD, _HEAD), (_TAIL, _TAIL)), ((_HEAD, _TAIL), (_TAIL, _HEAD)))


def neighbour_dmin(ranges: np.ndarray, *, neighbourhood: int = 4) -> np.ndarray:
    """Eq. (9): Δρ_min, the smallest |ρ(neighbour) − ρ(i, j)| over the valid direct neighbours
    (the compiled kernel `workbench.filters._daf_kernels.neighbour_dmin`, bit for bit the numpy
    `neighbour_dmin_reference`; ``WORKBENCH_FILTERS_KERNELS=0`` takes the reference).

    Parameters
    ----------
    ranges : (n_scans, n_beams) float — metres; NaN where no echo.
    neighbourhood : 4 — (i ± 1, j) and (i, j ± 1); 8 — the whole 3×3 window of eq. (8).

    Returns
    -------
    (n_scans, n_beams) float64 — in the units of `ranges` (metres, or codes for an image of
    integer codes: then exact); NaN where the reading is NaN or has no valid neighbour (outside
    the image is no neighbour; NaN readings are never neighbours).
    """
    r = _check_image(ranges, neighbourhood)
    if _kernels_on():
        from workbench.filters import _daf_kernels

        return _daf_kernels.neighbour_dmin(np.ascontiguousarray(r), neighbourhood == 8)
    return neighbour_dmin_reference(r, neighbourhood=neighbourhood)


def _check_image(ranges: np.ndarray, neighbourhood: int) -> np.ndarray:
    r = np.asarray(ranges, dtype=np.float64)
    if r.ndim != 2:
        msg = f"ranges must be (n_scans, n_beams), got shape {r.shape}"
        raise InputError(msg)
    if neighbourhood not in (4, 8):
        msg = f"neighbourhood must be 4 or 8, got {neighbourhood!r}"
        raise InputError(msg)
    return r


def _kernels_on() -> bool:
    """The compiled kernels unless ``WORKBENCH_FILTERS_KERNELS=0`` (read without numba)."""
    return switches.enabled(switches.FILTERS)


def neighbour_dmin_reference(ranges: np.ndarray, *, neighbourhood: int = 4) -> np.ndarray:
    """`neighbour_dmin` in numpy: the definition the compiled kernel is held to."""
    r = _check_image(ranges, neighbourhood)
    dmin = np.full(r.shape, np.nan)
    # each difference is shared by the two readings it joins; fmin ignores NaN (no neighbour)
    for a, b in _PAIRS_8 if neighbourhood == 8 else _PAIRS_4:
        diff = r[a] - r[b]
        np.abs(diff, out=diff)
        np.fmin(dmin[a], diff, out=dmin[a])
        np.fmin(dmin[b], diff, out=dmin[b])
    return dmin


def daf(
    ranges: np.ndarray | ScanBlock,
    *,
    sigma: float | SigmaTable,
    v_target: float = 0.0,
    v_robot: float | np.ndarray | str = 0.0,
    period: float = PAPER_PERIOD,
    neighbourhood: int = 4,
) -> np.ndarray:
    """The DAF decision on a range image: keep where Δρ_min ≤ δ(ρ, v) (eq. 9–10).

    Parameters
    ----------
    ranges : (n_scans, n_beams) float — metres, NaN where no echo; or a `ScanBlock`.
    sigma : metres or a `SigmaTable` (σ by range band).
    v_target : m/s.
    v_robot : m/s — a number, (n_scans,) per scan, or ``"pose"`` (needs a ScanBlock with poses:
        the robot's speed from its poses, `robot_speed`).
    period : s — time between scans (the paper's 0.04 s).
    neighbourhood : {4, 8}

    Returns
    -------
    keep : (n_scans, n_beams) bool — False for noise, for NaN readings and for readings with no
    valid neighbour. A block with ``codes`` and ``meta["units"]`` is decided on its integer codes,
    anything else in metres with a 10⁻⁹ m tolerance (`workbench.filters.exact`): Δρ_min = δ is
    kept either way, as eq. (9) says.
    """
    return _daf(ranges, sigma, v_target, v_robot, period, neighbourhood, kernels=_kernels_on())


def _daf(
    ranges: np.ndarray | ScanBlock,
    sigma: float | SigmaTable,
    v_target: float,
    v_robot: float | np.ndarray | str,
    period: float,
    neighbourhood: int,
    *,
    kernels: bool,
) -> np.ndarray:
    block = ranges if isinstance(ranges, ScanBlock) else None
    r = block.ranges if block is not None else np.asarray(ranges, dtype=np.float64)
    if isinstance(v_robot, str):
        if v_robot != "pose":
            msg = f"v_robot must be m/s, an (n_scans,) array or 'pose', got {v_robot!r}"
            raise InputError(msg)
        if block is None:
            msg = "v_robot='pose' needs a ScanBlock (its t and pose), got a bare range array"
            raise InputError(msg)
        v_robot = robot_speed(block.t, block.poses())
    elif np.ndim(v_robot) == 1 and np.shape(v_robot) != (r.shape[0],):
        msg = f"v_robot must have one speed per scan ({r.shape[0]},), got shape {np.shape(v_robot)}"
        raise InputError(msg)
    # decided on the integer codes when the block carries them (exact ties), else in metres
    image, scale = decision_ranges(block if block is not None else r)
    motion = scale.length(_motion(v_target, v_robot, period, 2))
    if kernels:
        image = _check_image(image, neighbourhood)
        rule = kernel_rule(
            sigma, v_target=v_target, v_robot=0.0, period=period, neighbourhood=neighbourhood
        )
        return _keep(image, r, motion, SCALES.index(scale), rule)
    sigma = resolve_sigma(sigma)
    dmin = neighbour_dmin_reference(image, neighbourhood=neighbourhood)
    return _decide(dmin, scale, motion, sigma, r)


_NO_EDGES = np.zeros(0)
_NO_EDGES.flags.writeable = False  # read-only like `SigmaTable.inner`: one kernel type


def kernel_rule(
    sigma: float | SigmaTable,
    *,
    v_target: float,
    v_robot: float | str,
    period: float,
    neighbourhood: int,
) -> Any:
    """Eq. (9)–(10) as the compiled kernels read them: a `_daf_kernels.Rule` with σ (a number:
    one band) and a constant v_robot's motion term in every scale of `exact.SCALES`, each σ as
    the bound of the tie rule (`RangeScale.bound`). ``v_robot = "pose"``: the kernel computes
    the speed."""
    from workbench.filters import _daf_kernels

    sigma = resolve_sigma(sigma)
    table = sigma if isinstance(sigma, SigmaTable) else None
    values = table.values if table is not None else np.array([sigma])
    pose = isinstance(v_robot, str)
    motion = _motion(v_target, 0.0 if pose else v_robot, period, 0)
    return _daf_kernels.Rule(
        eight=neighbourhood == 8,
        pose=pose,
        v_target=abs(float(v_target)),
        period=float(period),
        per_metre=np.array([sc.per_metre for sc in SCALES]),
        motion=np.array([float(sc.length(motion)) for sc in SCALES]),
        bounds=np.array([sc.bound(sc.length(values)) for sc in SCALES]),
        inner=table.inner if table is not None else _NO_EDGES,
        code_tolerance=CODE_TOLERANCE,
    )


def _keep(image: np.ndarray, metres: np.ndarray, motion: Any, u: int, rule: Any) -> np.ndarray:
    """Eq. (9)–(10) in one compiled pass (`_daf_kernels.daf_keep`) on `image` in scale `u`: the
    same float64 differences, subtraction and comparison per reading as the numpy path, so the
    same decisions."""
    from workbench.filters import _daf_kernels

    def contiguous(a: np.ndarray) -> np.ndarray:
        if isinstance(a, np.ndarray) and a.dtype == np.float64 and a.flags.c_contiguous:
            return a
        return np.ascontiguousarray(a, dtype=np.float64)

    image = contiguous(image)
    # the metres are read for the σ band lookup only (one band: the image stands in, no copy)
    metres = contiguous(metres) if rule.inner.size and metres is not image else image
    # one motion per scan, or one for all (the kernel reads motion[0] then)
    rows = np.asarray(motion, dtype=np.float64).reshape(-1)
    if rows.size not in (1, image.shape[0]):
        rows = np.ascontiguousarray(np.broadcast_to(rows, image.shape[:1]))
    return _daf_kernels.daf_keep(image, metres, rows, u, rule)


def daf_reference(
    ranges: np.ndarray | ScanBlock,
    *,
    sigma: float | SigmaTable,
    v_target: float = 0.0,
    v_robot: float | np.ndarray | str = 0.0,
    period: float = PAPER_PERIOD,
    neighbourhood: int = 4,
) -> np.ndarray:
    """`daf` on the numpy reference path (no compiled kernel): the definition it is held to."""
    return _daf(ranges, sigma, v_target, v_robot, period, neighbourhood, kernels=False)


def _decide(
    dmin: np.ndarray, scale: RangeScale, motion: Any, sigma: float | SigmaTable, r: np.ndarray
) -> np.ndarray:
    """Eq. (10) on Δρ_min in numpy (σ a number or a band table)."""
    # NaN stays NaN: never kept
    excess = dmin - motion
    if not isinstance(sigma, SigmaTable):
        return scale.le(excess, scale.length(sigma))
    # a band table: only readings between the smallest and the largest σ need their band
    lo, hi = min(sigma.sigma), max(sigma.sigma)
    keep = scale.le(excess, scale.length(lo))
    unsure = ~keep & scale.le(excess, scale.length(hi))
    if unsure.any():
        keep[unsure] = scale.le(excess[unsure], scale.length(sigma(r[unsure])))
    return keep


def robot_speed(t: np.ndarray, pose: np.ndarray) -> np.ndarray:
    """(n_scans,) float64 — m/s, the robot's translational speed from its poses.

    Central differences inside, one-sided at the ends (numpy.gradient), so a scan's speed reads
    only the scans beside it: the streaming filter, one scan behind, sees the same values.
    """
    t = np.asarray(t, dtype=np.float64)
    pose = np.asarray(pose, dtype=np.float64)
    if t.size < 2:
        return np.zeros(t.size)
    velocity = np.gradient(pose[:, :3], t, axis=0)
    return np.sqrt((velocity**2).sum(axis=1))


class DynamicAdaptiveFilter:
    """The DAF on a stream: `push(block)` returns the scans decided so far with `keep`.

    A scan is judged once the next scan has arrived (eq. 9 needs scan i + 1), so the output is
    one scan behind the input — the paper's one 40 ms cycle; `flush()` returns the last scan,
    judged without a scan after it as the batch function does at the end of a log. The result
    equals `daf` on the concatenated blocks, however the stream is split: each scan is decided
    on the window of its direct neighbours (`workbench.filters._daf_stream`), by one compiled
    kernel call per push on ring buffers of the last scans (``WORKBENCH_FILTERS_KERNELS=0``:
    the numpy reference, read when the filter is made).

    Parameters
    ----------
    params : DafParams, optional — defaults; keyword arguments override single fields.
    """

    name = "daf"
    #: `push` returns the pushed scans themselves (slices, no copy) with `keep` ANDed in: a
    #: one-filter `FilterChain` passes them on as they are
    emits_input_scans = True

    def __init__(self, params: DafParams | None = None, **overrides: Any) -> None:
        params = params or DafParams()
        self.params = p = dataclasses.replace(params, **overrides) if overrides else params
        if _kernels_on():
            rule = kernel_rule(
                p.sigma,
                v_target=p.v_target,
                v_robot=p.v_robot,
                period=p.period,
                neighbourhood=p.neighbourhood,
            )
            self._window: KernelWindow | ReferenceWindow = KernelWindow(rule)
        else:
            self._window = ReferenceWindow(lambda block: _daf_block(block, p, kernels=False))
        self._check = _Checker()
        self._held: ScanBlock | None = None  # the scan waiting for its next scan

    @property
    def latency_scans(self) -> int:
        return 1

    def push(self, block: ScanBlock) -> ScanBlock | None:
        """Feed the next block; returns the scans now decided (with `keep`), or None."""
        self._check.check(block)
        k = block.n_scans
        if k == 0:
            return None
        keep = self._window.push(block)
        held = self._held
        if k == 1:
            out, self._held = held, block
        else:
            head = _slice(block, 0, k - 1)
            out = head if held is None else _concat([held, head])
            self._held = _slice(block, k - 1, None)
        return None if out is None else _decided(out, keep)

    def flush(self) -> ScanBlock | None:
        """The end of the stream: the last scan, decided; the stream starts afresh."""
        held, self._held = self._held, None
        out = None
        if held is not None:
            out = _decided(held, self._window.flush(held.n_beams))
        self._check.reset()
        return out


def daf_block(block: ScanBlock, params: DafParams) -> np.ndarray:
    """`daf` on a block with its parameters in a `DafParams`."""
    return _daf_block(block, params, kernels=_kernels_on())


def _daf_block(block: ScanBlock, p: DafParams, *, kernels: bool) -> np.ndarray:
    return _daf(block, p.sigma, p.v_target, p.v_robot, p.period, p.neighbourhood, kernels=kernels)


SPEC = FilterSpec(
    name="daf",
    params=DafParams,
    summary="dynamic adaptive filter (PAPER §4): 4-neighbour Δρ_min against σ(ρ) + (|v_t|+|v_r|)·T",
    latency="1 scan (the next scan is needed)",
    run_batch=lambda block, p, mount: daf_block(block, p),
    run_stream=lambda p, mount: DynamicAdaptiveFilter(p),
)
