"""`workbench view` under a virtual X server: the window frames the data, not its far impulses.

Xvfb comes with `make test` (APT_PACKAGES in the Makefile); run straight from pytest on a
machine without it, the test is skipped with that hint.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from workbench.io.ply import write_ply

pytestmark = pytest.mark.skipif(
    shutil.which("Xvfb") is None, reason="Xvfb is not installed (make test installs it: xvfb)"
)

ROOT = Path(__file__).resolve().parents[3]


def _yard_with_impulses(path: Path) -> None:
    """A 6 × 4 m floor with a 40 cm box and 1 % impulse points 40 … 70 m away."""
    gen = np.random.default_rng(3)
    n = 20_000
    x, y = gen.uniform(0, 6, n), gen.uniform(0, 4, n)
    z = np.where((abs(x - 3) < 0.3) & (abs(y - 2) < 0.3), 0.4, 0.0) + gen.normal(0, 0.005, n)
    k = n // 100
    direction = gen.normal(size=(k, 3))
    direction /= np.linalg.norm(direction, axis=1, keepdims=True)
    far = np.array([3.0, 2.0, 0.0]) + direction * gen.uniform(40, 70, (k, 1))
    write_ply(
        path,
        {
            "x": np.r_[x, far[:, 0]],
            "y": np.r_[y, far[:, 1]],
            "z": np.r_[z, far[:, 2]],
        },
    )


def _start_xvfb() -> tuple[subprocess.Popen, str]:
    read, write = os.pipe()
    proc = subprocess.Popen(
        ["Xvfb", "-displayfd", str(write), "-screen", "0", "1024x768x24", "-nolisten", "tcp"],
        pass_fds=(write,),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    os.close(write)
    with os.fdopen(read) as f:
        number = f.readline().strip()
    if not number:
        proc.kill()
        pytest.fail("Xvfb did not report a display number")
    return proc, f":{number}"


def test_view_window_frames_the_data_not_the_far_impulses(tmp_path) -> None:
    from PIL import Image

    cloud = tmp_path / "yard.ply"
    _yard_with_impulses(cloud)
    shot = tmp_path / "shot.png"
    xvfb, display = _start_xvfb()
    try:
        env = dict(os.environ, DISPLAY=display, PYTHONPATH=str(ROOT))
        env.pop("WAYLAND_DISPLAY", None)
        proc = subprocess.run(
            [
                sys.executable,
                "-m",
                "workbench.app.cli",
                "view",
                str(cloud),
                "--screenshot",
                str(shot),
            ],
            env=env,
            capture_output=True,
            text=True,
            timeout=300,
            check=False,
        )
    finally:
        xvfb.kill()
        xvfb.wait(10)
    assert proc.returncode == 0, proc.stderr[-2000:]
    with Image.open(shot) as img:
        px = np.asarray(img.convert("RGB")).astype(int)
    assert px.shape[:2] == (900, 1280)
    drawn = (px < 235).any(axis=2)  # not the white background
    assert drawn.mean() > 0.08, "the window is (nearly) empty"
    # the floor fills the window: the rows and columns with many drawn pixels span most of it
    # (framed on everything, the 6 m floor is a dot in a 140 m scene: about 4 % of the width)
    cols = np.flatnonzero(drawn.sum(axis=0) > 20)
    rows = np.flatnonzero(drawn.sum(axis=1) > 20)
    assert (cols.max() - cols.min()) / px.shape[1] > 0.45
    assert (rows.max() - rows.min()) / px.shape[0] > 0.25
    # and it is in the middle, not cut by the window's edge
    assert 0.3 < cols.mean() / px.shape[1] < 0.7
    assert cols.min() > 0 and cols.max() < px.shape[1] - 1
