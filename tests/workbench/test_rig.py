"""A recording's geometry travels with it: the mount in `meta` drives convert, filter, map and
export; --robot overrides it; a log without one gets the default robot with a notice; the shared
3DTK scans convert back to their own x y z (≤ 1 mm)."""

from __future__ import annotations

import json
import logging
from pathlib import Path

import numpy as np
import pytest

from workbench.app.cli import main
from workbench.app.config import load_robot
from workbench.app.rig import resolve_mount, resolve_rig
from workbench.cloud import block_to_cloud
from workbench.geometry import Mount
from workbench.io import read_ply
from workbench.mount import RigError, mount_from_meta, mount_to_meta, rig_meta
from workbench.rangelog import load_range_log, save_range_log
from workbench.resources import CONFIG_DIR

from ..conftest import SHARED_DATA, make_block

UOS_DIR = SHARED_DATA / "real" / "3dtk-nodding-sick"
MORCS1 = CONFIG_DIR / "robot" / "morcs1.toml"
ODD = Mount(d0=0.31, d1=-0.04, d2=0.12)  # no shipped robot has it


def _points(path: Path) -> np.ndarray:
    f = read_ply(path)
    return np.column_stack([f["x"], f["y"], f["z"]])


def _log(tmp_path: Path, mount: Mount | None, name: str = "log.npz") -> tuple[Path, object]:
    block = make_block(6, 181, seed=4, full=True)
    meta = dict(block.meta)
    if mount is not None:
        meta["mount"] = mount_to_meta(mount)
    block = block.replace(meta=meta)
    return save_range_log(tmp_path / name, block), block


# -- the meta helpers ---------------------------------------------------------------------------
def test_mount_from_meta_reads_table_and_json_text() -> None:
    assert mount_from_meta({"mount": mount_to_meta(ODD)}) == ODD
    assert mount_from_meta({"mount": json.dumps(mount_to_meta(ODD))}) == ODD  # MCAP metadata
    assert mount_from_meta({}) is None and mount_from_meta(None) is None


@pytest.mark.parametrize(
    ("mount", "match"),
    [
        ({"d0": 0.1, "d1": 0.0}, r"log\.npz: meta key 'mount\.d2' is missing"),
        ({"d0": 0.1, "d1": 0.0, "d2": "x"}, r"'mount\.d2' must be a finite number"),
        ({"d0": 0.1, "d1": 0.0, "d2": 0.0, "h": 1}, r"'mount\.h' is unknown"),
        ([0.1, 0.0, 0.0], r"must be a table d0, d1, d2"),
    ],
)
def test_a_malformed_mount_names_source_and_key(mount, match) -> None:
    with pytest.raises(RigError, match=match):
        mount_from_meta({"mount": mount}, source="log.npz")


def test_resolve_rig_override_meta_default(caplog) -> None:
    meta = {"mount": mount_to_meta(ODD), "robot": "rig-x"}
    rig = resolve_rig(meta, MORCS1, source="a.npz")
    assert rig.mount == load_robot().mount.to_mount() and rig.origin.startswith("--robot")
    rig = resolve_rig(meta, None, source="a.npz")
    assert rig.mount == ODD and rig.name == "rig-x" and rig.origin == "recording"
    with caplog.at_level(logging.WARNING, logger="workbench.app.rig"):
        rig = resolve_rig({}, None, source="b.npz")
    assert rig.mount == load_robot().mount.to_mount()
    notes = [r.getMessage() for r in caplog.records if r.name == "workbench.app.rig"]
    assert len(notes) == 1 and "b.npz has no mount" in notes[0] and "--robot" in notes[0]
    assert resolve_mount(meta, None) == ODD
    assert resolve_mount({}, ODD) == ODD


def test_rig_meta_carries_mount_name_and_sensor() -> None:
    meta = rig_meta(load_robot())
    assert meta["mount"] == {"d0": 0.80, "d1": 0.025, "d2": 0.075}
    assert meta["robot"] == "MORCS-1"
    assert meta["lms"]["resolution_deg"] == 0.5 and meta["lms"]["units"] == "cm"


# -- the commands -------------------------------------------------------------------------------
def test_convert_uses_the_logs_mount_and_robot_overrides(tmp_path, caplog) -> None:
    log, block = _log(tmp_path, ODD)
    assert main(["convert", str(log), "-o", str(tmp_path / "a.ply")]) == 0
    want = block_to_cloud(block, ODD)
    np.testing.assert_allclose(
        _points(tmp_path / "a.ply"), np.column_stack([want[a] for a in "xyz"])
    )
    assert main(["convert", str(log), "-o", str(tmp_path / "b.ply"), "--robot", str(MORCS1)]) == 0
    want = block_to_cloud(block, load_robot().mount.to_mount())
    np.testing.assert_allclose(
        _points(tmp_path / "b.ply"), np.column_stack([want[a] for a in "xyz"])
    )
    bare, block2 = _log(tmp_path, None, "bare.npz")
    with caplog.at_level(logging.WARNING, logger="workbench.app.rig"):
        assert main(["convert", str(bare), "-o", str(tmp_path / "c.ply")]) == 0
    assert any("bare.npz has no mount" in r.getMessage() for r in caplog.records)
    want = block_to_cloud(block2, load_robot().mount.to_mount())
    np.testing.assert_allclose(
        _points(tmp_path / "c.ply"), np.column_stack([want[a] for a in "xyz"])
    )


def test_map_and_filter_use_the_logs_mount(tmp_path) -> None:
    from workbench.io.mapfile import load_map
    from workbench.maps import MapPipeline

    log, block = _log(tmp_path, ODD)
    assert main(["map", "--input", str(log), "--out", str(tmp_path / "m"), "-f", "none"]) == 0
    got = load_map(tmp_path / "m" / "map.npz")
    pipe = MapPipeline(ODD, None, "none")
    pipe.push(block)
    want = pipe.finish()
    np.testing.assert_array_equal(got.origin, want.origin)
    np.testing.assert_array_equal(got.layers["height"], want.layers["height"])
    assert (
        main(
            [
                "map",
                "--input",
                str(log),
                "--out",
                str(tmp_path / "r"),
                "-f",
                "none",
                "--robot",
                str(MORCS1),
            ]
        )
        == 0
    )
    moved = load_map(tmp_path / "r" / "map.npz")
    pipe = MapPipeline(load_robot().mount.to_mount(), None, "none")
    pipe.push(block)
    want = pipe.finish()
    np.testing.assert_array_equal(moved.origin, want.origin)
    np.testing.assert_array_equal(moved.layers["height"], want.layers["height"])
    # filter keeps the mount in the output log (sor works on world points)
    out = tmp_path / "f.npz"
    assert main(["filter", "--input", str(log), "--output", str(out), "--method", "none"]) == 0
    assert mount_from_meta(load_range_log(out).meta) == ODD


def test_export_of_a_log_uses_its_mount(tmp_path) -> None:
    log, block = _log(tmp_path, ODD)
    assert main(["export", str(log), "--out", str(tmp_path / "a.ply")]) == 0
    want = block_to_cloud(block, ODD)
    np.testing.assert_allclose(
        _points(tmp_path / "a.ply"), np.column_stack([want[a] for a in "xyz"]), atol=1e-6
    )


# -- the shared 3DTK scans ----------------------------------------------------------------------
@pytest.mark.realdata
@pytest.mark.skipif(not UOS_DIR.is_dir(), reason="shared 3DTK data absent")
@pytest.mark.parametrize("name", ["scan000", "scan001", "scan002"])
def test_3dtk_import_convert_reproduces_the_points(tmp_path, name) -> None:
    """import → convert (no --robot): every returned point back at its x y z to ≤ 1 mm (in the
    scan's own frame: the .pose is moved aside, as 3DTK's points are not posed)."""
    from drivers.importers import THREEDTK_NO_RETURN_M, threedtk_to_robot

    src = tmp_path / f"{name}.3d"
    src.write_bytes((UOS_DIR / f"{name}.3d").read_bytes())  # without its .pose
    log = tmp_path / "s.npz"
    assert main(["import", "--format", "3dtk", str(src), "--out", str(log)]) == 0
    assert main(["convert", str(log), "--out", str(tmp_path / "s.ply")]) == 0
    truth = threedtk_to_robot(np.loadtxt(src))
    truth = truth[np.linalg.norm(truth, axis=1) < THREEDTK_NO_RETURN_M - 5e-4]
    got = _points(tmp_path / "s.ply")
    assert got.shape == truth.shape
    assert float(np.abs(got - truth).max()) <= 1e-3
    # and with its pose: the same points moved by the pose (the world frame of the scan)
    posed = tmp_path / "posed.npz"
    assert main(["import", "-f", "3dtk", str(UOS_DIR / f"{name}.3d"), "-o", str(posed)]) == 0
    assert main(["convert", str(posed), "--out", str(tmp_path / "p.ply")]) == 0
    assert _points(tmp_path / "p.ply").shape == truth.shape
