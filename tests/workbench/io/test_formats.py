"""The export/load registry: format chosen by suffix and object kind, conversions, errors."""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import make_block
from workbench.io import ExportError, export, load
from workbench.io.registry import format_for, formats


@pytest.mark.parametrize(
    ("name", "kind", "expected"),
    [
        ("a.ply", "cloud", "ply"),
        ("a.ply", "block", "ply"),
        ("a.ply", "map", "mesh-ply"),
        ("a.ply", "mesh", "mesh-ply"),
        ("a.npz", "block", "rangelog"),
        ("a.npz", "cloud", "rangelog"),
        ("a.npz", "map", "map"),
        ("a.png", "map", "height-png"),
        ("a.TIF", "map", "geotiff"),
        ("a.yaml", "map", "nav2"),
        ("a.glb", "cloud", "glb"),
    ],
)
def test_format_follows_suffix_and_kind(name, kind, expected) -> None:
    assert format_for(name, kind).name == expected


def test_every_format_has_a_suffix_and_a_known_kind() -> None:
    for f in formats().values():
        assert f.suffixes and all(s.startswith(".") for s in f.suffixes)
        assert f.kind in ("cloud", "block", "map", "mesh")


def test_errors_say_what_would_work(tmp_path, layers) -> None:
    with pytest.raises(ExportError, match=r"no format for suffix '.xyz'; known suffixes: .asc"):
        export(layers, tmp_path / "a.xyz")
    with pytest.raises(ExportError, match=r"a map cannot be written as .pcd: pcd stores a cloud"):
        export(layers, tmp_path / "a.pcd")
    with pytest.raises(ExportError, match=r"format 'nav2' takes no option bogus"):
        export(layers, tmp_path / "a.yaml", bogus=1)
    with pytest.raises(ExportError, match=r"unknown format 'tiff16'"):
        export(layers, tmp_path / "a.tif", fmt="tiff16")
    with pytest.raises(ExportError, match=r"cannot export a list"):
        export([1, 2], tmp_path / "a.ply")


def test_range_log_exports_as_cloud_and_back(tmp_path, mount) -> None:
    block = make_block(4, 31, seed=2, full=True)
    out = export(block, tmp_path / "c.pcd", mount=mount)
    cloud = load(out.paths[0])
    assert cloud["x"].size == int(np.isfinite(block.ranges).sum())
    back = load(export(cloud, tmp_path / "log.npz").paths[0])
    np.testing.assert_allclose(back.ranges, block.ranges, rtol=1e-6)


def test_map_npz_round_trip_through_the_registry(tmp_path, layers) -> None:
    back = load(export(layers, tmp_path / "m.npz").paths[0])
    for name, values in layers.layers.items():
        np.testing.assert_array_equal(back.layers[name], values)


def test_voxel_option_reduces_the_exported_cloud(tmp_path, cloud) -> None:
    out = export(cloud, tmp_path / "v.las", voxel=1.0)
    assert 0 < out.info["points"] < cloud["x"].size
