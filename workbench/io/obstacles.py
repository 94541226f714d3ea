"""The segmented obstacles of a map (eq. 13 memory ≥ 1) as a JSON list and GeoJSON footprints.

Footprints are the exact outlines of each obstacle's cells (unions of `cell`-sized squares),
exterior rings counter-clockwise and holes clockwise (RFC 7946 right-hand rule), in map-frame
metres: x, y of the world frame whose grid origin `MapLayers.origin` is.
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from workbench.atomic import write_text_atomic
from workbench.io.manifest import jsonable

__all__ = [
    "cell_footprint",
    "obstacle_footprints",
    "obstacle_label_grid",
    "obstacle_records",
    "write_obstacles_geojson",
    "write_obstacles_json",
]

FORMAT = "workbench-obstacles/1"


def _has_cell_lists(obstacles: list[dict[str, Any]]) -> bool:
    return bool(obstacles) and all(
        isinstance(ob.get("cells"), list | tuple)
        and all(isinstance(c, list | tuple) and len(c) == 2 for c in ob["cells"])
        for ob in obstacles
    )


def obstacle_label_grid(layers: Any) -> np.ndarray:
    """(n_x, n_y) int32: the id of the obstacle owning each cell, 0 for none.

    Uses each obstacle's `cells` when it lists (m, n) indices; else matches the connected
    components of memory ≥ 1 to the segmentation's `cell_bbox` and `cells` count
    (`workbench.maps.segmentation.segment_obstacles`); a map without an obstacle list gets the
    8-neighbour components in raster order, ids 1, 2, … (`scipy.ndimage.label`).
    """
    grid = np.zeros(layers.shape, np.int32)
    if _has_cell_lists(layers.obstacles):
        for ob in layers.obstacles:
            cells = np.asarray(ob["cells"], np.intp).reshape(-1, 2)
            ok = (
                (cells[:, 0] >= 0)
                & (cells[:, 0] < grid.shape[0])
                & (cells[:, 1] >= 0)
                & (cells[:, 1] < grid.shape[1])
            )
            grid[cells[ok, 0], cells[ok, 1]] = int(ob["id"])
        return grid
    if "memory" not in layers.layers:
        return grid
    from scipy import ndimage

    obstacle_cells = layers.layers["memory"] >= 1
    listed = [
        ob for ob in layers.obstacles if "cell_bbox" in ob and isinstance(ob.get("cells"), int)
    ]
    for connectivity in (2, 1):  # 8-neighbour components first, then 4-neighbour
        labels, _ = ndimage.label(
            obstacle_cells, structure=ndimage.generate_binary_structure(2, connectivity)
        )
        if not listed:
            return labels.astype(np.int32)
        matched = _match_segmentation(labels, listed)
        if matched is not None:
            return matched
    return grid


def _match_segmentation(labels: np.ndarray, listed: list[dict[str, Any]]) -> np.ndarray | None:
    """Give each listed obstacle (id, cells, cell_bbox [m0, m1, n0, n1]) the connected component
    with exactly that box and cell count; None if one does not match."""
    from scipy import ndimage

    counts = np.bincount(labels.ravel())
    boxes = ndimage.find_objects(labels)
    by_key = {}
    for k, box in enumerate(boxes, start=1):
        if box is not None:
            key = (box[0].start, box[0].stop, box[1].start, box[1].stop, int(counts[k]))
            by_key.setdefault(key, k)
    out = np.zeros(labels.shape, np.int32)
    lut = np.zeros(counts.size, np.int32)
    for ob in listed:
        m0, m1, n0, n1 = (int(v) for v in ob["cell_bbox"])
        k = by_key.get((m0, m1, n0, n1, int(ob["cells"])))
        if k is None:
            return None
        lut[k] = int(ob["id"])
    out[...] = lut[labels]
    return out


def obstacle_records(layers: Any) -> list[dict[str, Any]]:
    """The map's obstacle list, JSON-ready; derived from the memory layer when the map has none.

    Each record: id, cells (count), area_m2, bbox [x_min, y_min, x_max, y_max] (m),
    max_height (m, NaN → null), memory (max count), plus whatever the segmentation added.
    """
    grid = obstacle_label_grid(layers)
    given = {int(ob["id"]): ob for ob in layers.obstacles if "id" in ob}
    height = layers.layers.get("height_smoothed", layers.layers["height"])
    memory = layers.layers.get("memory")
    records = []
    ids = sorted(set(np.unique(grid[grid > 0]).tolist()) | set(given))
    for ob_id in ids:
        m, n = np.nonzero(grid == ob_id)
        rec: dict[str, Any] = {"id": int(ob_id)}
        if m.size:
            x0, y0 = layers.origin
            heights = height[m, n]
            rec.update(
                cells=int(m.size),
                area_m2=float(m.size * layers.cell**2),
                bbox=[
                    float(x0 + m.min() * layers.cell),
                    float(y0 + n.min() * layers.cell),
                    float(x0 + (m.max() + 1) * layers.cell),
                    float(y0 + (n.max() + 1) * layers.cell),
                ],
                max_height=float(np.nanmax(heights)) if np.isfinite(heights).any() else None,
                memory=int(memory[m, n].max()) if memory is not None else None,
            )
        for key, value in given.get(ob_id, {}).items():
            if key == "cells" and isinstance(value, list | tuple):
                continue  # the index list stays in the map file; the JSON carries the count
            rec[key] = jsonable(value)
        records.append(rec)
    return records


def cell_footprint(
    cells: np.ndarray, origin: np.ndarray, cell: float
) -> list[list[list[tuple[float, float]]]]:
    """The outline of a set of grid cells as polygons.

    Parameters
    ----------
    cells : (k, 2) int — (m, n) indices (axis 0 world x, axis 1 world y).
    origin : (2,) float — world x, y (m) of the corner of cell [0, 0].
    cell : float — cell size (m).

    Returns
    -------
    polygons : list of polygons, each a list of closed rings (first = exterior, counter-clockwise;
        then holes, clockwise) of (x, y) in metres. Cells touching only at a corner are separate
        polygons; every ring is simple (OGC/GEOS valid: a hole touching its outline at a corner
        is an interior ring that meets the exterior at that point).
    """
    cells = np.asarray(cells, np.int64).reshape(-1, 2)
    if cells.size == 0:
        return []
    # each cell's boundary as counter-clockwise directed edges; inner edges cancel in pairs
    edges: set[tuple[int, int, int, int]] = set()
    for m, n in {(int(a), int(b)) for a, b in cells}:
        corners = [(m, n), (m + 1, n), (m + 1, n + 1), (m, n + 1)]
        for k in range(4):
            (a, b), (c, d) = corners[k], corners[(k + 1) % 4]
            if (c, d, a, b) in edges:
                edges.remove((c, d, a, b))
            else:
                edges.add((a, b, c, d))
    outgoing: dict[tuple[int, int], list[tuple[int, int]]] = {}
    for a, b, c, d in edges:
        outgoing.setdefault((a, b), []).append((c, d))
    rings = []
    while outgoing:
        # start where only one edge leaves, so the first step needs no turn rule
        start = next((v for v, out in outgoing.items() if len(out) == 1), next(iter(outgoing)))
        ring = [start]
        prev, here = None, start
        while True:
            options = outgoing[here]
            if len(options) == 1 or prev is None:
                nxt = options[0]
            else:
                # at a corner where two cells touch diagonally: turn left (keep the cell on the
                # left that we came along), so each ring stays simple
                dx, dy = here[0] - prev[0], here[1] - prev[1]
                left = (here[0] - dy, here[1] + dx)
                nxt = left if left in options else options[0]
            options.remove(nxt)
            if not options:
                del outgoing[here]
            prev, here = here, nxt
            if here == start:
                break
            ring.append(here)
        rings.extend(_drop_collinear(r) for r in _split_at_repeats(ring))
    exteriors = [r for r in rings if _signed_area(r) > 0]
    holes = [r for r in rings if _signed_area(r) < 0]
    polygons: list[list[list[tuple[int, int]]]] = [[r] for r in exteriors]
    for hole in holes:
        # a point just inside the hole: right of its first edge (the cells are on the left)
        (a, b), (c, d) = hole[0], hole[1]
        px, py = (a + c) / 2 + (d - b) * 0.25, (b + d) / 2 - (c - a) * 0.25
        owners = [p for p in polygons if _inside(px, py, p[0])]
        if owners:
            min(owners, key=lambda p: abs(_signed_area(p[0]))).append(hole)
    x0, y0 = float(origin[0]), float(origin[1])
    return [
        [[(x0 + a * cell, y0 + b * cell) for a, b in [*ring, ring[0]]] for ring in poly]
        for poly in polygons
    ]


def _split_at_repeats(ring: list[tuple[int, int]]) -> list[list[tuple[int, int]]]:
    """`ring` cut into simple rings where it passes a vertex twice: at a corner where a hole
    touches the outline, the left turn above carries the outline into the hole; the pieces are
    the exterior and the hole (OGC allows them to touch at that point)."""
    seen: dict[tuple[int, int], int] = {}
    for j, v in enumerate(ring):
        if v in seen:
            i = seen[v]
            return _split_at_repeats(ring[i:j]) + _split_at_repeats(ring[:i] + ring[j:])
        seen[v] = j
    return [ring]


def _drop_collinear(ring: list[tuple[int, int]]) -> list[tuple[int, int]]:
    out = []
    k = len(ring)
    for i in range(k):
        p, q, r = ring[i - 1], ring[i], ring[(i + 1) % k]
        if (q[0] - p[0]) * (r[1] - q[1]) - (q[1] - p[1]) * (r[0] - q[0]) != 0:
            out.append(q)
    return out


def _signed_area(ring: list[tuple[float, float]]) -> float:
    xs = np.array([p[0] for p in ring], float)
    ys = np.array([p[1] for p in ring], float)
    return 0.5 * float(np.sum(xs * np.roll(ys, -1) - np.roll(xs, -1) * ys))


def _inside(px: float, py: float, ring: list[tuple[float, float]]) -> bool:
    inside = False
    k = len(ring)
    for i in range(k):
        (x1, y1), (x2, y2) = ring[i], ring[(i + 1) % k]
        if (y1 > py) != (y2 > py) and px < x1 + (py - y1) * (x2 - x1) / (y2 - y1):
            inside = not inside
    return inside


def write_obstacles_json(path: str | Path, layers: Any) -> Path:
    """The obstacle list with the grid's georeference, as JSON (format workbench-obstacles/1);
    a sparse map (`MapLayers.regions`) adds ``regions``: origin, shape, obstacles of each other
    region."""
    doc = {
        "format": FORMAT,
        "frame": "map",
        "units": "m",
        "origin": [float(v) for v in layers.origin],
        "cell": float(layers.cell),
        "shape": list(layers.shape),
        "obstacles": obstacle_records(layers),
    }
    if getattr(layers, "regions", None):  # a sparse map: each other region on its own grid
        doc["regions"] = [
            {
                "origin": [float(v) for v in r.origin],
                "shape": list(r.shape),
                "obstacles": obstacle_records(r),
            }
            for r in layers.regions
        ]
    return write_text_atomic(path, json.dumps(doc, indent=2, allow_nan=False) + "\n")


def obstacle_footprints(layers: Any) -> list[tuple[dict[str, Any], list[Any]]]:
    """(record, polygons in map metres) of every obstacle: `obstacle_records` and the outline of
    its cells (`cell_footprint`)."""
    grid = obstacle_label_grid(layers)
    out = []
    for rec in obstacle_records(layers):
        m, n = np.nonzero(grid == rec["id"])
        out.append((rec, cell_footprint(np.column_stack([m, n]), layers.origin, layers.cell)))
    return out


def write_obstacles_geojson(path: str | Path, layers: Any) -> Path:
    """One GeoJSON Feature per obstacle: its cell outline as a (Multi)Polygon (RFC 7946).

    The map must be georeferenced (`workbench.io.georef`): GeoJSON is WGS 84 longitude/latitude
    (RFC 7946 allows nothing else; pyproj converts), with no `crs` member. A map in its local
    frame is a `FormatError` pointing to --crs or the GeoPackage, which carries the local frame
    (local metres in a GeoJSON are read as degrees: the map lands in the Gulf of Guinea).
    """
    from workbench.io.errors import FormatError
    from workbench.io.georef import georef_of

    georef = georef_of(layers)
    if georef.is_local:
        msg = (
            f"{path}: GeoJSON is WGS 84 longitude/latitude (RFC 7946) and this map is in its local "
            "frame; give --crs EPSG:N (and --origin E,N[,HEADING]) to place it on the Earth, or "
            "write a GeoPackage (.gpkg), which keeps the local frame"
        )
        raise FormatError(msg, path=path, field="crs")

    def project(polygon: list[list[tuple[float, float]]]) -> list[list[tuple[float, float]]]:
        out = []
        for ring in polygon:
            xy = np.asarray(ring, np.float64).reshape(-1, 2)
            a, b = georef.to_lonlat(xy[:, 0], xy[:, 1])
            out.append(list(zip(np.ravel(a).tolist(), np.ravel(b).tolist(), strict=True)))
        return out

    features = []
    for rec, polygons in obstacle_footprints(layers):
        polygons = [project(p) for p in polygons]
        if not polygons:
            geometry = None
        elif len(polygons) == 1:
            geometry = {"type": "Polygon", "coordinates": _coords(polygons[0])}
        else:
            geometry = {"type": "MultiPolygon", "coordinates": [_coords(p) for p in polygons]}
        features.append(
            {"type": "Feature", "id": rec["id"], "geometry": geometry, "properties": rec}
        )
    doc: dict[str, Any] = {"type": "FeatureCollection", "features": features}
    return write_text_atomic(path, json.dumps(doc, indent=1, allow_nan=False) + "\n")


def _coords(polygon: list[list[tuple[float, float]]]) -> list[list[list[float]]]:
    return [[[round(x, 9), round(y, 9)] for x, y in ring] for ring in polygon]
