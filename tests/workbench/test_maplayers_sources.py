"""The map file round trip and the npz:// source."""

from pathlib import Path

import numpy as np
import pytest

from drivers.url import open_source
from drivers.urlhandler import SourceError
from tests.conftest import make_block
from workbench.io.mapfile import MapFileError, load_map, save_map
from workbench.maps import MapLayers, MapLayersError
from workbench.rangelog import save_range_log
from workbench.scan import ScanBlock


def test_map_file_round_trip(tmp_path: Path) -> None:
    h = np.full((4, 3), np.nan)
    h[1, 2] = 0.05
    layers = MapLayers(
        origin=[-1.5, 2.0],
        cell=0.03,
        quantum=0.02,
        layers={"height": h, "memory": np.full((4, 3), -1), "unknown": np.isnan(h)},
        obstacles=[{"id": 1, "cells": 1}],
        meta={"run": "x"},
    )
    back = load_map(save_map(tmp_path / "m.npz", layers))
    np.testing.assert_array_equal(back.layers["height"], h)
    assert back.layers["memory"].dtype == np.int8
    assert back.obstacles == [{"id": 1, "cells": 1}] and back.meta == {"run": "x"}
    assert back.extent() == pytest.approx((-1.5, -1.38, 2.0, 2.09))


def test_map_layers_shape_mismatch() -> None:
    with pytest.raises(
        MapLayersError, match=r"layers\['hits'\]: expected shape \(2, 2\), got \(3, 2\)"
    ):
        MapLayers(
            origin=[0, 0],
            cell=0.03,
            quantum=0.02,
            layers={"height": np.zeros((2, 2)), "hits": np.zeros((3, 2))},
        )


def test_map_file_missing_key(tmp_path: Path) -> None:
    np.savez(tmp_path / "bad.npz", origin=np.zeros(2))
    with pytest.raises(MapFileError, match=r"bad\.npz: missing key 'cell'"):
        load_map(tmp_path / "bad.npz")


def test_npz_source_yields_the_log_scan_by_scan(tmp_path: Path) -> None:
    block = make_block(5, 7, full=True)
    path = save_range_log(tmp_path / "log.npz", block)
    with open_source(f"npz://{path}") as stream:
        parts = list(stream)
    assert [len(p) for p in parts] == [1] * 5
    np.testing.assert_array_equal(ScanBlock.concat(parts).ranges, block.ranges)
    with open_source(str(path)) as stream:
        assert len(list(stream)) == 5


def test_unknown_scheme() -> None:
    with pytest.raises(SourceError, match="unknown scheme 'ftp'"):
        open_source("ftp://x")
