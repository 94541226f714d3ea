"""Obstacle footprints (cell outlines with holes) and the obstacle JSON and GeoJSON exports."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest

from tests.workbench.conftest import CELL, ORIGIN
from workbench.io import export
from workbench.io.obstacles import cell_footprint, obstacle_records


def _inside(px: float, py: float, rings) -> bool:
    """Even-odd rule over all rings of a polygon (exterior and holes)."""
    inside = False
    for ring in rings:
        for (x1, y1), (x2, y2) in itertools.pairwise(ring):
            if (y1 > py) != (y2 > py) and px < x1 + (py - y1) * (x2 - x1) / (y2 - y1):
                inside = not inside
    return inside


def _area(ring) -> float:
    xs, ys = np.array(ring).T
    return 0.5 * float(np.sum(xs[:-1] * ys[1:] - xs[1:] * ys[:-1]))


def test_footprint_contains_exactly_the_cells(rng) -> None:
    cells = np.argwhere(rng.random((12, 9)) < 0.45)
    polygons = cell_footprint(cells, np.array([0.5, -2.0]), 0.1)
    member = {tuple(c) for c in cells.tolist()}
    for m in range(-1, 13):
        for n in range(-1, 10):
            px, py = 0.5 + (m + 0.5) * 0.1, -2.0 + (n + 0.5) * 0.1
            hits = sum(_inside(px, py, poly) for poly in polygons)
            assert hits == ((m, n) in member), (m, n)
    total = sum(_area(r) for poly in polygons for r in poly)
    assert total == pytest.approx(len(member) * 0.01)
    for poly in polygons:
        assert _area(poly[0]) > 0 and all(_area(h) < 0 for h in poly[1:])


def test_cells_touching_at_a_corner_are_two_polygons_and_a_ring_has_a_hole() -> None:
    assert len(cell_footprint(np.array([[0, 0], [1, 1]]), np.zeros(2), 1.0)) == 2
    ring = [(m, n) for m in range(3) for n in range(3) if (m, n) != (1, 1)]
    (poly,) = cell_footprint(np.array(ring), np.zeros(2), 1.0)
    assert len(poly) == 2 and _area(poly[0]) == 9 and _area(poly[1]) == -1


def test_obstacle_json_and_geojson(tmp_path, layers) -> None:
    records = obstacle_records(layers)
    assert [r["cells"] for r in records] == [20, 40, 2]
    assert records[0]["bbox"] == pytest.approx(
        [ORIGIN[0] + 4 * CELL, ORIGIN[1] + 3 * CELL, ORIGIN[0] + 9 * CELL, ORIGIN[1] + 7 * CELL]
    )
    assert records[0]["memory"] == 9 and records[1]["area_m2"] == pytest.approx(40 * CELL**2)
    doc = json.loads(export(layers, tmp_path / "obstacles.json").paths[0].read_text())
    assert doc["origin"] == list(ORIGIN) and len(doc["obstacles"]) == 3
    from workbench.io.georef import Georef, georeference

    utm = georeference(layers, Georef("EPSG:32633", 500000.0, 4649776.0))
    geo = json.loads(export(utm, tmp_path / "obstacles.geojson").paths[0].read_text())
    kinds = [f["geometry"]["type"] for f in geo["features"]]
    assert kinds == ["Polygon", "Polygon", "MultiPolygon"]
    ring_poly = geo["features"][1]["geometry"]["coordinates"]
    assert len(ring_poly) == 2  # exterior + the hole of free cells
    # WGS 84 degrees (RFC 7946), back to metres with the map frame's own transform
    import pyproj

    to_utm = pyproj.Transformer.from_crs("EPSG:4326", "EPSG:32633", always_xy=True)
    rings = [np.column_stack(to_utm.transform(*np.asarray(r).T)) for r in ring_poly]
    rings = [r - rings[0][0] for r in rings]  # near 0 for the shoelace sum's precision
    assert _area(rings[0]) + _area(rings[1]) == pytest.approx(40 * CELL**2, rel=1e-3)  # 1e-9 deg


def test_obstacle_cells_listed_by_the_segmentation_are_used(layers) -> None:
    layers.obstacles = [{"id": 7, "cells": [[4, 3], [4, 4]], "kind": "box"}]
    (rec,) = obstacle_records(layers)
    assert rec["id"] == 7 and rec["cells"] == 2 and rec["kind"] == "box"


@pytest.mark.parametrize("connectivity", [4, 8])
def test_obstacles_from_the_terrain_segmentation_get_their_cells(layers, connectivity) -> None:
    from workbench.io.obstacles import obstacle_label_grid
    from workbench.maps.segmentation import segment_obstacles

    memory = layers.layers["memory"]
    layers.obstacles = segment_obstacles(
        memory,
        layers.layers["height"],
        origin=layers.origin,
        cell=layers.cell,
        min_cells=2,
        connectivity=connectivity,
    )
    grid = obstacle_label_grid(layers)
    for ob in layers.obstacles:
        m0, m1, n0, n1 = ob["cell_bbox"]
        assert (grid == ob["id"]).sum() == ob["cells"]
        assert (grid[m0:m1, n0:n1] == ob["id"]).sum() == ob["cells"]
    # the two corner-touching cells are one obstacle with 8 neighbours, dropped (1 cell) with 4
    assert len(layers.obstacles) == (3 if connectivity == 8 else 2)
    assert [r["id"] for r in obstacle_records(layers)] == [ob["id"] for ob in layers.obstacles]
