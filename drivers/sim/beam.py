"""The LMS291 beam model: a footprint of sub-rays, mixed pixels at depth edges, range noise
σ(ρ), impulse noise, dropouts with the device's codes, cm/mm quantisation (PAPER §1 and the
error sources of §3).

Each reading is a footprint of sub-rays (a cone of `divergence_deg` leaving an `aperture_m`
exit window, Gaussian weights). When the sub-rays meet surfaces at substantially different
depths the device returns a value between them, random from scan to scan (mixed pixels, label
1). Three steps, each usable on its own:

1. `footprint_rays(origins, directions, across, normal, model)` — the sub-rays of n beams
   (from `drivers.sim.rays.beam_rays`), (k·n, 6) float32, sub-ray-major;
2. any ray caster's `cast_rays(rays, times, repeat=k)` → `Hits` (`drivers.sim.raycast.Scene`
   is the project's);
3. `readings_from_hits(hits, model, uniforms, normals)` → `Readings` (ranges, codes, labels
   and what produced them).

`simulate_readings` does all three; `readings_from_ranges` is step 3 for a source that knows
only each beam's true range (and incidence, reflectivity): one centre ray, no mixed pixels.
The randomness is drawn by the caller (`draw_randomness`), so it can be keyed to the mirror
turn: the same draws give the same readings, bit for bit.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal, NamedTuple, Protocol

import numpy as np

from drivers.sim.raycast import Hits
from workbench.errors import InputError
from workbench.scan import Label
from workbench.schema import spec

__all__ = [
    "ABOVE_MAX",
    "DAZZLE",
    "MAX_VALUE",
    "NO_ECHO",
    "N_UNIFORMS",
    "BeamModel",
    "Hits",
    "RayCaster",
    "Readings",
    "draw_randomness",
    "footprint_pattern",
    "footprint_rays",
    "quantise",
    "readings_from_hits",
    "readings_from_ranges",
    "simulate_readings",
]

#: the device's special values (13-bit mode): no echo / dazzling / above maximum range
NO_ECHO = 8191
DAZZLE = 8190
ABOVE_MAX = 8183
#: the largest valid value (cm: 81.82 m, mm: 8.182 m)
MAX_VALUE = 8182
#: uniform random numbers each reading consumes (and one standard normal)
N_UNIFORMS = 8


@dataclass(frozen=True)
class BeamModel:
    """Every knob of the beam model, with its default (docs/simulator.md: the beam model).

    Footprint: `aperture_m` exit diameter, `divergence_deg` full cone angle (SICK LMS2xx: a
    beam of roughly 1 cm at the window growing by ~4.4 mrad ≈ 0.25°: 5.4 cm at 10 m), scaled
    by `footprint_scale`; sampled by `footprint_rings` rings (0: centre ray only, no mixed
    pixels; 1: 7 sub-rays; 2: 19; 3: 37).
    Range noise: σ(ρ, R) = (sigma0_m + sigma_per_m·ρ) · sqrt(max(1, sigma_reflectivity_ref / R)).
    Detection: the echo energy Σ w·R·cos α / ρ² against a 10 %-reflectivity target at
    `range_10pct_m` (the LMS291's 30 m at 10 %), logistic in log energy (`detect_softness`),
    times a logistic in the incidence angle (`grazing_limit_deg`, `grazing_width_deg`).
    Mixed pixels: `mixed_prob` (strength), `mixed_scatter` (Beta concentration; smaller = more
    scatter), `mixed_min_gap_m` (depth gap that makes an edge); `mixed_value = "uniform"` draws
    the value uniformly between the near and the far surface instead (PAPER §3.3's "a random
    value between them", whatever the echo energies).
    Impulses: `impulse_rate`, in [`min_range_m`, min(true range, `impulse_max_m`)] (a false
    echo before the target), or with `impulse_range = "anywhere"` in [`min_range_m`,
    `impulse_max_m`] whatever the target.
    """

    units: Literal["cm", "mm"] = "cm"
    aperture_m: float = field(default=0.010, metadata=spec(lo=0.0, hi=0.5))
    divergence_deg: float = field(default=0.25, metadata=spec(lo=0.0, hi=5.0))
    footprint_scale: float = field(default=1.0, metadata=spec(lo=0.0, hi=20.0))
    footprint_rings: int = field(default=1, metadata=spec(lo=0, hi=3))
    sigma0_m: float = field(default=0.010, metadata=spec(lo=0.0, hi=1.0))
    sigma_per_m: float = field(default=0.001, metadata=spec(lo=0.0, hi=0.1))
    sigma_reflectivity_ref: float = field(default=0.10, metadata=spec(lo=0.0, hi=1.0))
    impulse_rate: float = field(default=0.0005, metadata=spec(lo=0.0, hi=1.0))
    impulse_max_m: float = field(default=30.0, metadata=spec(lo=0.0, hi=100.0, lo_open=True))
    dazzle_rate: float = field(default=0.0, metadata=spec(lo=0.0, hi=1.0))
    dropout_rate: float = field(default=0.0, metadata=spec(lo=0.0, hi=1.0))
    range_10pct_m: float = field(default=30.0, metadata=spec(lo=0.0, hi=1000.0, lo_open=True))
    detect_softness: float = field(default=0.25, metadata=spec(lo=0.0, hi=10.0, lo_open=True))
    grazing_limit_deg: float = field(default=80.0, metadata=spec(lo=0.0, hi=90.0))
    grazing_width_deg: float = field(default=2.0, metadata=spec(lo=0.0, hi=45.0, lo_open=True))
    mixed_prob: float = field(default=0.9, metadata=spec(lo=0.0, hi=1.0))
    mixed_scatter: float = field(default=2.0, metadata=spec(lo=0.0, hi=1000.0, lo_open=True))
    mixed_min_gap_m: float = field(default=0.05, metadata=spec(lo=0.0, hi=100.0))
    #: a depth gap between sub-rays on the same object only counts beyond this (self-occlusion)
    same_surface_gap_m: float = field(default=0.30, metadata=spec(lo=0.0, hi=100.0))
    min_range_m: float = field(default=0.10, metadata=spec(lo=0.0, hi=10.0))
    mixed_value: Literal["energy", "uniform"] = "energy"
    impulse_range: Literal["before_target", "anywhere"] = "before_target"

    @property
    def scale(self) -> float:
        """Device units per metre: 100 (cm) or 1000 (mm)."""
        return 100.0 if self.units == "cm" else 1000.0

    @property
    def max_range_m(self) -> float:
        """The largest valid range: 81.82 m (cm) or 8.182 m (mm)."""
        return MAX_VALUE / self.scale

    def sigma(self, ranges: np.ndarray, reflectivity: np.ndarray | float = 1.0) -> np.ndarray:
        """σ(ρ, R) in metres (see the class docstring)."""
        rho = np.asarray(ranges, dtype=np.float64)
        refl = np.maximum(np.asarray(reflectivity, dtype=np.float64), 1e-3)
        dark = np.sqrt(np.maximum(1.0, self.sigma_reflectivity_ref / refl))
        return (self.sigma0_m + self.sigma_per_m * np.abs(rho)) * dark

    def footprint_diameter(self, ranges: np.ndarray) -> np.ndarray:
        """Beam diameter (1/e²) at range ρ, metres."""
        return self.footprint_scale * (
            self.aperture_m + np.asarray(ranges) * math.radians(self.divergence_deg)
        )


def quantise(ranges: np.ndarray, units: str) -> np.ndarray:
    """The device's resolution: `np.rint(r * 100) / 100` (cm) or `/ 1000` (mm), exactly, so that
    a value sent over the LMS protocol decodes to the same float."""
    if units == "cm":
        return np.rint(ranges * 100) / 100
    if units == "mm":
        return np.rint(ranges * 1000) / 1000
    msg = f"units must be 'cm' or 'mm', got {units!r}"
    raise InputError(msg)


def footprint_pattern(rings: int) -> tuple[np.ndarray, np.ndarray]:
    """Sub-ray positions in the unit footprint disk and their Gaussian weights.

    Returns (k, 2) offsets (radius 1 = the 1/e² edge) and (k,) weights exp(−2ρ²); offset 0 is
    the centre ray. rings = 0, 1, 2, 3 give k = 1, 7, 19, 37.
    """
    pts = [(0.0, 0.0)]
    for i in range(1, rings + 1):
        rho = 0.85 * i / rings
        n = 6 * i
        phase = 0.5 * (i % 2) * 2 * math.pi / n
        for j in range(n):
            a = phase + 2 * math.pi * j / n
            pts.append((rho * math.cos(a), rho * math.sin(a)))
    off = np.asarray(pts)
    return off, np.exp(-2.0 * (off**2).sum(axis=1))


class Readings(NamedTuple):
    """The simulated readings of n beams and what produced them.

    ranges : (n,) float64 — metres, quantised; NaN where the device reports a code.
    codes : (n,) uint16 — the special value where `ranges` is NaN, else 0.
    labels : (n,) uint8 — `workbench.scan.Label`.
    true_range : (n,) float64 — the centre ray's exact range (NaN: no surface).
    object_id : (n,) int32 — what the centre ray hit (-1 nothing).
    fg, bg : (n,) float64 — energy-weighted near / far depth of an edge footprint; NaN if none.
    fg_object, bg_object : (n,) int32 — the objects on either side of the edge (-1 if none).
    sigma : (n,) float64 — σ used for the reading (metres).
    """

    ranges: np.ndarray
    codes: np.ndarray
    labels: np.ndarray
    true_range: np.ndarray
    object_id: np.ndarray
    fg: np.ndarray
    bg: np.ndarray
    fg_object: np.ndarray
    bg_object: np.ndarray
    sigma: np.ndarray


def _logistic(x: np.ndarray) -> np.ndarray:
    return 0.5 * (1.0 + np.tanh(0.5 * x))


class RayCaster(Protocol):
    """What `simulate_readings` casts the footprints through (`drivers.sim.raycast.Scene`)."""

    def cast_rays(
        self,
        rays: np.ndarray,
        times: np.ndarray | None = None,
        *,
        repeat: int = 1,
        nthreads: int = 0,
    ) -> Hits:
        """rays : (k·n, 6) float32 (origin, unit direction); times : (n,) s, time[i] for rays
        i, i + n, … (`repeat` = k blocks). Hits of (k·n,): t (inf: miss), object_id (-1: none),
        |cos incidence| and reflectivity (0 on a miss)."""
        ...


def draw_randomness(rng: np.random.Generator, n: int) -> tuple[np.ndarray, np.ndarray]:
    """The randomness of n readings: (n, N_UNIFORMS) uniforms in [0, 1), then (n,) standard
    normals, in that order from `rng` (what `SimSource` draws per mirror turn)."""
    uniforms = rng.random((n, N_UNIFORMS))
    normals = rng.standard_normal(n)
    return uniforms, normals


def footprint_rays(
    origins: np.ndarray,
    directions: np.ndarray,
    across: np.ndarray,
    normal: np.ndarray,
    model: BeamModel,
) -> np.ndarray:
    """The sub-rays of each beam's footprint: (k·n, 6) float32, sub-ray-major (rays j·n … j·n +
    n − 1 are sub-ray j of every beam; j = 0 the centre ray), k = len(footprint_pattern(rings)).

    origins, directions, across, normal : (n, 3) — from `drivers.sim.rays.beam_rays`.
    """
    n = len(origins)
    offsets, weights = footprint_pattern(model.footprint_rings)
    k = len(weights)
    half_aperture = 0.5 * model.footprint_scale * model.aperture_m
    half_div = 0.5 * model.footprint_scale * math.radians(model.divergence_deg)
    # sub-ray-major layout (k, n): reductions over the footprint run along the long axis.
    # across and normal are unit vectors perpendicular to the beam and to each other, so a
    # sub-ray's direction d + δ·side has length sqrt(1 + δ²ρ²): no per-ray norm needed
    rays = np.empty((k, n, 6), np.float32)
    stretch = 1.0 / np.sqrt(1.0 + half_div**2 * (offsets**2).sum(axis=1))
    for j, (u_, v_) in enumerate(offsets):
        if u_ == 0.0 and v_ == 0.0:
            rays[j, :, :3] = origins
            rays[j, :, 3:] = directions
            continue
        side = u_ * across + v_ * normal
        rays[j, :, :3] = origins + half_aperture * side
        rays[j, :, 3:] = (directions + half_div * side) * stretch[j]
    return rays.reshape(-1, 6)


def simulate_readings(
    scene: RayCaster,
    origins: np.ndarray,
    directions: np.ndarray,
    across: np.ndarray,
    normal: np.ndarray,
    times: np.ndarray,
    model: BeamModel,
    uniforms: np.ndarray,
    normals: np.ndarray,
    *,
    nthreads: int = 0,
) -> Readings:
    """Cast each beam's footprint through `scene` and turn the hits into LMS readings.

    Parameters
    ----------
    scene : a `RayCaster` (`drivers.sim.raycast.Scene`).
    origins, directions, across, normal : (n, 3) float — from `beam_rays`.
    times : (n,) float — each beam's time (s; moves the pedestrians).
    uniforms, normals : the readings' randomness (`draw_randomness`), see `readings_from_hits`.
    """
    k = len(footprint_pattern(model.footprint_rings)[1])
    rays = footprint_rays(origins, directions, across, normal, model)
    hits = scene.cast_rays(rays, np.asarray(times, dtype=np.float64), repeat=k, nthreads=nthreads)
    return readings_from_hits(hits, model, uniforms, normals)


def readings_from_ranges(
    true_range: np.ndarray,
    model: BeamModel,
    uniforms: np.ndarray,
    normals: np.ndarray,
    *,
    cos_incidence: np.ndarray | float = 1.0,
    reflectivity: np.ndarray | float = 0.5,
    object_id: np.ndarray | int = 0,
) -> Readings:
    """LMS readings of beams whose true range is known (one centre ray each: no footprint, so
    no mixed pixels; `model.footprint_rings` is taken as 0).

    true_range : (n,) metres, NaN or inf where the beam meets nothing (→ no echo, 8191);
    cos_incidence : |cos| of the incidence angle (grazing beams drop out, see `BeamModel`);
    reflectivity : Lambertian, (0, 1] (dark targets: more noise, fewer echoes far away);
    object_id : what each beam hit (kept in `Readings.object_id`);
    uniforms, normals : (n, N_UNIFORMS) and (n,) (`draw_randomness`).
    """
    t = np.asarray(true_range, dtype=np.float64).reshape(-1)
    miss = ~np.isfinite(t)
    n = t.size
    hits = Hits(
        t=np.where(miss, np.inf, t),
        object_id=np.where(miss, -1, np.broadcast_to(object_id, (n,))).astype(np.int32),
        cos_incidence=np.where(miss, 0.0, np.broadcast_to(cos_incidence, (n,))).astype(float),
        reflectivity=np.where(miss, 0.0, np.broadcast_to(reflectivity, (n,))).astype(float),
    )
    if model.footprint_rings:
        from dataclasses import replace

        model = replace(model, footprint_rings=0)
    return readings_from_hits(hits, model, uniforms, normals)


def readings_from_hits(
    hits: Hits, model: BeamModel, uniforms: np.ndarray, normals: np.ndarray
) -> Readings:
    """Turn the hits of n footprints (k·n sub-rays in `footprint_rays`' order, or (k, n)
    arrays) into LMS readings.

    uniforms : (n, N_UNIFORMS) float in [0, 1); normals : (n,) standard normal draws — the
    reading's randomness, drawn by the caller so that it can key it to the mirror turn.

    Label rule: a reading is MIXED (1) when its footprint spans an edge — the largest depth gap
    between sorted sub-ray hits exceeds max(`mixed_min_gap_m`, 4σ) and either separates two
    objects or exceeds `same_surface_gap_m` — and the returned value lies between the near (fg)
    and the far (bg) depth, more than 3σ from both. IMPULSE (2): ambient-light false echoes,
    uniform in [min_range_m, min(true range, impulse_max_m)] at `impulse_rate` (or up to
    impulse_max_m, `impulse_range = "anywhere"`). DROPOUT (3): no
    echo (nothing hit, too little energy for the range and reflectivity, grazing incidence, the
    random `dropout_rate`) → code 8191; dazzle at `dazzle_rate` → 8190; beyond the maximum
    range → 8183.
    """
    _, weights = footprint_pattern(model.footprint_rings)
    k = len(weights)
    size = np.size(hits.t)
    if size % k:
        msg = f"readings_from_hits: {size} hits are not whole footprints of {k} sub-rays"
        raise InputError(msg)
    n = size // k
    uniforms = np.asarray(uniforms, dtype=np.float64)
    normals = np.asarray(normals, dtype=np.float64)
    if uniforms.shape != (n, N_UNIFORMS) or normals.shape != (n,):
        msg = (
            f"readings_from_hits: uniforms must be ({n}, {N_UNIFORMS}) and normals ({n},), got "
            f"{uniforms.shape} and {normals.shape}"
        )
        raise InputError(msg)
    t = np.asarray(hits.t).reshape(k, n)
    obj = np.asarray(hits.object_id).reshape(k, n)
    cos = np.asarray(hits.cos_incidence).reshape(k, n)
    refl = np.asarray(hits.reflectivity).reshape(k, n)
    w = weights[:, None]
    hit = np.isfinite(t)
    t0 = np.where(hit, t, 0.0)
    # misses carry reflectivity 0 and cos 0, hence no energy
    wcos = w * cos
    energy = wcos * refl / np.maximum(t0, 0.5) ** 2
    e_tot = energy.sum(axis=0)
    n_hit = hit.sum(axis=0)
    has = e_tot > 0
    safe_e = np.where(has, e_tot, 1.0)
    r_all = np.einsum("kn,kn->n", energy, t0) / safe_e
    refl_eff = np.where(has, np.einsum("kn,kn->n", energy, refl) / safe_e, 1.0)
    cos_eff = wcos.sum(axis=0) / np.maximum(weights @ hit, 1e-12)

    # the footprint's largest depth gap splits it into a near and a far part; only footprints
    # whose depth spread exceeds the minimum gap can hold an edge
    fg = np.full(n, np.nan)
    bg = np.full(n, np.nan)
    fg_obj = np.full(n, -1, np.int32)
    bg_obj = np.full(n, -1, np.int32)
    edge = np.zeros(n, bool)
    e_near = np.zeros(n)
    e_far = np.zeros(n)
    if k > 1:
        spread = t0.max(axis=0) - t.min(axis=0)
        cand = np.flatnonzero((n_hit >= 2) & (spread > model.mixed_min_gap_m))
    else:
        cand = np.empty(0, np.int64)
    if cand.size:
        tc, oc, ec, nh = t[:, cand].T, obj[:, cand].T, energy[:, cand].T, n_hit[cand]
        nc = cand.size
        rows = np.arange(nc)
        order = np.argsort(tc, axis=1, kind="stable")
        ts = np.take_along_axis(tc, order, axis=1)
        os_ = np.take_along_axis(oc, order, axis=1)
        es = np.take_along_axis(ec, order, axis=1)
        idx = np.arange(k - 1)[None, :]
        with np.errstate(invalid="ignore"):
            gaps = np.where(idx < (nh - 1)[:, None], np.diff(ts, axis=1), -np.inf)
        g = np.argmax(gaps, axis=1)
        gap = gaps[rows, g]
        pos = np.arange(k)[None, :]
        near = (pos <= g[:, None]) & (pos < nh[:, None])
        far = (pos > g[:, None]) & (pos < nh[:, None])
        en = np.where(near, es, 0.0).sum(axis=1)
        ef = np.where(far, es, 0.0).sum(axis=1)
        ts0 = np.where(np.isfinite(ts), ts, 0.0)
        with np.errstate(invalid="ignore", divide="ignore"):
            near_r = np.where(near, es * ts0, 0.0).sum(axis=1) / en
            far_r = np.where(far, es * ts0, 0.0).sum(axis=1) / ef
        a_obj = os_[rows, g]
        b_obj = os_[rows, np.minimum(g + 1, k - 1)]
        sig_near = model.sigma(np.nan_to_num(near_r), refl_eff[cand])
        is_edge = (
            (en > 0)
            & (ef > 0)
            & (gap > np.maximum(model.mixed_min_gap_m, 4.0 * sig_near))
            & ((a_obj != b_obj) | (gap > model.same_surface_gap_m))
        )
        ce = cand[is_edge]
        edge[ce] = True
        e_near[ce], e_far[ce] = en[is_edge], ef[is_edge]
        fg[ce], bg[ce] = near_r[is_edge], far_r[is_edge]
        fg_obj[ce], bg_obj[ce] = a_obj[is_edge], b_obj[is_edge]

    # the returned depth: between near and far at an edge (mixed pixel), else the echo centroid
    with np.errstate(invalid="ignore", divide="ignore"):
        frac_far = np.where(edge, e_far / (e_near + e_far), 0.0)
    mix = edge & (uniforms[:, 0] < model.mixed_prob) & (frac_far > 0.01) & (frac_far < 0.99)
    r = r_all.copy()
    if mix.any() and model.mixed_value == "uniform":
        r[mix] = fg[mix] + uniforms[mix, 1] * (bg[mix] - fg[mix])
    elif mix.any():
        from scipy.special import betaincinv

        m = frac_far[mix]
        kappa = model.mixed_scatter
        u = betaincinv(kappa * m, kappa * (1.0 - m), uniforms[mix, 1])
        r[mix] = fg[mix] + u * (bg[mix] - fg[mix])
    snap = edge & ~mix
    r[snap] = np.where(e_near[snap] >= e_far[snap], fg[snap], bg[snap])
    sigma = model.sigma(r, refl_eff)
    r_noisy = r + sigma * normals

    # detection: energy against the 10 % target at range_10pct_m, and the incidence angle
    e_ref = weights.sum() * 0.1 / model.range_10pct_m**2
    with np.errstate(divide="ignore"):
        p_energy = _logistic(np.log(np.where(has, e_tot, 1e-300) / e_ref) / model.detect_softness)
    alpha = np.degrees(np.arccos(np.clip(cos_eff, 0.0, 1.0)))
    p_graze = _logistic((model.grazing_limit_deg - alpha) / model.grazing_width_deg)
    detected = has & (uniforms[:, 2] < p_energy * p_graze)

    ranges = np.where(detected, r_noisy, np.nan)
    codes = np.where(detected, 0, NO_ECHO).astype(np.uint16)
    labels = np.where(detected, Label.VALID, Label.DROPOUT).astype(np.uint8)
    true_range = np.where(hit[0], t[0], np.nan)

    impulse = uniforms[:, 3] < model.impulse_rate
    if impulse.any():
        target = (
            np.full(n, model.impulse_max_m)
            if model.impulse_range == "anywhere"
            else np.nan_to_num(true_range, nan=model.impulse_max_m)
        )
        top = np.clip(target, model.min_range_m, model.impulse_max_m)
        value = model.min_range_m + uniforms[:, 4] * (top - model.min_range_m)
        ranges = np.where(impulse, value, ranges)
        codes = np.where(impulse, 0, codes).astype(np.uint16)
        labels = np.where(impulse, Label.IMPULSE, labels).astype(np.uint8)
    dazzle = uniforms[:, 5] < model.dazzle_rate
    drop = uniforms[:, 6] < model.dropout_rate
    for mask, code in ((dazzle, DAZZLE), (drop, NO_ECHO)):
        if mask.any():
            ranges = np.where(mask, np.nan, ranges)
            codes = np.where(mask, code, codes).astype(np.uint16)
            labels = np.where(mask, Label.DROPOUT, labels).astype(np.uint8)

    # the device's resolution and range limits
    with np.errstate(invalid="ignore"):
        ranges = quantise(ranges, model.units)
        too_far = ranges * model.scale > MAX_VALUE + 0.5
        too_near = ranges * model.scale < 0.5
    for mask, code in ((too_far, ABOVE_MAX), (too_near, NO_ECHO)):
        if mask.any():
            ranges = np.where(mask, np.nan, ranges)
            codes = np.where(mask, code, codes).astype(np.uint16)
            labels = np.where(mask, Label.DROPOUT, labels).astype(np.uint8)

    with np.errstate(invalid="ignore"):
        s_fg = model.sigma(fg, refl_eff)
        s_bg = model.sigma(bg, refl_eff)
        mixed = (
            (labels == Label.VALID) & edge & (ranges > fg + 3.0 * s_fg) & (ranges < bg - 3.0 * s_bg)
        )
    labels = np.where(mixed, Label.MIXED, labels).astype(np.uint8)
    return Readings(
        ranges=ranges,
        codes=codes,
        labels=labels,
        true_range=true_range,
        object_id=obj[0].astype(np.int32),
        fg=fg,
        bg=bg,
        fg_object=fg_obj,
        bg_object=bg_obj,
        sigma=sigma,
    )
