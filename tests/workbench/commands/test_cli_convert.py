"""`workbench convert`: a range log to a PLY that Open3D reads back, and back again."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np

from tests.conftest import make_block
from workbench.app.cli import main
from workbench.io import read_ply
from workbench.rangelog import load_range_log, save_range_log


def test_convert_log_to_ply_open3d_reads_the_finite_points(tmp_path: Path) -> None:
    import open3d as o3d

    block = make_block(8, 361, seed=9, full=True)
    log = save_range_log(tmp_path / "log.npz", block)
    assert main(["convert", str(log), "--out", str(tmp_path / "cloud.ply")]) == 0
    cloud = o3d.io.read_point_cloud(str(tmp_path / "cloud.ply"))
    pts = np.asarray(cloud.points)
    assert len(pts) == int(np.isfinite(block.ranges).sum())
    assert np.isfinite(pts).all()
    fields = read_ply(tmp_path / "cloud.ply")
    np.testing.assert_allclose(pts[:, 0], fields["x"])
    assert {"time", "range", "beam", "scan", "label", "keep"} <= set(fields)


def test_convert_round_trip_ply_back_to_log(tmp_path: Path) -> None:
    block = make_block(6, 181, seed=11, full=True).replace(pose=None)
    log = save_range_log(tmp_path / "a.npz", block)
    assert main(["convert", str(log), "-o", str(tmp_path / "a.ply")]) == 0
    assert main(["convert", str(tmp_path / "a.ply"), "-o", str(tmp_path / "b.npz")]) == 0
    back = load_range_log(tmp_path / "b.npz")
    np.testing.assert_array_equal(np.isnan(back.ranges), np.isnan(block.ranges))
    np.testing.assert_allclose(back.ranges, block.ranges, rtol=1e-6, equal_nan=True)
    np.testing.assert_allclose(back.t, block.t, atol=1e-9)
    np.testing.assert_allclose(back.beam_time, block.beam_time, atol=1e-9)
    np.testing.assert_allclose(back.tilt, block.tilt, atol=1e-6)
    np.testing.assert_array_equal(
        back.keep[np.isfinite(block.ranges)], block.keep[np.isfinite(block.ranges)]
    )


def test_convert_refuses_unknown_suffix(tmp_path: Path, capsys) -> None:
    assert main(["convert", str(tmp_path / "x.txt"), "-o", str(tmp_path / "y.ply")]) == 2
    assert "cannot convert" in capsys.readouterr().err


def test_console_script_help_and_version() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "workbench.app.cli", "--help"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert "convert" in out.stdout
    ver = subprocess.run(
        [sys.executable, "-m", "workbench.app.cli", "--version"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert ver.stdout.startswith("workbench ")


def test_import_workbench_does_not_import_heavy_libraries() -> None:
    code = (
        "import sys, workbench, workbench.geometry, workbench.io, workbench.app.cli; workbench.app.cli.build_parser(); "
        "print(sorted(m for m in ('open3d','trimesh','matplotlib','serial') if m in sys.modules))"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "[]"
