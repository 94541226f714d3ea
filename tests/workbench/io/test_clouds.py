"""Cloud exports read back by the libraries users have: Open3D (PLY, PCD), pypcd4 (PCD), laspy."""

from __future__ import annotations

import numpy as np
import open3d as o3d
import pytest

from workbench.io import export, read_ply
from workbench.io.clouds import (
    CloudFileError,
    classify_points,
    estimate_normals,
    read_las,
    read_pcd,
    voxel_downsample,
    write_las,
    write_pcd,
)


def _o3d_points(path) -> np.ndarray:
    return np.asarray(o3d.io.read_point_cloud(str(path)).points)


def test_ply_points_read_by_open3d_and_fields_by_read_ply(tmp_path, cloud) -> None:
    path = export(cloud, tmp_path / "c.ply").paths[0]
    xyz = np.column_stack([cloud["x"], cloud["y"], cloud["z"]])
    np.testing.assert_array_equal(_o3d_points(path), xyz)
    back = read_ply(path)
    for name in ("time", "range", "beam", "scan", "label", "keep"):
        np.testing.assert_array_equal(back[name], cloud[name])


@pytest.mark.parametrize("data", ["binary", "ascii"])
def test_pcd_read_by_open3d_and_pypcd4(tmp_path, cloud, data) -> None:
    pypcd4 = pytest.importorskip("pypcd4")
    path = write_pcd(tmp_path / "c.pcd", cloud, data=data)
    xyz = np.column_stack([cloud["x"], cloud["y"], cloud["z"]]).astype(np.float32)
    np.testing.assert_allclose(_o3d_points(path), xyz, rtol=0, atol=1e-6)
    pc = pypcd4.PointCloud.from_path(path)
    assert pc.fields[:3] == ("x", "y", "z")
    table = pc.numpy()
    names = list(pc.fields)
    col = {n: table[:, names.index(n)] for n in names}
    np.testing.assert_array_equal(col["label"], cloud["label"])
    np.testing.assert_array_equal(col["beam"], cloud["beam"])
    np.testing.assert_array_equal(col["keep"], cloud["keep"])
    np.testing.assert_allclose(
        col["time"], cloud["time"], rtol=0, atol=1e-9 if data == "binary" else 1e-7
    )
    np.testing.assert_allclose(col["range"], cloud["range"], rtol=1e-7)
    assert dict(zip(pc.fields, pc.types, strict=True))["label"] == np.uint32


def test_pcd_header_is_what_pcl_expects(tmp_path, cloud) -> None:
    path = write_pcd(tmp_path / "c.pcd", cloud)
    head = path.read_bytes().split(b"DATA binary\n")[0].decode().splitlines()
    fields = dict(line.split(" ", 1) for line in head if not line.startswith("#"))
    names = fields["FIELDS"].split()
    sizes = fields["SIZE"].split()
    types = fields["TYPE"].split()
    assert fields["VERSION"] == "0.7"
    assert names[:3] == ["x", "y", "z"] and sizes[:3] == ["4"] * 3 and types[:3] == ["F"] * 3
    assert (sizes[names.index("label")], types[names.index("label")]) == ("4", "U")
    assert fields["POINTS"] == fields["WIDTH"] == str(cloud["x"].size) and fields["HEIGHT"] == "1"
    body = (
        path.stat().st_size
        - len(path.read_bytes().split(b"DATA binary\n")[0])
        - len("DATA binary\n")
    )
    assert body == cloud["x"].size * sum(int(s) for s in sizes)


def test_pcd_organized_keeps_the_range_image_layout(tmp_path, cloud) -> None:
    pypcd4 = pytest.importorskip("pypcd4")
    path = write_pcd(tmp_path / "o.pcd", cloud, organized=True)
    n_scans, n_beams = int(cloud["scan"].max()) + 1, int(cloud["beam"].max()) + 1
    pc = pypcd4.PointCloud.from_path(path)
    assert (pc.metadata.width, pc.metadata.height) == (n_beams, n_scans)
    table = pc.numpy()
    flat = cloud["scan"] * n_beams + cloud["beam"]
    np.testing.assert_allclose(table[flat, 0], cloud["x"].astype(np.float32))
    missing = np.setdiff1d(np.arange(n_scans * n_beams), flat)
    assert missing.size > 0 and np.isnan(table[missing, :3]).all()
    back = read_pcd(path)
    assert back["x"].size == n_scans * n_beams


def test_pcd_normals_and_colours_use_pcl_names_and_come_back(tmp_path, cloud) -> None:
    cloud = dict(cloud)
    gen = np.random.default_rng(1)
    for c in ("red", "green", "blue"):
        cloud[c] = gen.integers(0, 256, cloud["x"].size).astype(np.uint8)
    cloud["nx"] = np.zeros(cloud["x"].size, np.float32)
    cloud["ny"] = np.zeros(cloud["x"].size, np.float32)
    cloud["nz"] = np.ones(cloud["x"].size, np.float32)
    path = write_pcd(tmp_path / "n.pcd", cloud)
    header = path.read_bytes()[:400].decode(errors="replace")
    assert "normal_x normal_y normal_z" in header and " rgb" in header
    pcd = o3d.io.read_point_cloud(str(path))
    np.testing.assert_allclose(np.asarray(pcd.normals)[:, 2], 1.0)
    np.testing.assert_allclose(np.asarray(pcd.colors)[:, 0] * 255, cloud["red"], atol=0.5)
    back = read_pcd(path)
    np.testing.assert_array_equal(back["green"], cloud["green"])
    np.testing.assert_array_equal(back["nz"], cloud["nz"])


def test_pcd_reader_errors_name_the_problem(tmp_path) -> None:
    bad = tmp_path / "bad.pcd"
    bad.write_bytes(
        b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nPOINTS 3\nDATA binary\n\x00"
    )
    with pytest.raises(CloudFileError, match=r"truncated: 3 points need 36 bytes, have 1"):
        read_pcd(bad)
    bad.write_bytes(bad.read_bytes().replace(b"DATA binary", b"DATA binary_compressed"))
    with pytest.raises(CloudFileError, match=r"binary_compressed PCD: the 8-byte size header"):
        read_pcd(bad)
    bad.write_bytes(bad.read_bytes().replace(b"DATA binary_compressed", b"DATA zstd"))
    with pytest.raises(CloudFileError, match=r"DATA 'zstd' is not supported"):
        read_pcd(bad)
    with pytest.raises(CloudFileError, match=r"needs fields x, y, z; 'z' is missing"):
        write_pcd(tmp_path / "x.pcd", {"x": np.zeros(2), "y": np.zeros(2)})


def test_las_read_by_laspy(tmp_path, cloud) -> None:
    import laspy

    cloud = dict(cloud, **{"class": np.arange(cloud["x"].size, dtype=np.uint8) % 3})
    path = write_las(tmp_path / "c.las", cloud)
    las = laspy.read(str(path))
    assert str(las.header.version) == "1.4" and las.header.point_format.id == 6
    np.testing.assert_allclose(las.x, cloud["x"], atol=0.5e-4 + 1e-9)
    np.testing.assert_allclose(las.z, cloud["z"], atol=0.5e-4 + 1e-9)
    np.testing.assert_array_equal(las.gps_time, cloud["time"])
    np.testing.assert_array_equal(las["range"], cloud["range"])
    np.testing.assert_array_equal(las["beam"], cloud["beam"])
    np.testing.assert_array_equal(las["label"], cloud["label"])
    removed = cloud["keep"] == 0
    assert removed.any() and (~removed).any()
    np.testing.assert_array_equal(np.asarray(las.withheld).astype(bool), removed)
    expected = np.where(removed, 7, np.array([1, 2, 64])[cloud["class"]])
    np.testing.assert_array_equal(las.classification, expected)
    np.testing.assert_allclose(las.scan_angle * 0.006, np.rad2deg(cloud["angle"]), atol=0.0031)
    back = read_las(path)
    np.testing.assert_array_equal(back["scan"], cloud["scan"])


def _slow_voxel(cloud, voxel):
    """Obviously correct: loop over voxels."""
    xyz = np.column_stack([cloud["x"], cloud["y"], cloud["z"]])
    keys = [tuple(k) for k in np.floor(xyz / voxel).astype(int)]
    groups: dict = {}
    for i, k in enumerate(keys):
        groups.setdefault(k, []).append(i)
    out = []
    for k in sorted(groups):
        idx = groups[k]
        centre = xyz[idx].mean(axis=0)
        d = [np.linalg.norm(xyz[i] - centre) for i in idx]
        out.append((centre, idx[int(np.argmin(d))]))
    return out


def test_voxel_downsample_matches_a_slow_loop(cloud) -> None:
    down, index = voxel_downsample(cloud, 0.5)
    slow = _slow_voxel(cloud, 0.5)
    assert down["x"].size == len(slow) < cloud["x"].size
    np.testing.assert_allclose(
        np.column_stack([down["x"], down["y"], down["z"]]), np.array([c for c, _ in slow])
    )
    np.testing.assert_array_equal(index, [i for _, i in slow])
    np.testing.assert_array_equal(down["time"], cloud["time"][index])
    with pytest.raises(CloudFileError, match=r"voxel must be > 0 m, got 0"):
        voxel_downsample(cloud, 0)


def test_normals_of_a_tilted_plane_point_up() -> None:
    gen = np.random.default_rng(5)
    x, y = gen.uniform(0, 2, 800), gen.uniform(0, 2, 800)
    z = 0.2 * x
    out = estimate_normals({"x": x, "y": y, "z": z}, radius=0.3)
    want = np.array([-0.2, 0, 1]) / np.hypot(0.2, 1)
    normals = np.column_stack([out["nx"], out["ny"], out["nz"]])
    np.testing.assert_allclose(normals, np.broadcast_to(want, normals.shape), atol=1e-4)


def test_classify_points_uses_the_cell_of_each_point(layers) -> None:
    xc, yc = layers.cell_centres()
    pts = {  # box cell, free cell, unknown cell, outside the map
        "x": np.array([xc[5], xc[12], xc[2], xc[0] - 1.0]),
        "y": np.array([yc[4], yc[2], yc[22], yc[0]]),
        "z": np.zeros(4),
    }
    point_class, obstacle = classify_points(pts, layers)
    np.testing.assert_array_equal(point_class, [2, 1, 0, 0])
    assert obstacle[0] > 0 and (obstacle[1:] == 0).all()
