"""`workbench compare` stopped by SIGTERM: every process it started ends (the pool's workers, the
forkserver, the resource tracker), its staged run directory goes, and it exits 143."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import psutil

from tests.conftest import REPO
from tests.workbench.study.test_compare import TINY


def test_sigterm_ends_the_workers_and_the_forkserver(tmp_path: Path) -> None:
    cfg = tmp_path / "compare.toml"
    cfg.write_text(TINY.replace("seconds = 1.2", "seconds = 600.0"))  # cells that run long
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    cmd = [sys.executable, "-m", "workbench.app.cli", "--quiet", "compare", "--config", str(cfg)]
    proc = subprocess.Popen(
        [*cmd, "--out", str(tmp_path / "run"), "--workers", "2", "--no-plots"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )
    me = psutil.Process(proc.pid)
    children: list[psutil.Process] = []
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:  # the forkserver and both workers are up
        children = me.children(recursive=True)
        if len(children) >= 4:
            break
        time.sleep(0.2)
    assert len(children) >= 4, [c.cmdline() for c in children]
    time.sleep(1.0)  # the workers are inside their cells
    proc.send_signal(signal.SIGTERM)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 143, err
    assert "workbench: terminated" in err
    _, alive = psutil.wait_procs(children, timeout=30)
    assert not alive, [(p.pid, p.cmdline()) for p in alive]
    left = sorted(p.name for p in tmp_path.iterdir() if p.name != ".run.lock")  # the run's flock
    assert left == ["compare.toml"]  # no staging, no half run directory
