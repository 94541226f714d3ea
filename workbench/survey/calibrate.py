"""σ(ρ) calibration from a static recording: the range noise per range band that the DAF's
threshold starts from (PAPER §4, eq. 10: "σ(ρ) … estimated per range band").

Per beam, the spread of its readings over time (robust: a median/MAD clip rejects mixed pixels
and impulses, then a standard deviation corrected for the sensor's range quantum); per band, the
median over the beams whose median range falls in it (beams that straddle an edge are outvoted).
`calibration_warnings` says where the table cannot be trusted (a σ at or below the quantisation
floor, a band with too few readings). Pure numpy; `workbench calibrate` writes the result as TOML.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from workbench.errors import InputError
from workbench.filters.exact import METRES
from workbench.filters.sigma import SigmaTable

__all__ = [
    "DEFAULT_EDGES",
    "MIN_BAND_SAMPLES",
    "Calibration",
    "beam_spread",
    "calibration_warnings",
    "detect_quantum",
    "estimate_sigma",
    "format_sigma_toml",
    "quantisation_floor",
    "static_spread",
]

#: default band edges in metres (roughly logarithmic up to the LMS291's 81.92 m)
DEFAULT_EDGES = (0.0, 1.0, 2.0, 4.0, 8.0, 16.0, 32.0, 81.92)
#: MAD → σ for a normal distribution
_MAD_TO_SIGMA = 1.4826
#: readings beyond this many robust σ from the beam's median are not noise but artifacts
_CLIP = 4.0
#: readings a band needs before its σ is trusted: the standard deviation of n normal samples
#: is off by about 1/√(2(n − 1)) — 7 % at 100
MIN_BAND_SAMPLES = 100


@dataclass(frozen=True)
class Calibration:
    """The result of `estimate_sigma`.

    table : SigmaTable — σ per band (empty bands take the nearest band's value).
    beams_per_band : (n_bands,) int — beams that voted in each band (0: filled from a neighbour).
    beam_range : (n_beams,) float64 — each beam's median range, m (NaN: too few readings).
    beam_sigma : (n_beams,) float64 — each beam's robust σ, m.
    quantum : float — the range quantum assumed (m; 0 = none).
    n_scans : int
    samples_per_band : (n_bands,) int — readings that entered each band's σ (0: filled).
    """

    table: SigmaTable
    beams_per_band: tuple[int, ...]
    beam_range: np.ndarray
    beam_sigma: np.ndarray
    quantum: float
    n_scans: int
    samples_per_band: tuple[int, ...] = ()


def quantisation_floor(quantum: float) -> float:
    """The standard deviation of rounding to `quantum` (m): q/√12 — 2.9 mm in cm mode, 0.29 mm
    in mm mode, 0 for continuous data. A σ at or below it cannot be told from the rounding."""
    return float(quantum) / math.sqrt(12.0)


def calibration_warnings(
    cal: Calibration, *, min_band_samples: int = MIN_BAND_SAMPLES
) -> list[str]:
    """Why the table `cal` cannot be trusted, one sentence per band (empty: no reason).

    A band is flagged when its σ is at or below the quantisation floor (`quantisation_floor`,
    "at" within the filters' tie tolerance of 10⁻⁹ m: with continuous data, a σ of 0 — a source
    without noise), when no beam voted in it (its σ is the nearest band's), or when fewer than
    `min_band_samples` readings entered it.
    """
    floor = quantisation_floor(cal.quantum)
    samples = cal.samples_per_band or (0,) * cal.table.n_bands
    out = []
    for k in range(cal.table.n_bands):
        lo, hi = cal.table.edges[k], cal.table.edges[k + 1]
        band = f"band {lo:g}–{hi:g} m"
        sigma = cal.table.sigma[k]
        if cal.beams_per_band[k] == 0:
            out.append(f"{band}: no beam had its readings there; σ is the nearest band's")
            continue
        if samples[k] < min_band_samples:
            out.append(
                f"{band}: only {samples[k]} readings (fewer than {min_band_samples}); "
                "record longer or widen the band"
            )
        if METRES.le(sigma, floor):  # "at": within the filters' 1e-9 m tie tolerance
            what = (
                f"at or below the quantisation floor {1000 * floor:.2f} mm (quantum "
                f"{1000 * cal.quantum:g} mm / √12)"
                if cal.quantum
                else "zero"
            )
            out.append(
                f"{band}: σ = {1000 * sigma:.2f} mm is {what}: the recording shows no noise "
                "the sensor resolves (a noise-free source?)"
            )
    return out


def detect_quantum(ranges: np.ndarray) -> float:
    """The range quantum of the data: 0.01 (LMS cm mode), 0.001 (mm mode) or 0 (continuous)."""
    r = np.asarray(ranges, dtype=np.float64)
    r = r[np.isfinite(r)]
    if r.size == 0:
        return 0.0
    for q in (0.01, 0.001):
        steps = r / q
        if np.all(np.abs(steps - np.round(steps)) < 1e-4):
            return q
    return 0.0


def beam_spread(
    ranges: np.ndarray, *, quantum: float = 0.0, min_samples: int = 10
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Robust per-beam statistics over time.

    Parameters
    ----------
    ranges : (n_scans, n_beams) float — metres; NaN where no echo. The sensor must be static.
    quantum : m — range quantum; its variance q²/12 is removed (Sheppard's correction).
    min_samples : finite readings a beam needs.

    Returns
    -------
    median : (n_beams,) float64 — m; sigma : (n_beams,) float64 — m, the standard deviation of
    the readings within 4 robust σ (MAD) of the median; n : (n_beams,) int — readings used.
    NaN median/sigma for beams with fewer than `min_samples` readings.
    """
    r = np.asarray(ranges, dtype=np.float64)
    if r.ndim != 2:
        msg = f"ranges must be (n_scans, n_beams), got shape {r.shape}"
        raise InputError(msg)
    finite = np.isfinite(r)
    enough = finite.sum(axis=0) >= min_samples
    med = np.full(r.shape[1], np.nan)
    sigma = np.full(r.shape[1], np.nan)
    count = np.zeros(r.shape[1], dtype=np.int64)
    if not enough.any():
        return med, sigma, count
    x = r[:, enough]
    m = np.nanmedian(x, axis=0)
    dev = np.abs(x - m)
    s0 = _MAD_TO_SIGMA * np.nanmedian(dev, axis=0)
    half_width = _CLIP * np.maximum(s0, quantum)
    inlier = dev <= np.maximum(half_width, 1e-12)  # NaN compares False
    n = inlier.sum(axis=0)
    xi = np.where(inlier, x, 0.0)
    mean = xi.sum(axis=0) / n
    var = (np.where(inlier, (x - mean) ** 2, 0.0)).sum(axis=0) / np.maximum(n - 1, 1)
    var = np.maximum(var - quantum**2 / 12.0, 0.0)
    med[enough], sigma[enough], count[enough] = m, np.sqrt(var), n
    return med, sigma, count


def estimate_sigma(
    ranges: np.ndarray,
    *,
    edges: tuple[float, ...] | np.ndarray = DEFAULT_EDGES,
    quantum: float | None = None,
    min_samples: int = 10,
) -> Calibration:
    """σ(ρ) per range band from a static recording.

    Parameters
    ----------
    ranges : (n_scans, n_beams) float — metres; NaN where no echo; robot and turret still.
    edges : (n_bands + 1,) float — band edges in metres, increasing.
    quantum : m — the range quantum; None detects it (`detect_quantum`).
    min_samples : readings a beam needs to vote.

    Returns
    -------
    Calibration — raises ValueError if no beam has enough readings.
    """
    r = np.asarray(ranges, dtype=np.float64)
    edges = np.asarray(edges, dtype=np.float64)
    if edges.ndim != 1 or edges.size < 2 or np.any(np.diff(edges) <= 0) or edges[0] < 0:
        msg = f"band edges must be >= 0 and strictly increasing, got {edges.tolist()}"
        raise InputError(msg)
    q = detect_quantum(r) if quantum is None else float(quantum)
    med, sigma, used = beam_spread(r, quantum=q, min_samples=min_samples)
    usable = np.isfinite(sigma)
    if not usable.any():
        msg = (
            f"no beam has {min_samples} or more readings with a range "
            f"({r.shape[0]} scans): record longer or lower min_samples"
        )
        raise InputError(msg)
    n_bands = edges.size - 1
    band = np.clip(np.searchsorted(edges, med, side="right") - 1, 0, n_bands - 1)
    values = np.full(n_bands, np.nan)
    counts = np.zeros(n_bands, dtype=np.int64)
    samples = np.zeros(n_bands, dtype=np.int64)
    for k in range(n_bands):  # a handful of bands
        members = usable & (band == k)
        counts[k] = members.sum()
        samples[k] = used[members].sum()
        if counts[k]:
            values[k] = np.median(sigma[members])
    have = np.flatnonzero(counts)
    nearest = have[np.abs(np.arange(n_bands)[:, None] - have[None, :]).argmin(axis=1)]
    values = values[nearest]
    table = SigmaTable(edges=tuple(edges.tolist()), sigma=tuple(values.tolist()))
    return Calibration(
        table=table,
        beams_per_band=tuple(int(c) for c in counts),
        beam_range=med,
        beam_sigma=sigma,
        quantum=q,
        n_scans=r.shape[0],
        samples_per_band=tuple(int(c) for c in samples),
    )


def static_spread(t_pan_tilt_pose: tuple[np.ndarray, np.ndarray, np.ndarray | None]) -> dict:
    """How far pan, tilt (rad) and the robot position (m) move over a recording."""
    pan, tilt, pose = t_pan_tilt_pose
    out = {
        "pan": float(np.ptp(pan)) if pan.size else 0.0,
        "tilt": float(np.ptp(tilt)) if tilt.size else 0.0,
    }
    out["position"] = 0.0
    if pose is not None and len(pose):
        out["position"] = float(np.linalg.norm(np.ptp(pose[:, :3], axis=0)))
    return out


def _toml_list(values) -> str:
    return (
        "[" + ", ".join(repr(float(v)) if not isinstance(v, int) else str(v) for v in values) + "]"
    )


def _toml_str(text: str) -> str:
    return '"' + text.replace("\\", "\\\\").replace('"', '\\"') + '"'


def format_sigma_toml(cal: Calibration, *, source: str, warnings: list[str] | None = None) -> str:
    """The TOML that `workbench.filters.chainfiles.load_sigma_table` reads (``[sigma]``) with
    a ``[calibration]`` record of how it was made, including `warnings` (`calibration_warnings`)."""
    sigma = [round(s, 6) for s in cal.table.sigma]
    return "\n".join(
        [
            f"# σ(ρ) estimated by `workbench calibrate` from {source}",
            "# per beam: std of the readings within 4 robust σ (MAD) of its median, minus the",
            "# quantum's q²/12; per band: the median over the beams whose median range is in it.",
            "[sigma]",
            f"edges = {_toml_list(cal.table.edges)}",
            f"sigma = {_toml_list(sigma)}",
            "",
            "[calibration]",
            f"source = {_toml_str(source)}",
            'method = "per-beam MAD-clipped std over time, median per band"',
            f"n_scans = {cal.n_scans}",
            f"beams_per_band = {_toml_list(list(cal.beams_per_band))}",
            f"samples_per_band = {_toml_list(list(cal.samples_per_band))}",
            f"quantum = {cal.quantum!r}",
            f"warnings = [{', '.join(_toml_str(w) for w in warnings or [])}]",
            "",
        ]
    )
