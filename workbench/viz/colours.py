"""Colour maps and scales of every picture: the cloud colour modes, the height ramps, legends.

Colour modes: `height` (height above the ground; artifact points of a labelled cloud in their
class colours), `keep` (the filter decision; per artifact class when the cloud is labelled),
`label` (ground truth), `class` (obstacle map class, eq. 13).

Height colours are a `HeightScale`: heights relative to the ground (the densest 2 cm height band:
in a scan of a yard or a room most points are ground), between two percentiles of the data (2–98
for clouds, 1–99 for map cells), so a few far impulses do not set the range, on an asinh ramp that
is linear within ±5 cm of the ground and logarithmic beyond: 3, 5, 10, 20 and 40 cm boxes get
distinct colours beside a 1 m wall, which a linear ramp up to the wall would leave in one.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from workbench.errors import InputError

__all__ = [
    "BACKGROUND",
    "CLASS_COLOURS",
    "COLOR_MODES",
    "FALSE_REMOVAL",
    "GREY",
    "KEPT",
    "LABEL_COLOURS",
    "MISSED",
    "OBSTACLE_RGBA",
    "REMOVED",
    "UNKNOWN_GREY",
    "HeightScale",
    "Legend",
    "cloud_colours",
    "fmt_m",
    "ground_level",
    "height_colours",
    "height_range",
    "height_scale",
    "hex_rgb",
    "ramp",
]

COLOR_MODES = ("height", "keep", "label", "class")
BACKGROUND = (1.0, 1.0, 1.0)

GREY = (0.62, 0.64, 0.68)
KEPT = (0.29, 0.47, 0.71)
REMOVED = (0.84, 0.15, 0.16)
MISSED = (0.89, 0.47, 0.76)
FALSE_REMOVAL = (0.05, 0.05, 0.05)
CLASS_COLOURS = {0: (0.75, 0.75, 0.75), 1: (0.45, 0.70, 0.42), 2: (0.84, 0.15, 0.16)}
#: one colour per ground-truth label (workbench.scan.LABEL_NAMES), shared by every picture
LABEL_COLOURS = {
    0: "#8c8c8c",  # valid
    1: "#ff7f0e",  # mixed pixel
    2: "#d62728",  # impulse
    3: "#1f77b4",  # dropout
    4: "#9467bd",  # garbled
}
UNKNOWN_GREY = "#d0d0d0"
#: obstacle cells (memory ≥ 1) on map meshes, RGBA uint8
OBSTACLE_RGBA = (220, 40, 40, 255)


#: the asinh ramp is linear within this many metres of the ground (the paper's 5 cm steps)
LINEAR_WIDTH = 0.05
#: candidate ticks of a height ramp (m above the ground)
_TICKS = (-2.0, -1.0, -0.5, -0.2, -0.1, -0.05, 0.0, 0.05, 0.1, 0.2, 0.5, 1.0, 2.0, 5.0, 10.0, 20.0)


def fmt_m(value: float, digits: int = 2) -> str:
    """A length in metres for a label: no "-0.00" (a negative zero reads as a sign error)."""
    text = f"{value:.{digits}f}"
    return text[1:] if text.startswith("-") and float(text) == 0 else text


@dataclass(frozen=True)
class HeightScale:
    """Height colours: ground-relative heights `lo` … `hi` (m) on `cmap` through an asinh ramp.

    ground : z (m) of the ground; lo, hi : the ramp's ends in metres above the ground;
    linear_width : m — the ramp is linear within this of the ground, logarithmic beyond.
    """

    ground: float
    lo: float
    hi: float
    cmap: str = "viridis"
    linear_width: float = LINEAR_WIDTH
    percentiles: tuple[float, float] = (2.0, 98.0)

    def norm(self) -> Any:
        """The matplotlib norm of the ramp (for ground-relative values)."""
        from matplotlib.colors import AsinhNorm

        return AsinhNorm(linear_width=self.linear_width, vmin=self.lo, vmax=self.hi)

    def position(self, height_above_ground: np.ndarray) -> np.ndarray:
        """Where ground-relative heights fall on the ramp, 0 … 1 (clipped; NaN stays NaN)."""
        a = np.arcsinh(np.asarray(height_above_ground, np.float64) / self.linear_width)
        a0, a1 = np.arcsinh(self.lo / self.linear_width), np.arcsinh(self.hi / self.linear_width)
        return np.clip((a - a0) / (a1 - a0 if a1 > a0 else 1.0), 0.0, 1.0)

    def colours(self, z: np.ndarray) -> np.ndarray:
        """(n, 3) rgb in [0, 1] of absolute heights `z` (m); NaN grey."""
        from matplotlib import colormaps

        t = self.position(np.asarray(z, np.float64) - self.ground)
        rgb = colormaps[self.cmap](np.nan_to_num(t))[..., :3]
        rgb[~np.isfinite(t)] = GREY
        return rgb

    def ticks(self, min_gap: float = 0.1) -> list[tuple[float, float]]:
        """(value m above ground, ramp position) of round heights on the ramp, the ends first,
        at least `min_gap` of the ramp apart."""
        chosen: list[tuple[float, float]] = []
        inner = [v for v in _TICKS if self.lo < v < self.hi]
        # the ground first, then the ramp's ends, then round heights nearest the ground first
        order = [v for v in inner if v == 0.0] + [self.hi, self.lo]
        order += sorted((v for v in inner if v != 0.0), key=abs)
        for v in order:
            t = float(self.position(np.array(v)))
            gap = min_gap * (1.6 if v in (self.lo, self.hi) else 1.0)  # an end is a long label
            if all(abs(t - c) >= gap for _, c in chosen):
                chosen.append((v, t))
        return sorted(chosen, key=lambda p: p[1])

    @property
    def label(self) -> str:
        return f"height above ground (m), ground z = {fmt_m(self.ground)} m"


def ground_level(z: np.ndarray, bin_m: float = 0.02) -> float:
    """The ground's z (m): the middle of the densest `bin_m` band of the finite heights within
    their 1st … 99th percentiles (most points of a ground scan are ground); 0 for no data."""
    z = np.asarray(z, np.float64)
    z = z[np.isfinite(z)]
    if z.size == 0:
        return 0.0
    lo, hi = np.percentile(z, [1, 99])
    z = z[(z >= lo) & (z <= hi)]
    edges = np.arange(lo, hi + bin_m, bin_m) if hi - lo > bin_m else np.array([lo, lo + bin_m])
    counts, edges = np.histogram(z, bins=edges)
    k = int(np.argmax(counts))
    centre = (edges[k] + edges[k + 1]) / 2
    band = z[np.abs(z - centre) <= bin_m]  # the peak bin and half a bin either side
    return float(np.median(band)) if band.size else float(np.median(z))


def height_scale(
    z: np.ndarray,
    percentiles: tuple[float, float] = (2.0, 98.0),
    *,
    cmap: str = "viridis",
    ground: float | None = None,
) -> HeightScale:
    """The `HeightScale` of heights `z` (m): the ground from `ground_level` (or given), the range
    the `percentiles` of the heights above it, widened to include the ground itself."""
    z = np.asarray(z, np.float64)
    finite = z[np.isfinite(z)]
    g = ground_level(finite) if ground is None else float(ground)
    if finite.size == 0:
        return HeightScale(g, -LINEAR_WIDTH, 1.0, cmap, percentiles=percentiles)
    lo, hi = (float(v) - g for v in np.percentile(finite, percentiles))
    lo, hi = min(lo, -0.01), max(hi, 0.01)
    return HeightScale(g, lo, hi, cmap, percentiles=tuple(percentiles))


@dataclass(frozen=True)
class Legend:
    """What a picture's colours mean: swatches and, for a ramp, its range and name (and, for a
    height ramp, its `HeightScale`: non-linear ticks)."""

    title: str
    swatches: tuple[tuple[str, tuple[float, float, float]], ...] = ()
    ramp: tuple[str, float, float, str] | None = None  # (cmap, lo, hi, label)
    scale: HeightScale | None = None
    notes: tuple[str, ...] = ()


def ramp(values: np.ndarray, cmap: str = "viridis") -> tuple[np.ndarray, float, float]:
    """(n, 3) rgb in [0, 1] of `values` on `cmap` between their 2nd and 98th percentiles, and
    that (lo, hi); NaN values are grey."""
    from matplotlib import colormaps

    finite = values[np.isfinite(values)]
    if finite.size == 0:
        return np.tile(GREY, (values.size, 1)), 0.0, 1.0
    lo, hi = (float(v) for v in np.percentile(finite, [2, 98]))
    hi = hi if hi > lo else lo + 1e-3
    t = np.clip((values - lo) / (hi - lo), 0, 1)
    return colormaps[cmap](np.nan_to_num(t))[:, :3], lo, hi


def cloud_colours(
    cloud: dict[str, np.ndarray], color: str = "height", *, layers: Any = None
) -> tuple[np.ndarray, np.ndarray, Legend]:
    """Per-point colours for a colour mode.

    Returns rgb (n_points, 3) float in [0, 1], `highlight` (n_points,) bool (points drawn larger:
    the removed and mislabelled ones) and the legend.
    """
    from workbench.scan import LABEL_NAMES

    n = np.shape(cloud["x"])[0]
    highlight = np.zeros(n, bool)
    label_rgb = {k: hex_rgb(c) for k, c in LABEL_COLOURS.items()}
    labels = np.asarray(cloud["label"]) if "label" in cloud else np.full(n, 255, np.uint8)
    labelled = bool((labels != 255).any())
    if color == "height":
        z = np.asarray(cloud["z"], np.float64)
        artifact = labelled & (labels != 0) & (labels != 255)
        scale = height_scale(z[~artifact] if (~artifact).any() else z)
        rgb = scale.colours(z)
        swatches = []
        # labelled (simulated) clouds: the artifact points in their class colours, drawn larger,
        # so impulses floating in the air are marked, not coloured as if they were obstacles
        for code in sorted(set(np.unique(labels[artifact]).tolist())):
            sel = labels == code
            rgb[sel] = label_rgb.get(code, REMOVED)
            swatches.append((f"{LABEL_NAMES.get(code, code)} ({int(sel.sum())})", label_rgb[code]))
        highlight = artifact
        legend = Legend(
            "colour: height above ground" + (" · artifacts by class" if swatches else ""),
            tuple(swatches),
            ramp=(scale.cmap, scale.ground + scale.lo, scale.ground + scale.hi, scale.label),
            scale=scale,
        )
        return rgb, highlight, legend
    if color == "keep":
        if "keep" not in cloud:
            msg = "colour 'keep' needs a 'keep' field (run a filter first)"
            raise InputError(msg)
        keep = np.asarray(cloud["keep"]) != 0
        if not labelled:
            rgb = np.where(keep[:, None], KEPT, REMOVED)
            highlight = ~keep
            swatches = (
                (f"kept ({int(keep.sum())})", KEPT),
                (f"removed ({int((~keep).sum())})", REMOVED),
            )
            return rgb, highlight, Legend("colour: filter decision", swatches)
        valid = labels == 0
        rgb = np.tile(GREY, (n, 1))
        swatches = [(f"kept valid ({int((keep & valid).sum())})", GREY)]
        for code in sorted(set(np.unique(labels[~keep & ~valid]).tolist()) - {255}):
            sel = ~keep & (labels == code)
            rgb[sel] = label_rgb.get(code, REMOVED)
            swatches.append(
                (f"removed {LABEL_NAMES.get(code, code)} ({int(sel.sum())})", label_rgb[code])
            )
        sel = ~keep & valid
        rgb[sel] = FALSE_REMOVAL
        swatches.append((f"removed valid ({int(sel.sum())})", FALSE_REMOVAL))
        sel = keep & ~valid & (labels != 255)
        rgb[sel] = MISSED
        swatches.append((f"kept artifact ({int(sel.sum())})", MISSED))
        highlight = ~(keep & valid)
        return rgb, highlight, Legend("colour: filter decision by true class", tuple(swatches))
    if color == "label":
        if not labelled:
            msg = "colour 'label' needs ground-truth labels (simulated data)"
            raise InputError(msg)
        rgb = np.tile(GREY, (n, 1))
        swatches = []
        for code in sorted(set(np.unique(labels).tolist()) - {255}):
            sel = labels == code
            rgb[sel] = label_rgb.get(code, GREY)
            swatches.append((f"{LABEL_NAMES.get(code, code)} ({int(sel.sum())})", label_rgb[code]))
        highlight = labels != 0
        return rgb, highlight, Legend("colour: ground truth", tuple(swatches))
    if color == "class":
        if "class" in cloud:
            point_class = np.asarray(cloud["class"])
        elif layers is not None:
            from workbench.io.clouds import classify_points

            point_class, _ = classify_points(cloud, layers)
        else:
            msg = "colour 'class' needs a 'class' field or a map (layers=...)"
            raise InputError(msg)
        from workbench.io.clouds import POINT_CLASSES

        rgb = np.array([CLASS_COLOURS.get(int(c), GREY) for c in range(3)])[
            np.clip(point_class, 0, 2)
        ]
        swatches = tuple(
            (f"{POINT_CLASSES[c]} ({int((point_class == c).sum())})", CLASS_COLOURS[c])
            for c in range(3)
        )
        highlight = point_class == 2
        return rgb, highlight, Legend("colour: obstacle map class", swatches)
    msg = f"colour must be one of {', '.join(COLOR_MODES)}, got {color!r}"
    raise InputError(msg)


def hex_rgb(code: str) -> tuple[float, float, float]:
    code = code.lstrip("#")
    return tuple(int(code[i : i + 2], 16) / 255 for i in (0, 2, 4))  # type: ignore[return-value]


#: percentiles of map cell heights that set a map's height ramp
MAP_PERCENTILES = (1.0, 99.0)


def height_range(height: np.ndarray) -> tuple[float, float]:
    """(lo, hi) z (m) of a map's colour ramp (`height_scale` of the cells, 1st–99th
    percentiles), so a few tall cells (walls) do not flatten the ground into one colour."""
    h = np.asarray(height, np.float64)
    if not np.isfinite(h).any():
        return 0.0, 1.0
    scale = height_scale(h, MAP_PERCENTILES)
    return scale.ground + scale.lo, scale.ground + scale.hi


def height_colours(height: np.ndarray, memory: np.ndarray | None = None) -> np.ndarray:
    """(n, 4) uint8 RGBA: the map `height_scale` ramp (ground-relative, asinh), obstacles
    (memory ≥ 1) red."""
    h = np.asarray(height, np.float64)
    scale = height_scale(h, MAP_PERCENTILES)
    rgba = np.full((h.size, 4), 255, np.uint8)
    rgba[:, :3] = np.round(scale.colours(h.ravel()) * 255).astype(np.uint8)
    if memory is not None:
        rgba[np.asarray(memory).ravel() >= 1] = OBSTACLE_RGBA
    return rgba
