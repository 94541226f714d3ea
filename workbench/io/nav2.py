"""The obstacle map as a Nav2 map_server map: a YAML file and its image. By default the
segmentation for avoidance (the ``avoidance`` layer, `workbench.maps.avoidance`: closed obstacle
regions, drop-offs) where the map has one, else the eq. (13) memory; ``layer="memory"`` writes
the raw memory.

map_server reads pixel value x (0–255) as shade s = x/255 and occupancy p = 1 − s (negate 0);
trinary mode: occupied if p > occupied_thresh, free if p < free_thresh, else unknown. The pixels
written here (0 occupied, 254 free, 205 unknown) give p = 1.0, 0.004 and 0.196, so the default
thresholds 0.65 / 0.1 give back exactly memory ≥ 1 → occupied, 0 → free, −1 → unknown (the
usual 0.25 would read 205 as free: Nav2 #5278). Raw mode stores occupancy 0–100 itself (255 =
unknown) and scale mode a grey level with alpha = unknown; both carry the memory count as
occupancy = round(100 · memory / memory_cap).
"""

from __future__ import annotations

from pathlib import Path
from typing import Any

import numpy as np

from workbench.atomic import atomic_path, write_bytes_atomic, write_text_atomic
from workbench.io.errors import FormatError
from workbench.io.rasters import from_north_up, north_up

__all__ = [
    "FREE",
    "OCCUPIED",
    "UNKNOWN",
    "Nav2Error",
    "exported_occupancy",
    "map_server_occupancy",
    "memory_occupancy",
    "read_nav2",
    "write_nav2",
]

#: trinary pixel values (the ones Nav2's own map_saver writes)
OCCUPIED, FREE, UNKNOWN = 0, 254, 205
MODES = ("trinary", "raw", "scale")


class Nav2Error(FormatError):
    """Inconsistent thresholds or an unreadable map YAML/image; names the file and key."""


def map_server_occupancy(
    shade: np.ndarray,
    *,
    mode: str,
    occupied_thresh: float,
    free_thresh: float,
    negate: bool = False,
    opaque: np.ndarray | None = None,
) -> np.ndarray:
    """map_server's pixel → OccupancyGrid rule (nav2_map_server map_io.cpp, loadMapFromFile).

    shade : (...) float — pixel brightness in [0, 1] (mean of the colour channels / 255).
    opaque : (...) bool — alpha is fully opaque (scale mode); None = all opaque.
    Returns (...) int8 — 100 occupied, 0 free, −1 unknown, or 0–100 (scale, raw).
    """
    shade = np.asarray(shade, np.float64)
    occ = shade if negate else 1.0 - shade
    if mode == "trinary":
        return np.where(occupied_thresh < occ, 100, np.where(occ < free_thresh, 0, -1)).astype(
            np.int8
        )
    if mode == "scale":
        between = np.rint((occ - free_thresh) / (occupied_thresh - free_thresh) * 100.0)
        out = np.where(occupied_thresh < occ, 100, np.where(occ < free_thresh, 0, between))
        if opaque is not None:
            out = np.where(opaque, out, -1)
        return out.astype(np.int8)
    if mode == "raw":
        value = np.round(shade * 255)
        return np.where((value >= 0) & (value <= 100), value, -1).astype(np.int8)
    msg = f"map mode must be one of {', '.join(MODES)}, got {mode!r}"
    raise Nav2Error(msg)


def memory_occupancy(memory: np.ndarray, *, memory_cap: int = 9) -> np.ndarray:
    """Obstacle memory (−1 unknown, 0 free, 1 … cap) → occupancy −1 / 0 … 100 (int8)."""
    memory = np.asarray(memory)
    occ = np.rint(100.0 * np.clip(memory, 0, memory_cap) / memory_cap)
    return np.where(memory < 0, -1, occ).astype(np.int8)


def _pgm(image: np.ndarray, comment: str) -> bytes:
    n_rows, n_cols = image.shape
    head = f"P5\n# {comment}\n{n_cols} {n_rows}\n255\n".encode("ascii")
    return head + np.ascontiguousarray(image, np.uint8).tobytes()


def write_nav2(
    path: str | Path,
    layers: Any,
    *,
    mode: str = "trinary",
    occupied_thresh: float | None = None,
    free_thresh: float | None = None,
    memory_cap: int = 9,
    layer: str | None = None,
) -> tuple[list[Path], dict[str, Any]]:
    """Write `path` (.yaml) and its image (.pgm; .png with alpha in scale mode) for map_server.

    Parameters
    ----------
    layers : MapLayers with a `memory` layer (eq. 13: −1 unknown, 0 free, ≥ 1 obstacle) and
        optionally an `avoidance` layer (the same values, closed for a planner).
    layer : the layer to write: None = ``avoidance`` when the map has it, else ``memory``.
    mode : {'trinary', 'raw', 'scale'} — trinary: occupied / free / unknown; raw and scale: the
        memory count as occupancy round(100 · memory / memory_cap).
    occupied_thresh, free_thresh : defaults 0.65 / 0.1 (trinary), 1.0 / 0.0 (scale, raw). They
        are checked against the pixel values: writing fails rather than produce a map that
        map_server would read differently.

    Returns the files written (YAML first) and {mode, thresholds, origin, occupancy_per_count}.
    The YAML `origin` is the map-frame pose of the lower-left pixel's corner = `layers.origin`.
    """
    path = Path(path)
    if mode not in MODES:
        msg = f"{path}: map mode must be one of {', '.join(MODES)}, got {mode!r}"
        raise Nav2Error(msg, path=path)
    if layer is None:
        layer = "avoidance" if "avoidance" in layers.layers else "memory"
    if layer not in ("avoidance", "memory") or layer not in layers.layers:
        msg = (
            f"{path}: the map has no {layer!r} layer to write as an obstacle map "
            "(layer must be 'avoidance' or 'memory', eq. 13)"
        )
        raise Nav2Error(msg, path=path)
    occupied_thresh = (
        (0.65 if mode == "trinary" else 1.0) if occupied_thresh is None else occupied_thresh
    )
    free_thresh = (0.1 if mode == "trinary" else 0.0) if free_thresh is None else free_thresh
    if not 0.0 <= free_thresh < occupied_thresh <= 1.0:
        msg = f"{path}: need 0 <= free_thresh < occupied_thresh <= 1, got {free_thresh} / {occupied_thresh}"
        raise Nav2Error(msg, path=path)
    memory = north_up(layers.layers[layer])
    if mode == "trinary":
        want = np.where(memory >= 1, 100, np.where(memory == 0, 0, -1)).astype(np.int8)
        pixels = np.where(memory >= 1, OCCUPIED, np.where(memory == 0, FREE, UNKNOWN)).astype(
            np.uint8
        )
        opaque = None
    else:
        want = memory_occupancy(memory, memory_cap=memory_cap)
        if mode == "raw":
            pixels = np.where(want < 0, 255, want).astype(np.uint8)
            opaque = None
        else:
            pixels = np.rint(255.0 * (100.0 - want.astype(np.float64)) / 100.0).astype(np.uint8)
            opaque = want >= 0
            pixels = np.where(opaque, pixels, 128).astype(np.uint8)
    got = map_server_occupancy(
        pixels / 255.0,
        mode=mode,
        occupied_thresh=occupied_thresh,
        free_thresh=free_thresh,
        opaque=opaque,
    )
    if not np.array_equal(got, want):
        bad = np.argwhere(got != want)[0]
        msg = (
            f"{path}: thresholds occupied {occupied_thresh} / free {free_thresh} make map_server read "
            f"pixel {int(pixels[tuple(bad)])} as {int(got[tuple(bad)])}, not {int(want[tuple(bad)])} "
            f"(mode {mode}); with pixels {OCCUPIED}/{FREE}/{UNKNOWN} use free_thresh < 0.196 < occupied_thresh"
        )
        raise Nav2Error(msg, path=path)
    image_path = path.with_suffix(".png" if mode == "scale" else ".pgm")
    what = "segmentation for avoidance" if layer == "avoidance" else "obstacle memory"
    comment = f"workbench {what}, mode {mode}, north up"
    if mode == "scale":
        from PIL import Image

        rgba = np.dstack([pixels, pixels, pixels, np.where(opaque, 255, 0).astype(np.uint8)])
        with atomic_path(image_path) as tmp:
            Image.fromarray(rgba, mode="RGBA").save(tmp, format="PNG")
    else:
        write_bytes_atomic(image_path, _pgm(pixels, comment))
    x0, y0 = (float(v) for v in layers.origin)
    per_count = 100.0 / memory_cap
    lines = [
        f"# {comment}; {layers.shape[0]} x {layers.shape[1]} cells of {layers.cell} m",
    ]
    if mode != "trinary":
        lines.append(
            f"# occupancy = round({per_count:.6g} * obstacle memory count), cap {memory_cap}"
        )
    lines += [
        f"image: {image_path.name}",
        f"mode: {mode}",
        f"resolution: {float(layers.cell)!r}",
        f"origin: [{x0!r}, {y0!r}, 0.0]",
        "negate: 0",
        f"occupied_thresh: {float(occupied_thresh)!r}",
        f"free_thresh: {float(free_thresh)!r}",
    ]
    write_text_atomic(path, "\n".join(lines) + "\n")
    info = {
        "layer": layer,
        "mode": mode,
        "occupied_thresh": occupied_thresh,
        "free_thresh": free_thresh,
        "negate": 0,
        "origin": [x0, y0, 0.0],
        "resolution": float(layers.cell),
        "image": image_path.name,
    }
    if mode != "trinary":
        info["occupancy_per_count"] = per_count
    return [path, image_path], info


def _read_image(path: Path) -> tuple[np.ndarray, np.ndarray | None]:
    """(rows, cols) shade in [0, 1] and the opaque mask (None without alpha)."""
    data = path.read_bytes()
    if data[:2] == b"P5":
        tokens, pos = [], 2
        while len(tokens) < 3:
            while data[pos : pos + 1].isspace():
                pos += 1
            if data[pos : pos + 1] == b"#":
                pos = data.index(b"\n", pos) + 1
                continue
            end = pos
            while not data[end : end + 1].isspace():
                end += 1
            tokens.append(int(data[pos:end]))
            pos = end
        width, height, maxval = tokens
        pos += 1
        if maxval > 255:
            msg = f"{path}: 16-bit PGM is not supported (maxval {maxval})"
            raise Nav2Error(msg, path=path)
        pixels = np.frombuffer(data, np.uint8, count=width * height, offset=pos)
        return pixels.reshape(height, width) / maxval, None
    from PIL import Image

    with Image.open(path) as img:
        arr = np.asarray(img.convert("RGBA")).astype(np.float64)
    return arr[..., :3].mean(axis=2) / 255.0, arr[..., 3] == 255


def read_nav2(path: str | Path) -> tuple[np.ndarray, dict[str, Any]]:
    """Load a map_server YAML + image as map_server would: (n_x, n_y) int8 occupancy (axis 0 = x)
    and the YAML's keys (origin, resolution, mode, thresholds, negate)."""
    import yaml

    path = Path(path)
    try:
        doc = yaml.safe_load(path.read_text())
    except (OSError, yaml.YAMLError) as err:
        msg = f"{path}: unreadable map YAML: {err}"
        raise Nav2Error(msg, path=path) from err
    for key in ("image", "resolution", "origin", "occupied_thresh", "free_thresh", "negate"):
        if not isinstance(doc, dict) or key not in doc:
            msg = f"{path}: map YAML lacks key {key!r}"
            raise Nav2Error(msg, path=path)
    image = Path(doc["image"])
    if not image.is_absolute():
        image = path.parent / image
    shade, opaque = _read_image(image)
    occupancy = map_server_occupancy(
        shade,
        mode=doc.get("mode", "trinary"),
        occupied_thresh=float(doc["occupied_thresh"]),
        free_thresh=float(doc["free_thresh"]),
        negate=bool(doc["negate"]),
        opaque=opaque,
    )
    return from_north_up(occupancy), doc


def exported_occupancy(
    layers: Any, directory: str | Path | None = None, **options: Any
) -> tuple[np.ndarray, dict[str, Any]]:
    """`layers` written as ``obstacles.yaml`` (`write_nav2`, `options`) into `directory` (a
    temporary one when None) and read back as map_server reads it (`read_nav2`): the map a
    Nav2 planner would plan on, for `workbench.metrics.planner_metrics`."""
    import tempfile

    if directory is not None:
        path = Path(directory) / "obstacles.yaml"
        write_nav2(path, layers, **options)
        return read_nav2(path)
    with tempfile.TemporaryDirectory(prefix="workbench-nav2-") as tmp:
        path = Path(tmp) / "obstacles.yaml"
        write_nav2(path, layers, **options)
        return read_nav2(path)
