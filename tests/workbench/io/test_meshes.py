"""Terrain and surface meshes written with trimesh and read back by trimesh (PLY, OBJ, STL, GLB)."""

from __future__ import annotations

import numpy as np
import pytest
import trimesh

from workbench.io import export, load
from workbench.io.meshes import (
    Z_UP_TO_GLTF,
    MeshError,
    slope_deg,
    surface_mesh,
    terrain_mesh,
    write_mesh,
)


def _expected_vertices(layers) -> int:
    """Known cells that belong to at least one 2 × 2 block of known cells (slow, obvious)."""
    h = layers.layers["height_smoothed"]
    known = np.isfinite(h)
    used = np.zeros_like(known)
    for m in range(h.shape[0] - 1):
        for n in range(h.shape[1] - 1):
            if known[m : m + 2, n : n + 2].all():
                used[m : m + 2, n : n + 2] = True
    return int(used.sum())


def test_terrain_mesh_vertices_sit_on_the_cell_centres(layers) -> None:
    mesh = terrain_mesh(layers)
    h = layers.layers["height_smoothed"]
    assert len(mesh.vertices) == _expected_vertices(layers)
    m, n = mesh.vertex_attributes["cell_m"], mesh.vertex_attributes["cell_n"]
    xc, yc = layers.cell_centres()
    np.testing.assert_allclose(mesh.vertices[:, 0], xc[m])
    np.testing.assert_allclose(mesh.vertices[:, 1], yc[n])
    np.testing.assert_allclose(mesh.vertices[:, 2], h[m, n])
    np.testing.assert_array_equal(mesh.vertex_attributes["memory"], layers.layers["memory"][m, n])
    assert (mesh.face_normals[:, 2] > 0).all()  # counter-clockwise from above


def test_slope_of_a_plane_is_its_angle() -> None:
    x = np.arange(10)[:, None] * 0.03
    h = np.broadcast_to(x * np.tan(np.deg2rad(20.0)), (10, 8)).copy()
    h[3, 3] = np.nan
    s = slope_deg(h, 0.03)
    assert np.isnan(s[3, 3])
    np.testing.assert_allclose(s[np.isfinite(s)], 20.0)


@pytest.mark.parametrize("fmt", ["ply", "obj", "stl", "glb"])
def test_terrain_mesh_files_read_by_trimesh(tmp_path, layers, fmt) -> None:
    mesh = terrain_mesh(layers)
    out = export(layers, tmp_path / f"terrain.{fmt}")
    assert out.format == ("mesh-ply" if fmt == "ply" else fmt)
    back = trimesh.load(str(out.paths[0]), process=False)
    if isinstance(back, trimesh.Scene):
        back = back.to_geometry()
    assert len(back.faces) == len(mesh.faces)
    want = mesh.copy()
    if fmt == "glb":  # glTF is +Y up: map z is glTF y, map y is glTF -z
        want.apply_transform(Z_UP_TO_GLTF)
        np.testing.assert_allclose(want.vertices[:, 1], mesh.vertices[:, 2])
    np.testing.assert_allclose(back.bounds, want.bounds, atol=1e-6)
    if fmt in ("ply", "obj", "glb"):
        assert len(back.vertices) == len(mesh.vertices)
        np.testing.assert_allclose(back.vertices, want.vertices, atol=1e-6)
    if fmt == "ply":
        raw = back.metadata["_ply_raw"]["vertex"]["data"]
        np.testing.assert_array_equal(raw["memory"], mesh.vertex_attributes["memory"])
        np.testing.assert_allclose(raw["slope_deg"], mesh.vertex_attributes["slope_deg"])
    if fmt == "glb":
        attrs = {k: np.ravel(v) for k, v in back.vertex_attributes.items()}
        np.testing.assert_allclose(attrs["_height"], mesh.vertex_attributes["height"])
        np.testing.assert_array_equal(attrs["_memory"], mesh.vertex_attributes["memory"])


def _sphere_cloud(n: int = 1500, radius: float = 0.5) -> dict[str, np.ndarray]:
    gen = np.random.default_rng(11)
    v = gen.standard_normal((n, 3))
    v = radius * v / np.linalg.norm(v, axis=1, keepdims=True)
    return {"x": v[:, 0], "y": v[:, 1], "z": v[:, 2] + 1.0}


@pytest.mark.parametrize("method", ["poisson", "ball-pivoting"])
def test_surface_mesh_lies_on_the_surface(method) -> None:
    cloud = _sphere_cloud()
    mesh = surface_mesh(cloud, method=method, depth=6, viewpoint=(0.0, 0.0, 1.0))
    assert len(mesh.faces) > 500
    r = np.linalg.norm(mesh.vertices - [0, 0, 1.0], axis=1)
    tol = 0.04 if method == "poisson" else 1e-9
    assert np.abs(r - 0.5).max() < tol
    assert mesh.metadata["method"] == method


def test_surface_mesh_from_a_cloud_uses_only_kept_points(tmp_path) -> None:
    cloud = _sphere_cloud()
    far = np.zeros(cloud["x"].size, np.uint8)
    cloud["keep"] = 1 - far
    cloud["x"][:50] += 5.0  # outliers the filter removed
    cloud["keep"][:50] = 0
    out = export(cloud, tmp_path / "surface.ply", fmt="mesh-ply", method="ball-pivoting")
    back = load(out.paths[0])
    assert back.bounds[1, 0] < 0.6


def test_mesh_errors_are_clear(tmp_path, layers) -> None:
    layers.layers["height_smoothed"][:] = np.nan
    with pytest.raises(MeshError, match=r"has 0 known cells"):
        terrain_mesh(layers)
    with pytest.raises(
        MeshError, match=r"method must be 'poisson' or 'ball-pivoting', got 'alpha'"
    ):
        surface_mesh(_sphere_cloud(), method="alpha")
    with pytest.raises(
        MeshError, match=r"mesh format must be one of ply, obj, stl, glb, got 'off'"
    ):
        write_mesh(tmp_path / "m.off", trimesh.creation.box())
