"""`workbench lms stream` writes as it goes: Ctrl-C, a device lost for good and kill -9 keep the
scans that arrived (the virtual LMS291 says what it sent)."""

from __future__ import annotations

import functools
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from drivers.lms2xx import client
from drivers.lms2xx.virtual import VirtualLMS291
from drivers.recording import read_recording
from tests.conftest import REPO
from workbench.app.cli import main
from workbench.rangelog import load_range_log


def _wait_for_scans(path: Path, n: int, proc: subprocess.Popen[bytes] | None = None) -> int:
    deadline = time.monotonic() + 60
    seen = 0
    while seen < n and time.monotonic() < deadline:
        time.sleep(0.1)
        if path.exists():
            seen = len(list(read_recording(path)))
        if proc is not None:
            assert proc.poll() is None, proc.stderr.read().decode() if proc.stderr else ""
    assert seen >= n
    return seen


def _stream(port: str, out: Path) -> subprocess.Popen[bytes]:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    argv = ["lms", "stream", "--port", port, "--baud", "500000", "--count", "100000"]
    return subprocess.Popen(
        [sys.executable, "-m", "workbench.app.cli", "--quiet", *argv, "--out", str(out)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=env,
    )


def _check_sent(dev: VirtualLMS291, codes: np.ndarray, scan_index: np.ndarray) -> None:
    """Every scan is one the device sent, in order: the session's scan 0 is the first one the
    client received, device scan d0 (on a loaded machine the first may be lost to a full pty)."""
    assert np.all(np.diff(scan_index) >= 1)
    d0 = next(
        i
        for i in range(100_000)
        if (w := dev.sent_words(i)) is not None and np.array_equal(w, codes[0])
    )
    for k, (row, i) in enumerate(zip(codes, scan_index, strict=True)):
        want = dev.sent_words(d0 + int(i))
        assert want is not None
        np.testing.assert_array_equal(row, want, err_msg=f"row {k} scan {i}")


@pytest.mark.parametrize("suffix", [".npz", ".mcap"])
def test_ctrl_c_keeps_the_scans_so_far(tmp_path: Path, suffix: str) -> None:
    out = tmp_path / f"scans{suffix}"
    journal = out if suffix == ".mcap" else tmp_path / "scans.npz.partial.mcap"
    with VirtualLMS291(paced=True) as dev:
        proc = _stream(dev.serve_pty(), out)
        try:
            seen = _wait_for_scans(journal, 20, proc)  # on disk while streaming
            proc.send_signal(signal.SIGINT)
            assert proc.wait(timeout=30) == 0, proc.stderr.read().decode()  # type: ignore[union-attr]
        finally:
            if proc.poll() is None:
                proc.kill()
        assert b"interrupted after" in proc.stderr.read()  # type: ignore[union-attr]
        if suffix == ".npz":
            log = load_range_log(out)
            assert not journal.exists()  # made into the range log, then removed
            idx = np.rint(log.t / (2 / 75)).astype(int)  # device clock: t = i * scan period
            codes = log.codes
        else:
            back = list(read_recording(out))
            idx = np.array([b.meta["scan_index"] for b in back])
            codes = np.concatenate([b.codes for b in back])
        assert len(idx) >= seen and idx[0] == 0
        _check_sent(dev, codes, idx)


def test_a_device_lost_for_good_keeps_the_scans_so_far(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    """The port goes away and does not come back within the reconnect timeout: the error is
    reported (rc 2) and the range log holds every scan that arrived."""
    monkeypatch.setattr(
        client.LMS2xx,
        "__init__",
        functools.partialmethod(client.LMS2xx.__init__, reconnect_timeout=0.5),
    )
    out = tmp_path / "scans.npz"
    with VirtualLMS291(paced=True) as dev:
        port = dev.serve_pty()

        def pull_the_cable() -> None:
            _wait_for_scans(tmp_path / "scans.npz.partial.mcap", 15)
            dev.disconnect(30.0)

        puller = threading.Thread(target=pull_the_cable)
        puller.start()
        argv = ["--quiet", "lms", "stream", "--port", port, "--baud", "500000"]
        rc = main([*argv, "--count", "100000", "--out", str(out)])
        puller.join()
        err = capsys.readouterr().err
        assert rc == 2 and "did not come back within 0.5 s" in err
        assert "scans that arrived are saved" in err
        log = load_range_log(out)
        assert log.n_scans >= 15
        idx = np.rint(log.t / (2 / 75)).astype(int)
        _check_sent(dev, log.codes, idx)
        assert not (tmp_path / "scans.npz.partial.mcap").exists()


def test_kill_9_of_lms_stream_leaves_a_replayable_journal(tmp_path: Path) -> None:
    out = tmp_path / "scans.npz"
    journal = tmp_path / "scans.npz.partial.mcap"
    with VirtualLMS291(paced=True) as dev:
        proc = _stream(dev.serve_pty(), out)
        try:
            seen = _wait_for_scans(journal, 15, proc)
            proc.send_signal(signal.SIGKILL)
            proc.wait(timeout=10)
        finally:
            if proc.poll() is None:
                proc.kill()
        assert not out.exists()
        back = list(read_recording(journal))
        assert len(back) >= seen
        idx = np.array([b.meta["scan_index"] for b in back])
        _check_sent(dev, np.concatenate([b.codes for b in back]), idx)
