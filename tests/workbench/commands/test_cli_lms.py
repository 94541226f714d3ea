"""The driver's commands: virtual-lms, lms info / stream, record, replay."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from drivers.lms2xx.timing import beam_layout
from drivers.lms2xx.virtual import VirtualLMS291
from tests.conftest import REPO, make_block
from workbench.app.cli import main
from workbench.rangelog import load_range_log, save_range_log

LAYOUT = beam_layout(180, 0.5)


@pytest.fixture
def port() -> Iterator[str]:
    with VirtualLMS291(paced=False) as dev:
        yield dev.serve_pty()


def test_virtual_lms_prints_its_path_first_and_stops_on_sigterm(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    log = tmp_path / "scene.npz"
    save_range_log(log, make_block(4, 361, seed=9).replace(t=np.arange(4) * LAYOUT.scan_period))
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen(
        [
            sys.executable,
            "-m",
            "workbench.app.cli",
            "virtual-lms",
            "--pty",
            "--input",
            str(log),
            "--unpaced",
        ],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
        env=env,
    )
    try:
        assert proc.stdout is not None
        path = proc.stdout.readline().strip()
        assert path.startswith("/dev/pts/")
        assert main(["lms", "info", "--port", path]) == 0
        out = capsys.readouterr().out
        assert (
            "baud        9600" in out and "variant     180 deg / 0.5 deg" in out and "LMS291" in out
        )
        proc.send_signal(signal.SIGTERM)
        assert proc.wait(timeout=10) == 0
        assert "virtual LMS291 stopped" in proc.stderr.read()  # type: ignore[union-attr]
    finally:
        if proc.poll() is None:
            proc.kill()


def test_virtual_lms_on_tcp(capsys: pytest.CaptureFixture[str]) -> None:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    proc = subprocess.Popen(
        [sys.executable, "-m", "workbench.app.cli", "virtual-lms", "--tcp", "0", "--garble", "0.2"],
        stdout=subprocess.PIPE,
        stderr=subprocess.DEVNULL,
        text=True,
        env=env,
    )
    try:
        assert proc.stdout is not None
        url = proc.stdout.readline().strip()
        assert url.startswith("socket://127.0.0.1:")
        assert main(["lms", "info", "--port", url, "--json"]) == 0
        assert '"baud": 9600' in capsys.readouterr().out
    finally:
        proc.terminate()
        proc.wait(timeout=10)


def test_lms_stream_record_and_replay(
    port: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert (
        main(
            [
                "lms",
                "stream",
                "--port",
                port,
                "--baud",
                "500000",
                "--count",
                "12",
                "--out",
                str(tmp_path / "log.npz"),
            ]
        )
        == 0
    )
    assert "12 scans x 361 beams" in capsys.readouterr().out
    log = load_range_log(tmp_path / "log.npz")
    np.testing.assert_array_equal(log.t, np.arange(12) * LAYOUT.scan_period)
    assert log.meta["clock"] == "device" and log.codes is not None

    run = tmp_path / "run.mcap"
    assert main(["record", "--port", port, "--out", str(run), "--count", "15"]) == 0
    assert "15 scans" in capsys.readouterr().out
    assert main(["replay", str(run), "--out", str(tmp_path / "back.npz")]) == 0
    assert "15 scans x 361 beams" in capsys.readouterr().out
    back = load_range_log(tmp_path / "back.npz")
    assert back.n_scans == 15 and back.t[0] == 0.0
    # record refuses to clobber the recording
    assert main(["record", "--port", port, "--out", str(run), "--count", "1"]) == 2
    assert "exists; pass --force" in capsys.readouterr().err


def test_record_a_source_and_replay_it(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    log = tmp_path / "in.npz"
    block = make_block(6, 181, seed=4, full=True)
    save_range_log(log, block)
    assert main(["record", "--port", f"npz://{log}", "--out", str(tmp_path / "src.mcap")]) == 0
    assert main(["replay", str(tmp_path / "src.mcap"), "--out", str(tmp_path / "src.npz")]) == 0
    capsys.readouterr()
    back = load_range_log(tmp_path / "src.npz")
    np.testing.assert_array_equal(back.tilt, block.tilt)
    np.testing.assert_allclose(back.ranges, block.ranges, rtol=1e-6)


def test_command_errors(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert (
        main(
            ["lms", "stream", "--port", "loop://", "--count", "0", "--out", str(tmp_path / "x.npz")]
        )
        == 2
    )
    assert "--count 0: at least 1 scan" in capsys.readouterr().err
    assert main(["virtual-lms", "--garble", "2"]) == 2
    assert "--garble 2.0: a rate within 0 … 1" in capsys.readouterr().err
    assert main(["replay", str(tmp_path / "none.mcap")]) == 2
    assert "none.mcap: no such recording" in capsys.readouterr().err
