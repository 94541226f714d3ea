"""Poisson and ball pivoting run in a worker process with a time limit (issue 17, item 4): a run
past the limit or a crash inside Open3D is a clear error, never a hang or a segfault."""

from __future__ import annotations

import os
import signal

import numpy as np
import pytest

from workbench.app.cli import main
from workbench.io import write_ply
from workbench.io.meshes import MESH_TIMEOUT_S, MeshError, surface_mesh
from workbench.io.worker import WorkerCrashed, WorkerTimeout, run_in_worker


def _segfault() -> None:
    os.kill(os.getpid(), signal.SIGSEGV)


def _fail(text: str) -> None:
    raise ValueError(text)


def _add(a: int, b: int) -> int:
    return a + b


def _cloud(n: int = 400) -> dict[str, np.ndarray]:
    gen = np.random.default_rng(4)
    x, y = gen.uniform(0, 2, n), gen.uniform(0, 2, n)
    return {"x": x, "y": y, "z": 0.1 * np.sin(x) * np.cos(y)}


def test_the_worker_returns_raises_and_reports_a_crash() -> None:
    assert run_in_worker(_add, {"a": 2, "b": 3}, timeout=None, what="add") == 5
    with pytest.raises(ValueError, match="bad input"):
        run_in_worker(_fail, {"text": "bad input"}, timeout=None, what="fail")
    with pytest.raises(WorkerCrashed, match=r"segfault test: the worker process died \(SIGSEGV\)"):
        run_in_worker(_segfault, {}, timeout=None, what="segfault test")


def test_a_run_past_the_limit_is_stopped_with_a_clear_error() -> None:
    # a spawned interpreter cannot even start within a millisecond: the limit always passes
    with pytest.raises(WorkerTimeout, match=r"time limit of 0\.001 s"):
        run_in_worker(_add, {"a": 1, "b": 1}, timeout=0.001, what="add")
    with pytest.raises(MeshError, match=r"poisson on 400 points: no result within .*--timeout"):
        surface_mesh(_cloud(), method="poisson", timeout=0.001)
    assert MESH_TIMEOUT_S == 300.0  # the documented default (export --help, README)


@pytest.mark.parametrize("method", ["poisson", "ball-pivoting"])
def test_export_timeout_option(method, tmp_path, capsys) -> None:
    cloud = write_ply(tmp_path / "c.ply", _cloud())
    out = tmp_path / "m.ply"
    argv = ["export", str(cloud), "--method", method, "--out", str(out)]
    assert main([*argv, "--timeout", "0.001"]) == 2
    errors = [line for line in capsys.readouterr().err.splitlines() if "error" in line]
    assert len(errors) == 1 and "time limit of 0.001 s" in errors[0] and "--timeout" in errors[0]
    assert not out.exists()
    assert main([*argv, "--timeout", "120"]) == 0
    assert out.stat().st_size > 0
