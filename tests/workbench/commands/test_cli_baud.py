"""`lms stream` and `record` switch to the robot config's link speed unless `--baud keep`."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from drivers.lms2xx.virtual import VirtualLMS291
from workbench.app.cli import main
from workbench.app.config import load_robot
from workbench.rangelog import load_range_log


@pytest.fixture
def device() -> Iterator[VirtualLMS291]:
    with VirtualLMS291(paced=False) as dev:
        dev.port = dev.serve_pty()  # type: ignore[attr-defined]
        yield dev


def test_stream_switches_to_the_robot_configs_speed_by_default(device, tmp_path: Path, capsys):
    assert load_robot().lms.baud == 500000
    out = tmp_path / "log.npz"
    assert main(["lms", "stream", "--port", device.port, "--count", "3", "--out", str(out)]) == 0
    assert device.baud == 500000
    assert load_range_log(out).meta["baud"] == 500000
    capsys.readouterr()


def test_stream_keeps_the_power_on_speed_with_baud_keep(device, tmp_path: Path, capsys):
    out = tmp_path / "log.npz"
    argv = ["lms", "stream", "--port", device.port, "--count", "2", "--out", str(out)]
    assert main([*argv, "--baud", "keep"]) == 0
    assert device.baud == 9600 and load_range_log(out).meta["baud"] == 9600
    capsys.readouterr()


def test_record_switches_too_and_a_robot_file_sets_the_speed(device, tmp_path: Path, capsys):
    robot = tmp_path / "robot.toml"
    text = (Path(__file__).parents[3] / "configs" / "robot" / "morcs1.toml").read_text()
    robot.write_text(text.replace("baud = 500000", "baud = 38400"))
    argv = ["record", "--port", device.port, "--count", "2"]
    assert main([*argv, "--out", str(tmp_path / "a.mcap"), "--robot", str(robot)]) == 0
    assert device.baud == 38400
    assert main([*argv, "--out", str(tmp_path / "b.mcap")]) == 0
    assert device.baud == 500000
    capsys.readouterr()


def test_lms_info_keeps_the_speed_and_a_wrong_baud_is_refused(device, capsys):
    assert main(["lms", "info", "--port", device.port]) == 0
    assert device.baud == 9600
    capsys.readouterr()
    with pytest.raises(SystemExit) as err:
        main(
            [
                "lms",
                "stream",
                "--port",
                device.port,
                "--count",
                "1",
                "-o",
                "x.npz",
                "--baud",
                "115200",
            ]
        )
    assert err.value.code == 2
    assert "invalid choice: '115200' (choose from keep, 9600, 19200, 38400, 500000)" in (
        capsys.readouterr().err
    )
