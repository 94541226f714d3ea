"""One of each in io/viz: one error base, one Open3D adapter, one atomic writer; old paths work."""

from __future__ import annotations

import importlib
import os
import subprocess
import sys

import numpy as np
import pytest

from workbench.atomic import atomic_path, symlink_atomic, write_text_atomic
from workbench.io.errors import FormatError
from workbench.io.o3d import (
    NonFiniteError,
    mesh_arrays,
    normals_of,
    points_of,
    to_pointcloud,
    to_trianglemesh,
)

IO_ERRORS = [
    ("workbench.io.registry", "ExportError"),
    ("workbench.io.registry", "ExportError"),
    ("workbench.io.cloud_fields", "CloudFileError"),
    ("workbench.io.clouds", "CloudFileError"),
    ("workbench.io.ply", "PlyError"),
    ("workbench.io.meshes", "MeshError"),
    ("workbench.io.mapfile", "MapFileError"),
    ("workbench.io.rasters", "RasterError"),
    ("workbench.io.nav2", "Nav2Error"),
    ("workbench.io.o3d", "NonFiniteError"),
]


@pytest.mark.parametrize(("module", "name"), IO_ERRORS)
def test_every_io_error_is_a_format_error_and_a_value_error(module, name) -> None:
    cls = getattr(importlib.import_module(module), name)
    assert issubclass(cls, FormatError) and issubclass(cls, ValueError)


def test_one_except_catches_a_bad_file_of_any_format(tmp_path) -> None:
    from workbench.io import load

    bad = {".ply": b"not a ply", ".pcd": b"VERSION 0.7\n", ".npz": b"PK\x03\x04broken"}
    for suffix, data in bad.items():
        path = tmp_path / f"bad{suffix}"
        path.write_bytes(data)
        with pytest.raises(FormatError, match=str(path)):
            load(path)


def test_format_error_carries_path_field_and_offset(tmp_path) -> None:
    err = FormatError("x.pcd: truncated", path=tmp_path / "x.pcd", field="DATA", offset=12)
    assert (err.path, err.field, err.offset) == (tmp_path / "x.pcd", "DATA", 12)
    assert str(err) == "x.pcd: truncated"
    assert FormatError("plain").path is None


def test_adapter_round_trips_points_normals_and_meshes() -> None:
    gen = np.random.default_rng(2)
    xyz = gen.uniform(-1, 1, (50, 3))
    normals = np.tile([0.0, 0.0, 1.0], (50, 1))
    pcd = to_pointcloud(xyz, colors=np.full((50, 3), 0.5), normals=normals)
    np.testing.assert_array_equal(points_of(pcd), xyz)
    np.testing.assert_array_equal(normals_of(pcd), normals)
    faces = np.array([[0, 1, 2], [2, 3, 0]])
    mesh = to_trianglemesh(xyz[:4], faces)
    vertices, back = mesh_arrays(mesh)
    np.testing.assert_array_equal(vertices, xyz[:4])
    np.testing.assert_array_equal(back, faces)


def test_adapter_refuses_nonfinite_points() -> None:
    xyz = np.zeros((4, 3))
    xyz[2, 1] = np.nan
    with pytest.raises(NonFiniteError, match=r"1 points have a NaN or inf coordinate"):
        to_pointcloud(xyz)
    with pytest.raises(NonFiniteError, match=r"1 vertices"):
        to_trianglemesh(xyz, np.array([[0, 1, 2]]))


def test_atomic_writer_keeps_the_old_file_and_no_temporary_on_failure(tmp_path) -> None:
    path = write_text_atomic(tmp_path / "a.txt", "old\n")
    with pytest.raises(RuntimeError), atomic_path(path) as tmp:
        tmp.write_text("half")
        raise RuntimeError
    assert path.read_text() == "old\n"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.txt"]
    mask = os.umask(0)
    os.umask(mask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~mask  # shareable, not mkstemp's 0600


def test_symlink_atomic_repoints_a_link(tmp_path) -> None:
    (tmp_path / "one").write_text("1")
    (tmp_path / "two").write_text("2")
    link = symlink_atomic(tmp_path / "one", tmp_path / "link")
    assert link.read_text() == "1"
    symlink_atomic(tmp_path / "two", link)
    assert link.read_text() == "2"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["link", "one", "two"]


def test_manifest_is_written_by_the_atomic_writer_shareable(tmp_path) -> None:
    from workbench.io.manifest import Manifest

    path = Manifest(tmp_path / "run", "test").write()
    mask = os.umask(0)
    os.umask(mask)
    assert path.stat().st_mode & 0o777 == 0o666 & ~mask
    assert sorted(p.name for p in path.parent.iterdir()) == ["manifest.json"]


def test_old_import_paths_keep_working() -> None:
    from workbench.atomic import atomic_path as old_atomic
    from workbench.io import ExportError, export, load, read_ply  # noqa: F401
    from workbench.io.clouds import (  # noqa: F401
        POINT_CLASSES,
        read_las,
        read_pcd,
        write_las,
        write_pcd,
    )
    from workbench.io.meshes import height_colours, height_range  # noqa: F401
    from workbench.viz import backend, camera, colours, renders

    assert old_atomic is atomic_path
    for name in ("CLASS_COLOURS", "Legend", "GREY", "_ramp", "_hex"):
        assert getattr(renders, name) is not None
    assert renders.Camera is camera.Camera and renders._bounds is camera.bounds
    assert renders._BROKEN is backend._BROKEN
    assert renders.cloud_colours is colours.cloud_colours
    with pytest.raises(AttributeError, match="no attribute 'nope'"):
        _ = renders.nope


def test_one_encoded_message_type() -> None:
    """drivers.recording and workbench.io.foxglove make the one core type (old names kept)."""
    from drivers import recording
    from workbench.io import foxglove
    from workbench.messages import Encoded

    assert recording.Encoded is Encoded and foxglove.FoxgloveMessage is Encoded
    rec = recording.RosEncoder().channels()[0]
    assert type(rec) is Encoded and rec._fields == Encoded._fields
    assert rec.sequence == 0  # the default of the last field


def test_importing_io_and_viz_loads_no_open3d() -> None:
    code = (
        "import sys, workbench.io, workbench.io.formats, workbench.io.o3d, workbench.viz.renders;"
        "print(sorted(m for m in ('open3d', 'laspy', 'trimesh', 'rasterio') if m in sys.modules))"
    )
    out = subprocess.run(
        [sys.executable, "-c", code], capture_output=True, text=True, check=True
    ).stdout
    assert out.strip() == "[]"


def test_a_truncated_file_names_the_byte_offset_of_its_data(tmp_path) -> None:
    from workbench.io import PlyError, read_ply, write_ply
    from workbench.io.clouds import CloudFileError, read_pcd, write_pcd

    cloud = {"x": np.arange(5.0), "y": np.zeros(5), "z": np.ones(5)}
    for write, read, cls, name in (
        (write_ply, read_ply, PlyError, "c.ply"),
        (write_pcd, read_pcd, CloudFileError, "c.pcd"),
    ):
        path = write(tmp_path / name, cloud)
        data = path.read_bytes()
        header_end = data.index(b"\n", data.index(b"end_header" if cls is PlyError else b"DATA"))
        path.write_bytes(data[:-7])
        with pytest.raises(cls, match="truncated") as info:
            read(path)
        assert info.value.path == path and info.value.offset == header_end + 1
