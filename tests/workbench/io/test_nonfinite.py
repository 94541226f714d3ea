"""Non-finite points never reach Open3D, laspy or a writer; surface-mesh methods always make a
mesh, trimmed to where the cloud is (issue 17 item 4, issue 15 item 1)."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.app.cli import main
from workbench.io import ExportError, export, load, read_ply, write_ply
from workbench.io.clouds import estimate_normals, read_las, read_pcd, voxel_downsample, write_pcd
from workbench.io.meshes import surface_mesh


def _with_nan(cloud: dict[str, np.ndarray], every: int = 7) -> dict[str, np.ndarray]:
    out = {k: np.array(v, copy=True) for k, v in cloud.items()}
    out["x"] = out["x"].astype(np.float64)
    out["z"] = out["z"].astype(np.float64)
    out["x"][::every] = np.nan
    out["z"][3::every] = np.inf
    return out


def _finite(cloud: dict[str, np.ndarray]) -> np.ndarray:
    return np.isfinite(np.column_stack([cloud["x"], cloud["y"], cloud["z"]])).all(axis=1)


def test_las_of_a_cloud_with_nan_keeps_every_finite_point(tmp_path, cloud) -> None:
    bad = _with_nan(cloud)
    ok = _finite(bad)
    assert 0 < ok.sum() < ok.size
    out = export(bad, tmp_path / "c.las")
    assert out.info["points"] == ok.sum()
    assert out.info["dropped_nonfinite"] == ok.size - ok.sum()
    back = read_las(out.paths[0])
    assert np.isfinite(back["x"]).all() and back["x"].size == ok.sum()
    np.testing.assert_allclose(back["x"], bad["x"][ok], atol=0.5e-4 + 1e-9)
    np.testing.assert_array_equal(back["scan"], bad["scan"][ok])


def test_our_organized_pcd_converts_to_las_with_every_point(tmp_path, cloud) -> None:
    pcd = write_pcd(tmp_path / "o.pcd", cloud, organized=True)
    grid = read_pcd(pcd)
    assert np.isnan(grid["x"]).any()  # the holes of the range image
    assert main(["export", str(pcd), "--out", str(tmp_path / "o.las")]) == 0
    back = read_las(tmp_path / "o.las")
    assert back["x"].size == cloud["x"].size
    np.testing.assert_allclose(
        np.sort(back["x"]), np.sort(cloud["x"].astype(np.float32)), atol=1e-4
    )


def test_ply_and_pcd_exports_drop_nonfinite_points(tmp_path, cloud) -> None:
    bad = _with_nan(cloud)
    ok = _finite(bad)
    ply = read_ply(export(bad, tmp_path / "c.ply").paths[0])
    assert ply["x"].size == ok.sum() and np.isfinite(ply["x"]).all()
    pcd = read_pcd(export(bad, tmp_path / "c.pcd").paths[0])
    np.testing.assert_array_equal(pcd["beam"], bad["beam"][ok])


def test_voxels_and_normals_ignore_nonfinite_points(cloud) -> None:
    bad = _with_nan(cloud)
    ok = _finite(bad)
    down, index = voxel_downsample(bad, 0.5)
    clean, clean_index = voxel_downsample({k: v[ok] for k, v in bad.items()}, 0.5)
    np.testing.assert_array_equal(index, np.flatnonzero(ok)[clean_index])
    np.testing.assert_array_equal(down["x"], clean["x"])
    normals = estimate_normals(bad, radius=0.5)
    assert np.isnan(normals["nz"][~ok]).all() and np.isfinite(normals["nz"][ok]).all()


def _yard(n: int = 4000, seed: int = 3) -> dict[str, np.ndarray]:
    """A flat 4 m x 4 m ground with a 0.5 m box and a few far impulse points high above."""
    gen = np.random.default_rng(seed)
    x, y = gen.uniform(0, 4, n), gen.uniform(0, 4, n)
    z = 0.005 * gen.standard_normal(n)
    box = (np.abs(x - 2) < 0.5) & (np.abs(y - 2) < 0.5)
    z[box] = 0.5
    x[:6], y[:6], z[:6] = [0.5, 3.5, 2, 1, 3, 2], [0.5, 3.5, 1, 3, 2, 2], [6, 8, 7, -4, 9, 5]
    return {"x": x, "y": y, "z": z}


@pytest.mark.parametrize("method", ["poisson", "ball-pivoting"])
def test_surface_mesh_of_a_cloud_with_nan_neither_crashes_nor_hangs(method) -> None:
    gen = np.random.default_rng(11)
    v = gen.standard_normal((1500, 3))
    v = 0.5 * v / np.linalg.norm(v, axis=1, keepdims=True)
    cloud = {"x": v[:, 0], "y": v[:, 1], "z": v[:, 2] + 1.0}
    cloud["x"][::10] = np.nan
    cloud["y"][5::10] = np.inf
    mesh = surface_mesh(cloud, method=method, depth=6, viewpoint=(0.0, 0.0, 1.0))
    assert len(mesh.faces) > 300
    assert np.isfinite(mesh.vertices).all()
    assert mesh.metadata["dropped_nonfinite"] == 300


def test_poisson_surface_stays_within_the_cloud_and_off_its_impulses() -> None:
    cloud = _yard()
    mesh = surface_mesh(cloud, method="poisson", depth=7)
    lo, hi = mesh.bounds
    assert lo[2] > -0.1 and hi[2] < 0.7  # the ground and the box top, not a balloon to 9 m
    assert lo[0] > -0.1 and hi[0] < 4.1 and lo[1] > -0.1 and hi[1] < 4.1
    assert mesh.metadata["max_distance_m"] > 0


def test_method_makes_a_mesh_whatever_the_suffix(tmp_path) -> None:
    cloud = _yard()
    write_ply(tmp_path / "cloud.ply", cloud)
    out = tmp_path / "surface-poisson.ply"
    args = ["export", str(tmp_path / "cloud.ply"), "--method", "poisson", "--depth", "6"]
    assert main([*args, "--out", str(out)]) == 0
    mesh = load(out)
    assert len(mesh.faces) > 100  # a mesh, not the cloud
    assert export(cloud, tmp_path / "b.ply", method="ball-pivoting").format == "mesh-ply"
    with pytest.raises(ExportError, match=r"makes a surface mesh, and .las is no mesh format"):
        export(cloud, tmp_path / "s.las", method="poisson")
    with pytest.raises(ExportError, match=r"format 'ply' stores a cloud; mesh formats: mesh-ply"):
        export(cloud, tmp_path / "s.ply", fmt="ply", method="poisson")
    assert main([*args, "--out", str(tmp_path / "s.las")]) == 2
    assert not (tmp_path / "s.las").exists()


def test_render_and_viewer_leave_nonfinite_points_out(tmp_path, monkeypatch, cloud) -> None:
    from PIL import Image

    from workbench.viz.renders import render_cloud
    from workbench.viz.viewer import ViewerState

    monkeypatch.setenv("WORKBENCH_RENDERER", "matplotlib")
    bad = _with_nan(cloud)
    ok = _finite(bad)
    xyz, rgb = ViewerState(bad).points()
    assert xyz.shape == (ok.sum(), 3) and np.isfinite(xyz).all() and len(rgb) == ok.sum()
    path = render_cloud(bad, tmp_path / "c.png", size=(200, 150))
    with Image.open(path) as img:
        assert img.size == (200, 150)
        assert np.asarray(img.convert("L")).std() > 5
