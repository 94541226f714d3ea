"""glTF readers on the terrain GLB: pygltflib parses it as glTF 2.0 and its POSITION accessor is
+Y up (the height along y, the map's y along −z), and the Khronos glTF validator (npm
``gltf-validator``, when node finds it: NODE_PATH) reports no error and no warning."""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pygltflib
import pytest

from workbench.io.meshes import terrain_mesh, write_mesh

VALIDATE_JS = """
const fs = require('fs');
const validator = require('gltf-validator');
validator.validateBytes(new Uint8Array(fs.readFileSync(process.argv[1])))
  .then(r => console.log(JSON.stringify(r.issues)));
"""


def _positions(path: Path) -> tuple[pygltflib.GLTF2, np.ndarray]:
    gltf = pygltflib.GLTF2().load(str(path))
    accessor = gltf.accessors[gltf.meshes[0].primitives[0].attributes.POSITION]
    view = gltf.bufferViews[accessor.bufferView]
    blob = gltf.binary_blob()
    start = view.byteOffset + accessor.byteOffset
    xyz = np.frombuffer(blob, "<f4", accessor.count * 3, start).reshape(-1, 3)
    return gltf, xyz


def test_pygltflib_reads_a_y_up_terrain(tmp_path: Path, layers: object) -> None:
    mesh = terrain_mesh(layers)
    out = write_mesh(tmp_path / "terrain.glb", mesh)
    gltf, xyz = _positions(out)
    assert gltf.asset.version == "2.0"
    accessor = gltf.accessors[gltf.meshes[0].primitives[0].attributes.POSITION]
    np.testing.assert_allclose(accessor.min, xyz.min(axis=0), atol=1e-6)
    np.testing.assert_allclose(accessor.max, xyz.max(axis=0), atol=1e-6)
    v = np.asarray(mesh.vertices)
    np.testing.assert_allclose(xyz[:, 0], v[:, 0], atol=1e-5)  # x stays x
    np.testing.assert_allclose(xyz[:, 1], v[:, 2], atol=1e-5)  # up is +y: the height
    np.testing.assert_allclose(xyz[:, 2], -v[:, 1], atol=1e-5)  # map y (left) is glTF -z
    # the terrain lies flat: its smallest extent is along glTF's up axis
    assert int(np.argmin(np.ptp(xyz, axis=0))) == 1


def test_obj_stl_ply_keep_the_map_frame(tmp_path: Path, layers: object) -> None:
    import trimesh

    mesh = terrain_mesh(layers)
    for fmt in ("obj", "stl", "ply"):
        back = trimesh.load(str(write_mesh(tmp_path / f"terrain.{fmt}", mesh)), process=False)
        np.testing.assert_allclose(back.bounds, mesh.bounds, atol=1e-6)  # Z up


def _validator() -> str | None:
    node = shutil.which("node")
    if node is None:
        return None
    probe = subprocess.run(
        [node, "-e", "require.resolve('gltf-validator')"], capture_output=True, check=False
    )
    return node if probe.returncode == 0 else None


@pytest.mark.skipif(_validator() is None, reason="node with npm gltf-validator (NODE_PATH)")
def test_khronos_gltf_validator_finds_no_error(tmp_path: Path, layers: object) -> None:
    out = write_mesh(tmp_path / "terrain.glb", terrain_mesh(layers))
    done = subprocess.run(
        [str(_validator()), "-e", VALIDATE_JS, str(out)],
        capture_output=True,
        text=True,
        check=True,
        env=os.environ,
    )
    issues = json.loads(done.stdout)
    assert (issues["numErrors"], issues["numWarnings"]) == (0, 0), issues["messages"]


def test_our_loader_turns_a_glb_back_to_the_map_frame(tmp_path: Path, layers: object) -> None:
    from workbench.io import load

    mesh = terrain_mesh(layers)
    back = load(write_mesh(tmp_path / "terrain.glb", mesh))
    np.testing.assert_allclose(back.vertices, mesh.vertices, atol=1e-5)
