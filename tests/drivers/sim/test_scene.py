"""Scenes: TOML validation (errors name file, object and key), ray casting, ground truth."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.sim.scene import load_scene, scene_from_mapping
from workbench.resources import CONFIG_DIR
from workbench.schema import ConfigError

CRATE = '[[objects]]\nkind = "box"\nname = "crate"\ncenter = [1.0, 0.0]\nsize = [0.4, 0.4, 0.1]\n'


def _scene_file(tmp_path: Path, objects: str) -> Path:
    head = 'name = "t"\n[ground]\nextent = [-5.0, 5.0, -5.0, 5.0]\n'
    other = '[[objects]]\nkind = "wall"\nstart = [-4.0, 4.0]\nend = [4.0, 4.0]\nheight = 1.0\n'
    path = tmp_path / "yard.toml"
    path.write_text(head + other + other + objects)
    return path


def test_negative_size_names_file_object_and_key(tmp_path: Path) -> None:
    path = _scene_file(tmp_path, CRATE.replace("[0.4, 0.4, 0.1]", "[0.4, -0.4, 0.1]"))
    with pytest.raises(
        ConfigError,
        match=r"yard\.toml: objects\[2\] \(box 'crate'\): size: out of range: got \[0\.4, -0\.4, 0\.1\], every component must be > 0",
    ):
        load_scene(path)


def test_bad_key_names_file_object_and_key(tmp_path: Path) -> None:
    path = _scene_file(tmp_path, CRATE + 'colour = "red"\n')
    with pytest.raises(
        ConfigError,
        match=r"yard\.toml: objects\[2\] \(box 'crate'\): colour: unknown key \(value 'red' \(str\)\); known keys: center, kind, name, obstacle, reflectivity, size, yaw_deg, z",
    ):
        load_scene(path)


def test_bad_scalar_and_kind(tmp_path: Path) -> None:
    cyl = '[[objects]]\nkind = "cylinder"\nname = "post"\ncenter = [0.0, 1.0]\nradius = -0.1\nheight = 1.0\n'
    with pytest.raises(
        ConfigError,
        match=r"yard\.toml: objects\[2\] \(cylinder 'post'\): radius: out of range: got -0\.1, must be > 0\.0",
    ):
        load_scene(_scene_file(tmp_path, cyl))
    with pytest.raises(
        ConfigError,
        match=r"yard\.toml: objects\[2\] \(cone\): kind: expected one of 'box', .* got 'cone' \(str\)",
    ):
        load_scene(_scene_file(tmp_path, '[[objects]]\nkind = "cone"\n'))
    ped = (
        '[[objects]]\nkind = "pedestrian"\nwaypoints = [[0.0, 0.0], [1.0, 0.0]]\nspeed_m_s = 1.5\n'
    )
    with pytest.raises(
        ConfigError,
        match=r"objects\[2\] \(pedestrian\): speed_m_s: out of range: got 1\.5, must be <= 1\.0",
    ):
        load_scene(_scene_file(tmp_path, ped))


def test_bad_ground_and_formula(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"<scene>: ground\.formula: unknown name 'z'"):
        scene_from_mapping({"name": "t", "ground": {"kind": "heightfield", "formula": "sin(z)"}})
    with pytest.raises(ConfigError, match=r"<scene>: ground\.formula: Attribute is not allowed"):
        scene_from_mapping({"name": "t", "ground": {"kind": "heightfield", "formula": "x.real"}})
    with pytest.raises(ConfigError, match=r"<scene>: ground\.extent: must be \[x_min, x_max"):
        scene_from_mapping({"name": "t", "ground": {"extent": [1.0, -1.0, 0.0, 1.0]}})
    with pytest.raises(
        ConfigError, match=r"objects\[0\] \(hole\): center: the hole must lie inside"
    ):
        scene_from_mapping(
            {"name": "t", "ground": {"extent": [-1.0, 1.0, -1.0, 1.0]},
             "objects": [{"kind": "hole", "center": [0.9, 0.0], "size": [0.5, 0.5, 0.2]}]}
        )  # fmt: skip


def test_shipped_scenes_load() -> None:
    for name in ("yard", "room", "rough"):
        scene = load_scene(CONFIG_DIR / "scenes" / f"{name}.toml")
        assert scene.name == name
    yard = load_scene(CONFIG_DIR / "scenes" / "yard.toml")
    heights = sorted(o["height"] for o in yard.objects_truth() if o["kind"] == "box")
    assert heights == pytest.approx([0.03, 0.05, 0.10, 0.20, 0.40])
    kinds = {o["kind"] for o in yard.objects_truth()}
    assert {"box", "ramp", "ditch", "wall", "pedestrian"} <= kinds


@pytest.fixture(scope="module")
def small():
    return scene_from_mapping(
        {
            "name": "small",
            "ground": {"extent": [-5.0, 5.0, -5.0, 5.0], "height": 0.0},
            "objects": [
                {"kind": "box", "name": "crate", "center": [2.0, 0.0], "size": [0.4, 0.4, 0.2]},
                {"kind": "box", "name": "flat", "center": [0.0, -2.0], "size": [0.4, 0.4, 0.03]},
                {"kind": "ditch", "center": [0.0, 2.0], "size": [2.0, 0.4, 0.3], "yaw_deg": 30.0},
                {"kind": "pedestrian", "waypoints": [[-3.0, -3.0], [3.0, -3.0]], "speed_m_s": 1.0},
                {"kind": "ramp", "center": [-2.0, 0.0], "size": [1.5, 0.8, 0.15]},
            ],
        }
    )


def test_height_at_known_answers(small) -> None:
    z = small.height_at(np.array([2.0, 4.0, -2.0 + 0.25, 0.0]), np.array([0.0, 4.0, 0.0, 2.0]))
    # box top, bare ground, ramp 1.0 m up its 1.5 m slope, ditch floor
    np.testing.assert_allclose(z, [0.2, 0.0, 0.10, -0.3], atol=1e-5)
    # the pedestrian walks +x at 1 m/s from (-3, -3): at t = 2 s it stands at (-1, -3)
    assert small.height_at(np.array([-1.0]), np.array([-3.0]), t=2.0)[0] == pytest.approx(1.75)
    assert small.height_at(np.array([-1.0]), np.array([-3.0]), t=None)[0] == pytest.approx(
        0.0, abs=1e-6
    )
    assert np.isnan(small.height_at(np.array([7.0]), np.array([0.0]))[0])


def test_ray_casting_distances_and_ids(small) -> None:
    o = np.array([[0.0, 0.0, 0.1], [-1.0, -5.0, 1.0], [0.0, 0.0, 1.0]])
    d = np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, -1.0]])
    hits = small.cast(o, d, np.array([2.0, 2.0, 2.0]))
    # the crate's near face at x = 1.8; the pedestrian (radius 0.25 at (-1, -3)); the ground
    np.testing.assert_allclose(hits.t, [1.8, 2.0 - 0.25, 1.0], atol=1e-5)
    assert list(hits.object_id) == [1, 4, 0]
    np.testing.assert_allclose(hits.cos_incidence, [1.0, 1.0, 1.0], atol=1e-6)
    np.testing.assert_allclose(hits.reflectivity, [0.5, 0.35, 0.25])
    # pedestrians are left out when no time is given; misses are inf with id -1
    miss = small.cast(o[1:2], d[1:2])
    assert math.isinf(miss.t[0]) and miss.object_id[0] == -1


def test_ground_truth_grid(small) -> None:
    gt = small.ground_truth((-5.0, -5.0), 0.03, (333, 333))
    assert gt.heights.shape == gt.obstacle.shape == gt.object_ids.shape == (333, 333)
    ids, counts = np.unique(gt.object_ids, return_counts=True)
    area = dict(zip(ids.tolist(), (counts * 0.03**2).tolist(), strict=True))
    assert area[1] == pytest.approx(0.16, rel=0.1)  # the crate's 0.4 x 0.4 footprint
    assert area[3] == pytest.approx(0.8, rel=0.1)  # the ditch: 2.0 x 0.4
    # the crate is a positive obstacle, the ditch a negative one, the 3 cm box and the ramp are not
    assert (gt.obstacle[gt.object_ids == 1] == 1).all()
    assert (gt.obstacle[gt.object_ids == 3] == -1).all()
    assert (gt.obstacle[gt.object_ids == 2] == 0).all()
    assert (gt.obstacle[gt.object_ids == 5] == 0).all()
    assert (gt.obstacle[gt.object_ids == 0] == 0).all()
    truth = {o["name"]: o for o in small.objects_truth()}
    assert truth["crate"]["obstacle"] and not truth["flat"]["obstacle"]
    assert truth["ditch3"]["height"] == pytest.approx(-0.3)


def test_heightfield_follows_its_formula() -> None:
    scene = scene_from_mapping(
        {"name": "hf", "ground": {"kind": "heightfield", "extent": [-2.0, 2.0, -2.0, 2.0],
                                  "formula": "0.1*sin(x)*cos(y)", "cell_m": 0.05}}
    )  # fmt: skip
    rng = np.random.default_rng(1)
    x, y = rng.uniform(-1.9, 1.9, 200), rng.uniform(-1.9, 1.9, 200)
    np.testing.assert_allclose(scene.height_at(x, y), 0.1 * np.sin(x) * np.cos(y), atol=2e-4)
    noisy = scene_from_mapping(
        {"name": "n", "ground": {"kind": "heightfield", "extent": [-5.0, 5.0, -5.0, 5.0],
                                 "noise_amplitude_m": 0.03, "noise_seed": 3}}
    )  # fmt: skip
    z = noisy.ground_level(*np.meshgrid(np.linspace(-4, 4, 50), np.linspace(-4, 4, 50)))
    assert 0.015 < z.std() < 0.045
    again = scene_from_mapping(
        {"name": "n", "ground": {"kind": "heightfield", "extent": [-5.0, 5.0, -5.0, 5.0],
                                 "noise_amplitude_m": 0.03, "noise_seed": 3}}
    )  # fmt: skip
    np.testing.assert_array_equal(
        z, again.ground_level(*np.meshgrid(np.linspace(-4, 4, 50), np.linspace(-4, 4, 50)))
    )


def test_mesh_ground_from_a_file(tmp_path: Path) -> None:
    import trimesh

    # a 4 x 4 m plane tilted 0.1 m per metre along x, written as PLY beside the scene
    verts = np.array([[-2.0, -2.0, -0.2], [2.0, -2.0, 0.2], [2.0, 2.0, 0.2], [-2.0, 2.0, -0.2]])
    trimesh.Trimesh(vertices=verts, faces=[[0, 1, 2], [0, 2, 3]]).export(tmp_path / "ground.ply")
    (tmp_path / "s.toml").write_text(
        'name = "m"\n[ground]\nkind = "mesh"\nmesh = "ground.ply"\nextent = [-2.0, 2.0, -2.0, 2.0]\n'
        '[[objects]]\nkind = "box"\ncenter = [1.0, 0.0]\nsize = [0.2, 0.2, 0.3]\n'
    )
    scene = load_scene(tmp_path / "s.toml")
    x = np.array([-1.5, 0.0, 0.5])
    np.testing.assert_allclose(scene.ground_level(x, np.zeros(3)), 0.1 * x, atol=1e-5)
    # the box stands on the lowest ground under its footprint (x = 0.9: 0.09 m)
    assert scene.height_at(np.array([1.0]), np.array([0.0]))[0] == pytest.approx(
        0.09 + 0.3, abs=1e-5
    )
    (tmp_path / "bad.toml").write_text(
        'name = "m"\n[ground]\nkind = "mesh"\nmesh = "nothere.ply"\n'
    )
    with pytest.raises(ConfigError, match=r"bad\.toml: ground\.mesh: cannot read"):
        load_scene(tmp_path / "bad.toml").build()


_VALUES = st.one_of(
    st.floats(-5, 5, allow_nan=False),
    st.integers(-3, 3),
    st.text(max_size=4),
    st.booleans(),
    st.lists(st.floats(-3, 3, allow_nan=False), max_size=4),
)
_KEYS = st.sampled_from(
    ["kind", "name", "center", "size", "radius", "height", "start", "end", "waypoints",
     "yaw_deg", "z", "reflectivity", "speed_m_s", "colour", "thickness", "mode"]
)  # fmt: skip


@settings(max_examples=150, deadline=None)
@given(
    kind=st.sampled_from(
        ["box", "step", "cylinder", "sphere", "ramp", "wall", "hole", "pedestrian", "cone"]
    ),
    table=st.dictionaries(_KEYS, _VALUES, max_size=6),
)
def test_any_object_table_loads_or_names_the_object_and_key(kind: str, table: dict) -> None:
    data = {
        "name": "p",
        "ground": {"extent": [-5.0, 5.0, -5.0, 5.0]},
        "objects": [{"kind": kind, **table}],
    }
    try:
        scene = scene_from_mapping(data, source="p.toml")
    except ConfigError as err:
        assert str(err).startswith("p.toml: objects[0] (")
        assert ": " in str(err)[len("p.toml: objects[0] (") :]
    else:
        assert len(scene.objects) == 1 and scene.objects[0].kind in (kind, table.get("kind"))
