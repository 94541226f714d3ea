"""Scene formulas and mesh names are untrusted input: bounded cost, clear errors naming the file
and the key, and only mesh files for a mesh ground (issue 17)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from drivers.sim.formula import MAX_NODES, Formula
from drivers.sim.scene import load_scene, scene_from_mapping
from workbench.schema import ConfigError, ConfigValueError


def _write(tmp_path: Path, ground: str) -> Path:
    path = tmp_path / "bad.toml"
    path.write_text(f'name = "t"\n[ground]\nextent = [-2.0, 2.0, -2.0, 2.0]\n{ground}\n')
    return path


def _heightfield(tmp_path: Path, formula: str) -> Path:
    return _write(tmp_path, f'kind = "heightfield"\nformula = "{formula}"')


def test_a_huge_integer_power_is_refused_at_once_not_computed(tmp_path: Path) -> None:
    # as Python integers this is a power with a 3-billion-digit result: hours of CPU
    with pytest.raises(ConfigError, match=r"bad\.toml: ground\.formula: .*is not finite at x = "):
        load_scene(_heightfield(tmp_path, "(9**9)**(9**9)"))
    with pytest.raises(ConfigError, match=r"bad\.toml: ground\.formula: .*is not finite"):
        load_scene(_heightfield(tmp_path, "x + 10**400"))


def test_division_by_zero_names_the_file_and_the_key(tmp_path: Path) -> None:
    with pytest.raises(
        ConfigError,
        match=r"bad\.toml: ground\.formula: '1/0' is not finite at x = -2, y = -2 \(got inf\)",
    ):
        load_scene(_heightfield(tmp_path, "1/0"))
    # a function outside its domain somewhere in the extent is the same error
    with pytest.raises(ConfigError, match=r"bad\.toml: ground\.formula: 'log\(x\)' is not finite"):
        load_scene(_heightfield(tmp_path, "log(x)"))


def test_formula_size_is_capped(tmp_path: Path) -> None:
    many = "+".join(["x"] * MAX_NODES)
    with pytest.raises(ConfigError, match=r"bad\.toml: ground\.formula: too large"):
        load_scene(_heightfield(tmp_path, many))
    with pytest.raises(ConfigValueError, match=r"too long: 5001 characters"):
        Formula("x" + " " * 5000)
    with pytest.raises(ConfigValueError, match=r"not an expression|nested too deeply"):
        Formula("(" * 300 + "x" + ")" * 300)


def test_only_the_listed_functions_are_called_and_only_called() -> None:
    with pytest.raises(ConfigValueError, match=r"only sin, cos, .* can be called"):
        Formula("x(1)")
    with pytest.raises(ConfigValueError, match=r"sin is a function: call it"):
        Formula("sin + 1")
    with pytest.raises(ConfigValueError, match=r"keyword is not allowed"):
        Formula("clip(x, a_min=0, a_max=1)")
    for text, node in (
        ("lambda: 1", "Lambda"),
        ("[x][0]", "Subscript"),
        ("x if y else 1", "IfExp"),
    ):
        with pytest.raises(ConfigValueError, match=rf"{node} is not allowed"):
            Formula(text)


def test_valid_formulas_keep_their_values() -> None:
    rng = np.random.default_rng(2)
    x, y = rng.uniform(-3, 3, 100), rng.uniform(-3, 3, 100)
    cases = {
        "0.08*sin(0.5*x) * cos(0.3*y)": 0.08 * np.sin(0.5 * x) * np.cos(0.3 * y),
        "0.1*x**2 - y**3/7": 0.1 * x**2 - y**3 / 7,
        "where(0 < x < 1, 0.2, -0.1)": np.where((x > 0) & (x < 1), 0.2, -0.1),
        "-x // 2 + x % 1.5 + hypot(x, y) * pi / e": -x // 2 + x % 1.5 + np.hypot(x, y) * np.pi / np.e,
        "clip(maximum(x, y), -1, 1) + abs(round(y))": np.clip(np.maximum(x, y), -1, 1) + np.abs(np.round(y)),
    }  # fmt: skip
    for text, expected in cases.items():
        np.testing.assert_array_equal(Formula(text)(x, y), expected, err_msg=text)
    # a constant broadcasts to the points' shape
    assert Formula("0.25")(x, y).shape == x.shape


def test_a_scene_mesh_must_be_a_mesh_file(tmp_path: Path) -> None:
    with pytest.raises(
        ConfigError,
        match=r"bad\.toml: ground\.mesh: '/etc/passwd' is not a mesh file: the suffix must be one of \.ply, \.obj, \.stl, \.glb, \.gltf, \.off",
    ):
        load_scene(_write(tmp_path, 'kind = "mesh"\nmesh = "/etc/passwd"'))
    with pytest.raises(ConfigError, match=r"ground\.mesh: 'notes\.txt' is not a mesh file"):
        load_scene(_write(tmp_path, 'kind = "mesh"\nmesh = "notes.txt"'))
    # an allowed suffix with garbage inside is read by trimesh and refused with the file named
    (tmp_path / "junk.ply").write_bytes(b"this is not a ply file\n")
    with pytest.raises(ConfigError, match=r"bad\.toml: ground\.mesh: "):
        load_scene(_write(tmp_path, 'kind = "mesh"\nmesh = "junk.ply"')).build()
    # upper-case suffixes are mesh files too
    scene = scene_from_mapping(
        {"name": "t", "ground": {"kind": "mesh", "mesh": "ground.PLY"}}, base_dir=tmp_path
    )
    assert scene.config.ground.mesh == "ground.PLY"
