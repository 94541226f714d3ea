"""pyogrio/GDAL on the GIS outputs: the local-frame GeoPackage carries an engineering CRS (GDAL
reads it back as one, pyproj names its type), the GeoPackage is version 1.3 (what GDAL 3.6 and
the OGC validator of 1.3 read), and GeoJSON exists only where it is true: WGS 84 with --crs, a
clear error without one."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import pyogrio
import pyproj
import pytest
import shapely

from workbench.app.cli import main
from workbench.io import export
from workbench.io.errors import FormatError
from workbench.io.georef import Georef, georeference


def test_gdal_reads_the_local_geopackage_crs_as_engineering(tmp_path: Path, layers: object) -> None:
    out = export(layers, tmp_path / "obstacles.gpkg").paths[0]
    crs = pyproj.CRS.from_user_input(pyogrio.read_info(out)["crs"])
    assert crs.type_name == "Engineering CRS" and not crs.is_geographic
    assert crs.axis_info[0].unit_name == "metre"


@pytest.mark.parametrize("georef", [None, Georef("EPSG:32633", 500000.0, 4649776.0)])
def test_geopackage_is_version_1_3(tmp_path: Path, layers: object, georef: Georef | None) -> None:
    layers = layers if georef is None else georeference(layers, georef)
    out = export(layers, tmp_path / "obstacles.gpkg").paths[0]
    with sqlite3.connect(out) as db:
        assert db.execute("PRAGMA application_id").fetchone()[0] == 0x47504B47  # "GPKG"
        assert db.execute("PRAGMA user_version").fetchone()[0] == 10300
    assert pyogrio.read_info(out)["features"] >= 3


def test_geojson_without_a_crs_is_a_clear_error(tmp_path: Path, layers: object, capsys) -> None:
    with pytest.raises(FormatError, match=r"GeoJSON is WGS 84 .* give --crs EPSG:N .* GeoPackage"):
        export(layers, tmp_path / "obstacles.geojson")
    assert not (tmp_path / "obstacles.geojson").exists()
    from workbench.io.mapfile import save_map

    save_map(tmp_path / "map.npz", layers)
    out = tmp_path / "o.geojson"
    assert main(["export", str(tmp_path / "map.npz"), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    (line,) = [x for x in err.splitlines() if x.startswith("workbench: error:")]
    assert "GeoJSON is WGS 84" in line and "--crs" in line and ".gpkg" in line


def test_gdal_reads_the_geojson_as_wgs84(tmp_path: Path, layers: object) -> None:
    from pyogrio.raw import read

    geo = georeference(layers, Georef("EPSG:32633", 500000.0, 4649776.0))
    out = export(geo, tmp_path / "obstacles.geojson").paths[0]
    info = pyogrio.read_info(out)
    assert pyproj.CRS.from_user_input(info["crs"]).to_epsg() == 4326
    _, _, geometry, _ = read(str(out))
    shapes = shapely.from_wkb(geometry)
    assert all(shapely.is_valid(shapes))
    lon, lat = shapes[0].exterior.coords[0] if shapes[0].geom_type == "Polygon" else (0, 0)
    assert 14.9 < lon < 15.1 and 41.9 < lat < 42.1  # UTM 33N at E 500 km, N 4650 km
