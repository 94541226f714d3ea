"""shapely/GEOS on the obstacle outlines: every polygon `cell_footprint` makes is valid
(`shapely.is_valid`; holes as interior rings, a hole may touch its outline at one corner) and
covers exactly its cells; so is every polygon of the GeoPackage export as pyogrio/GDAL reads it."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import shapely
from shapely.geometry import MultiPolygon, Polygon, box

from workbench.io.obstacles import cell_footprint


def _shapes(polygons: list) -> list[Polygon]:
    return [Polygon(poly[0], poly[1:]) for poly in polygons]


def _cells_union(cells: np.ndarray, origin: tuple[float, float], cell: float) -> object:
    x0, y0 = origin
    return shapely.unary_union(
        [
            box(x0 + m * cell, y0 + n * cell, x0 + (m + 1) * cell, y0 + (n + 1) * cell)
            for m, n in cells
        ]
    )


def test_geos_accepts_a_hole_touching_the_outline_at_a_corner() -> None:
    # a 3 x 3 block without its centre (the hole) and without a corner cell, which the hole
    # touches at the point (1, 1): one polygon, the hole an interior ring
    cells = np.array([(m, n) for m in range(3) for n in range(3) if (m, n) not in {(1, 1), (0, 0)}])
    (poly,) = _shapes(cell_footprint(cells, np.zeros(2), 1.0))
    assert shapely.is_valid(poly), shapely.is_valid_reason(poly)
    assert len(poly.interiors) == 1 and poly.area == pytest.approx(7.0)
    assert shapely.equals(poly, _cells_union(cells, (0.0, 0.0), 1.0))


@pytest.mark.parametrize("seed", range(40))
def test_geos_finds_every_footprint_valid_and_exact(seed: int) -> None:
    gen = np.random.default_rng(seed)
    cells = np.argwhere(gen.random((10, 8)) < gen.uniform(0.4, 0.8))
    origin, cell = (1.23, -0.57), 0.05
    shapes = _shapes(cell_footprint(cells, np.array(origin), cell))
    for shape in shapes:
        assert shapely.is_valid(shape), shapely.is_valid_reason(shape)
        assert shape.exterior.is_ccw and not any(r.is_ccw for r in shape.interiors)
    union = MultiPolygon(shapes)
    assert shapely.is_valid(union), shapely.is_valid_reason(union)  # no two overlap
    assert union.area == pytest.approx(len(cells) * cell**2)
    assert shapely.symmetric_difference(union, _cells_union(cells, origin, cell)).area == (
        pytest.approx(0.0, abs=1e-12)
    )


def test_gdal_reads_valid_geopackage_polygons(tmp_path: Path, layers: object) -> None:
    from pyogrio.raw import read

    memory = layers.layers["memory"]
    memory[30:33, 2:5] = 4  # a block whose hole touches a notch at a corner
    memory[31, 3] = 0
    memory[30, 2] = 0
    out = tmp_path / "obstacles.gpkg"
    from workbench.io import export

    export(layers, out)
    _, _, geometry, _ = read(str(out))
    shapes = shapely.from_wkb(geometry)
    assert len(shapes) >= 4
    assert all(shapely.is_valid(shapes)), [shapely.is_valid_reason(s) for s in shapes]
    assert any(len(p.interiors) for s in shapes for p in getattr(s, "geoms", [s]))
