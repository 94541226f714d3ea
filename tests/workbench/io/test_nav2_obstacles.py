"""Nav2 map_server maps checked against map_server's own rule (re-implemented here from
nav2_map_server/src/map_io.cpp, PyYAML + the PGM bytes), and obstacle JSON/GeoJSON footprints."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest
import yaml

from tests.workbench.conftest import CELL, N_X, N_Y, ORIGIN
from workbench.io import export
from workbench.io.nav2 import Nav2Error, read_nav2, write_nav2
from workbench.io.obstacles import cell_footprint, obstacle_records


def _parse_pgm(data: bytes) -> np.ndarray:
    """Binary PGM (P5) → (rows, cols) uint8, written out by hand (comments allowed)."""
    assert data[:2] == b"P5"
    fields, i = [], 2
    while len(fields) < 3:
        if data[i : i + 1] == b"#":
            i = data.index(b"\n", i) + 1
        elif data[i : i + 1].isspace():
            i += 1
        else:
            j = i
            while not data[j : j + 1].isspace():
                j += 1
            fields.append(int(data[i:j]))
            i = j
    width, height, maxval = fields
    assert maxval == 255
    return np.frombuffer(data[i + 1 :], np.uint8).reshape(height, width)


def _map_server(doc: dict, pixels: np.ndarray, alpha: np.ndarray | None = None) -> np.ndarray:
    """map_server loadMapFromFile, cell by cell as the C++ loop does; returns msg.data as
    (height, width) with row 0 = the bottom of the map (data[width * (height - y - 1) + x])."""
    height, width = pixels.shape
    data = np.zeros(width * height, np.int8)
    for y in range(height):
        for x in range(width):
            shade = pixels[y, x] / 255.0
            occ = shade if doc["negate"] else 1.0 - shade
            mode = doc.get("mode", "trinary")
            if mode == "trinary":
                if doc["occupied_thresh"] < occ:
                    cell = 100
                elif occ < doc["free_thresh"]:
                    cell = 0
                else:
                    cell = -1
            elif mode == "scale":
                if alpha is not None and alpha[y, x] != 255:
                    cell = -1
                elif doc["occupied_thresh"] < occ:
                    cell = 100
                elif occ < doc["free_thresh"]:
                    cell = 0
                else:
                    cell = int(
                        np.rint(
                            (occ - doc["free_thresh"])
                            / (doc["occupied_thresh"] - doc["free_thresh"])
                            * 100
                        )
                    )
            else:  # raw
                value = round(shade * 255)
                cell = value if 0 <= value <= 100 else -1
            data[width * (height - y - 1) + x] = cell
    return data.reshape(height, width)


def test_trinary_map_gives_back_the_obstacle_memory(tmp_path, layers) -> None:
    out = export(layers, tmp_path / "map.yaml")
    assert [p.name for p in out.paths] == ["map.yaml", "map.pgm"]
    doc = yaml.safe_load((tmp_path / "map.yaml").read_text())
    assert doc["image"] == "map.pgm" and doc["mode"] == "trinary" and doc["negate"] == 0
    assert doc["resolution"] == CELL
    assert doc["origin"] == [ORIGIN[0], ORIGIN[1], 0.0]
    pixels = _parse_pgm((tmp_path / doc["image"]).read_bytes())
    assert pixels.shape == (N_Y, N_X)
    assert set(np.unique(pixels).tolist()) == {0, 205, 254}
    grid = _map_server(doc, pixels)  # grid[j, i]: j along y from the bottom, i along x
    memory = layers.layers["memory"]
    expected = np.where(memory >= 1, 100, np.where(memory == 0, 0, -1)).T
    np.testing.assert_array_equal(grid, expected)
    # the origin is the lower-left corner: grid cell (i, j) centre is origin + (i + ½, j + ½)·res
    xc, yc = layers.cell_centres()
    for m, n in [(5, 4), (23, 11), (33, 20)]:
        i = int((xc[m] - doc["origin"][0]) / doc["resolution"])
        j = int((yc[n] - doc["origin"][1]) / doc["resolution"])
        assert (i, j) == (m, n) and grid[j, i] == 100
    occupancy, _ = read_nav2(tmp_path / "map.yaml")
    np.testing.assert_array_equal(occupancy, expected.T)


def test_usual_free_thresh_reads_unknown_as_free_and_is_refused(tmp_path, layers) -> None:
    with pytest.raises(
        Nav2Error, match=r"make map_server read pixel 205 as 0, not -1 \(mode trinary\)"
    ):
        write_nav2(tmp_path / "m.yaml", layers, free_thresh=0.25)
    assert not (tmp_path / "m.yaml").exists()


def test_raw_map_carries_the_memory_count(tmp_path, layers) -> None:
    out = export(layers, tmp_path / "raw.yaml", fmt="nav2-raw")
    doc = yaml.safe_load(out.paths[0].read_text())
    assert doc["mode"] == "raw"
    grid = _map_server(doc, _parse_pgm(out.paths[1].read_bytes()))
    memory = layers.layers["memory"].T.astype(int)
    expected = np.where(memory < 0, -1, np.rint(100 * memory / 9))
    np.testing.assert_array_equal(grid, expected)
    assert out.info["occupancy_per_count"] == pytest.approx(100 / 9)


def test_scale_map_has_alpha_for_unknown(tmp_path, layers) -> None:
    from PIL import Image

    out = export(layers, tmp_path / "scale.yaml", fmt="nav2-scale")
    doc = yaml.safe_load(out.paths[0].read_text())
    assert doc["mode"] == "scale" and out.paths[1].suffix == ".png"
    with Image.open(out.paths[1]) as img:
        rgba = np.asarray(img.convert("RGBA"))
    grid = _map_server(doc, rgba[..., :3].mean(axis=2), rgba[..., 3])
    memory = layers.layers["memory"].T.astype(int)
    np.testing.assert_array_equal(grid, np.where(memory < 0, -1, np.rint(100 * memory / 9)))


def test_nav2_needs_a_memory_layer(tmp_path, layers) -> None:
    del layers.layers["memory"]
    with pytest.raises(Nav2Error, match=r"has no 'memory' layer"):
        write_nav2(tmp_path / "m.yaml", layers)


def test_nav2_writes_the_avoidance_layer_by_default_and_the_memory_on_request(
    tmp_path, layers
) -> None:
    memory = layers.layers["memory"]
    avoidance = memory.copy()
    avoidance[(memory == 0) & (np.arange(memory.shape[0])[:, None] % 3 == 0)] = 1  # closed
    layers.layers["avoidance"] = avoidance
    out = export(layers, tmp_path / "map.yaml")
    assert out.info["layer"] == "avoidance"
    assert "segmentation for avoidance" in (tmp_path / "map.yaml").read_text()
    occupancy, _ = read_nav2(tmp_path / "map.yaml")
    want = np.where(avoidance >= 1, 100, np.where(avoidance == 0, 0, -1))
    np.testing.assert_array_equal(occupancy, want)
    raw = export(layers, tmp_path / "raw.yaml", layer="memory")
    assert raw.info["layer"] == "memory"
    occupancy, _ = read_nav2(tmp_path / "raw.yaml")
    np.testing.assert_array_equal(
        occupancy, np.where(memory >= 1, 100, np.where(memory == 0, 0, -1))
    )
    with pytest.raises(Nav2Error, match=r"no 'height' layer to write"):
        write_nav2(tmp_path / "h.yaml", layers, layer="height")
    del layers.layers["avoidance"]
    with pytest.raises(Nav2Error, match=r"no 'avoidance' layer"):
        write_nav2(tmp_path / "a.yaml", layers, layer="avoidance")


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
    geo = json.loads(export(layers, tmp_path / "obstacles.geojson").paths[0].read_text())
    kinds = [f["geometry"]["type"] for f in geo["features"]]
    assert kinds == ["Polygon", "Polygon", "MultiPolygon"]
    ring_poly = geo["features"][1]["geometry"]["coordinates"]
    assert len(ring_poly) == 2  # exterior + the hole of free cells
    assert _area(ring_poly[0]) + _area(ring_poly[1]) == pytest.approx(40 * CELL**2)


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
