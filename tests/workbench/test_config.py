"""Config loading: every error names the file, the key and the value received."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.robot_config import RobotConfig
from workbench.app.config import load_robot
from workbench.resources import CONFIG_DIR
from workbench.schema import ConfigError, from_mapping, load_config, spec


def test_the_paper_robot_loads() -> None:
    robot = load_robot()
    assert robot.mount.d1 == 0.025 and robot.mount.d2 == 0.075
    assert (robot.turret.pan_min_deg, robot.turret.pan_max_deg) == (-150.0, 150.0)
    assert (robot.turret.tilt_min_deg, robot.turret.tilt_max_deg) == (-50.0, 15.0)
    assert (robot.turret.pan_speed_max_deg_s, robot.turret.tilt_speed_max_deg_s) == (16.0, 8.0)
    assert robot.lms.n_beams == 361 and robot.lms.units == "cm" and robot.lms.baud == 500000


def _robot_text() -> str:
    return (CONFIG_DIR / "robot" / "morcs1.toml").read_text()


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "robot.toml"
    path.write_text(text)
    return path


def test_unknown_key(tmp_path: Path) -> None:
    path = _write(tmp_path, _robot_text().replace("d1 = 0.025", "d1 = 0.025\nd3 = 1.0"))
    with pytest.raises(
        ConfigError, match=r"robot\.toml: mount\.d3: unknown key \(value 1\.0 \(float\)\)"
    ):
        load_robot(path)


def test_missing_key(tmp_path: Path) -> None:
    text = "\n".join(line for line in _robot_text().splitlines() if not line.startswith("d2 "))
    with pytest.raises(ConfigError, match=r"robot\.toml: mount\.d2: missing key"):
        load_robot(_write(tmp_path, text))


def test_wrong_type(tmp_path: Path) -> None:
    path = _write(tmp_path, _robot_text().replace("d0 = 0.80", 'd0 = "high"'))
    with pytest.raises(
        ConfigError, match=r"robot\.toml: mount\.d0: expected a number, got 'high' \(str\)"
    ):
        load_robot(path)


def test_out_of_range(tmp_path: Path) -> None:
    path = _write(
        tmp_path, _robot_text().replace("tilt_speed_max_deg_s = 8.0", "tilt_speed_max_deg_s = -8.0")
    )
    with pytest.raises(
        ConfigError, match=r"turret\.tilt_speed_max_deg_s: out of range: got -8\.0, must be > 0\.0"
    ):
        load_robot(path)


def test_choice(tmp_path: Path) -> None:
    path = _write(tmp_path, _robot_text().replace('units = "cm"', 'units = "inch"'))
    with pytest.raises(
        ConfigError, match=r"lms\.units: expected one of 'cm', 'mm', got 'inch' \(str\)"
    ):
        load_robot(path)


def test_cross_field_rule(tmp_path: Path) -> None:
    path = _write(tmp_path, _robot_text().replace("resolution_deg = 0.5", "resolution_deg = 0.25"))
    with pytest.raises(ConfigError, match=r"lms\.resolution_deg: 0\.25 deg is only available"):
        load_robot(path)


def test_limits_order(tmp_path: Path) -> None:
    path = _write(tmp_path, _robot_text().replace("tilt_min_deg = -50.0", "tilt_min_deg = 20.0"))
    with pytest.raises(
        ConfigError, match=r"turret\.tilt_min_deg: must be < tilt_max_deg \(15\.0\), got 20\.0"
    ):
        load_robot(path)


def test_bool_is_not_a_number(tmp_path: Path) -> None:
    path = _write(tmp_path, _robot_text().replace("d0 = 0.80", "d0 = true"))
    with pytest.raises(ConfigError, match=r"mount\.d0: expected a number, got True \(bool\)"):
        load_robot(path)


def test_not_toml(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"robot\.toml: not valid TOML"):
        load_robot(_write(tmp_path, "[mount\n"))


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError, match=r"nothere\.toml: file not found"):
        load_config(tmp_path / "nothere.toml", RobotConfig)


@dataclass(frozen=True)
class _Section:
    rate: float = field(default=1.0, metadata=spec(lo=0.0, hi=10.0))
    count: int = 3
    names: tuple[str, ...] = ()


@given(
    st.dictionaries(
        st.text(min_size=1, max_size=8),
        st.one_of(
            st.integers(),
            st.floats(),
            st.text(),
            st.booleans(),
            st.lists(st.integers(), max_size=3),
        ),
        max_size=5,
    )
)
@settings(max_examples=200, deadline=None)
def test_loader_accepts_or_raises_config_error_only(data: dict) -> None:
    try:
        got = from_mapping(data, _Section, source="prop.toml")
    except ConfigError as err:
        assert str(err).startswith("prop.toml: ")
    else:
        assert 0.0 <= got.rate <= 10.0 and isinstance(got.count, int)
