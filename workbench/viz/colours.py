"""Colour maps and scales of every picture: the cloud colour modes, the height ramps, legends.

Colour modes: `height` (z ramp), `keep` (the filter decision; per artifact class when the cloud is
labelled), `label` (ground truth), `class` (obstacle map class, eq. 13). A ramp's range is a pair
of percentiles of the data (2–98 for clouds, 1–99 for map heights), so a few far or tall points
do not flatten the rest into one colour.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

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
    "Legend",
    "cloud_colours",
    "height_colours",
    "height_range",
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


@dataclass(frozen=True)
class Legend:
    """What a picture's colours mean: swatches and, for a ramp, its range and name."""

    title: str
    swatches: tuple[tuple[str, tuple[float, float, float]], ...] = ()
    ramp: tuple[str, float, float, str] | None = None  # (cmap, lo, hi, label)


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
        rgb, lo, hi = ramp(np.asarray(cloud["z"], np.float64))
        return rgb, highlight, Legend("colour: height z", ramp=("viridis", lo, hi, "z (m)"))
    if color == "keep":
        if "keep" not in cloud:
            msg = "colour 'keep' needs a 'keep' field (run a filter first)"
            raise ValueError(msg)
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
            raise ValueError(msg)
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
            raise ValueError(msg)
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
    raise ValueError(msg)


def hex_rgb(code: str) -> tuple[float, float, float]:
    code = code.lstrip("#")
    return tuple(int(code[i : i + 2], 16) / 255 for i in (0, 2, 4))  # type: ignore[return-value]


def height_range(height: np.ndarray) -> tuple[float, float]:
    """(lo, hi) of the colour ramp: the 1st and 99th percentiles, so a few tall cells (walls)
    do not flatten the ground into one colour."""
    h = np.asarray(height, np.float64)
    if not np.isfinite(h).any():
        return 0.0, 1.0
    lo, hi = (float(v) for v in np.nanpercentile(h, [1, 99]))
    return lo, (hi if hi > lo else lo + 1e-3)


def height_colours(height: np.ndarray, memory: np.ndarray | None = None) -> np.ndarray:
    """(n, 4) uint8 RGBA: a perceptual ramp over the height range, obstacles (memory ≥ 1) red."""
    from matplotlib import colormaps

    h = np.asarray(height, np.float64)
    lo, hi = height_range(h)
    t = np.clip((h - lo) / (hi - lo if hi > lo else 1.0), 0, 1)
    rgba = (colormaps["viridis"](np.nan_to_num(t)) * 255).astype(np.uint8)
    if memory is not None:
        rgba[np.asarray(memory) >= 1] = OBSTACLE_RGBA
    return rgba
