"""Hostile input (issue 26): each reader refuses a lying header before it allocates, naming the
file and the number it found, and turns its library's failures into one error naming the file;
scene values and manifests are bounded. (The fuzzer over every reader: tests/e2e/test_fuzz_readers.py.)
"""

from __future__ import annotations

import json
import struct
import zipfile
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import make_block
from workbench.app.cli import main
from workbench.errors import WorkbenchError
from workbench.io.cloud_readers import read_cloud
from workbench.io.las import write_las
from workbench.io.lasguard import LasReadError, check_las_header
from workbench.rangelog import RangeLogError, load_range_log, save_range_log


def _cloud(n: int = 50) -> dict[str, np.ndarray]:
    gen = np.random.default_rng(0)
    return {a: gen.uniform(-1, 1, n) for a in "xyz"}


def test_an_npz_header_asking_for_terabytes_is_refused_before_allocating(tmp_path) -> None:
    """numpy allocates the shape an .npy header declares (7.28 TiB from a 60-byte header)."""
    good = save_range_log(tmp_path / "good.npz", make_block(3, 11), compress=False)
    bad = tmp_path / "bad.npz"
    with zipfile.ZipFile(good) as src, zipfile.ZipFile(bad, "w") as dst:
        for info in src.infolist():
            data = src.read(info)
            if info.filename == "ranges.npy":
                data = data.replace(b"(3, 11)", b"(1000000000000, 1000)", 1)
            dst.writestr(info.filename, data)
    with pytest.raises(RangeLogError) as err:
        load_range_log(bad)
    text = str(err.value)
    assert str(bad) in text and "'ranges'" in text and "(1000000000000, 1000)" in text


def test_a_bad_crc_in_an_npz_member_names_the_file_and_the_key(tmp_path) -> None:
    good = save_range_log(tmp_path / "good.npz", make_block(3, 11), compress=False)
    data = bytearray(good.read_bytes())
    at = data.index(b"\x93NUMPY", data.index(b"meta.npy")) + 40  # inside the meta member's data
    data[at] ^= 0xFF
    bad = tmp_path / "crc.npz"
    bad.write_bytes(bytes(data))
    with pytest.raises(RangeLogError, match=r"crc.npz: key 'meta'"):
        load_range_log(bad)


def _las_header_patch(path: Path, offset: int, fmt: str, value: float) -> Path:
    data = bytearray(path.read_bytes())
    struct.pack_into(fmt, data, offset, value)
    out = path.with_name(f"bad-{offset}{path.suffix}")
    out.write_bytes(bytes(data))
    return out


@pytest.mark.parametrize(
    ("offset", "fmt", "value", "field"),
    [
        (100, "<I", 4_000_000_000, "number_of_vlrs"),  # the public LAS that spun 248 s
        (247, "<Q", 10**15, "point_count"),
        (131, "<d", 0.0, "x_scale"),  # laspy's ZeroDivisionError
        (96, "<I", 10**9, "offset_to_point_data"),
    ],
)
@pytest.mark.parametrize("suffix", [".las", ".laz"])
def test_a_lying_las_header_is_refused_naming_the_field_and_number(
    tmp_path, offset, fmt, value, field, suffix
) -> None:
    good = write_las(tmp_path / f"good{suffix}", _cloud())
    check_las_header(good)  # the writer's own header passes
    bad = _las_header_patch(good, offset, fmt, value)
    with pytest.raises(LasReadError) as err:
        read_cloud(bad)
    assert str(bad) in str(err.value) and field in str(err.value), err.value
    assert err.value.field == field


def test_a_corrupt_laz_is_one_error_naming_the_file(tmp_path) -> None:
    """lazrs raises LazrsError (or aborts the process) inside the decoder: the decode runs in a
    worker, so the reader answers with one error naming the file."""
    good = write_las(tmp_path / "good.laz", _cloud(2000))
    data = bytearray(good.read_bytes())
    start = struct.unpack_from("<I", data, 96)[0]
    for k in range(start + 8, len(data) - 8, 7):
        data[k] ^= 0x5A
    bad = tmp_path / "bad.laz"
    bad.write_bytes(bytes(data))
    with pytest.raises(WorkbenchError) as err:
        read_cloud(bad)
    assert str(bad) in str(err.value)
    got = read_cloud(good)  # and the intact one still reads, through the same worker
    np.testing.assert_allclose(got["x"], _cloud(2000)["x"], atol=1e-4)


@pytest.mark.parametrize(
    ("header", "found"),
    [
        (b"WIDTH 1000000000\nHEIGHT 1000000\nPOINTS 1000000000000000\nDATA ascii\n", "POINTS"),
        (b"WIDTH 3\nHEIGHT 1\nPOINTS 3\nDATA ascii\n1 2 3\n", "POINTS 3"),
        (b"WIDTH 2\nHEIGHT 1\nPOINTS 3\nDATA ascii\n", "WIDTH 2 x HEIGHT 1"),
        (b"WIDTH 1\nHEIGHT 1\nPOINTS inf\nDATA ascii\n", "POINTS must be a whole number"),
        (b"WIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n1 2 \xff\n", "not ASCII"),
        (b"WIDTH 1\nHEIGHT 1\nPOINTS 1\nDATA ascii\n1 2 x\n", "not a number"),
    ],
)
def test_pcd_counts_and_values_are_checked(tmp_path, header, found) -> None:
    path = tmp_path / "bad.pcd"
    path.write_bytes(b"VERSION 0.7\nFIELDS x y z\nSIZE 4 4 4\nTYPE F F F\nCOUNT 1 1 1\n" + header)
    with pytest.raises(WorkbenchError) as err:
        read_cloud(path)
    assert str(path) in str(err.value) and found in str(err.value), err.value


def test_a_ply_with_a_huge_big_endian_vertex_count_is_refused_before_open3d(tmp_path) -> None:
    path = tmp_path / "big.ply"
    path.write_bytes(
        b"ply\nformat binary_big_endian 1.0\nelement vertex 4000000000\nproperty float x\n"
        b"property float y\nproperty float z\nend_header\n" + b"\0" * 24
    )
    with pytest.raises(WorkbenchError, match=r"big.ply: truncated: element vertex 4000000000"):
        read_cloud(path)


def test_a_bag_without_joint_states_reads_its_scans_only(tmp_path) -> None:
    """rosbags reads every connection when given none: the LaserScans were fed to the JointState
    decoder (AttributeError: no attribute 'name')."""
    from drivers.recording.reader import read_recording
    from experiments.fuzz import _seed_bags

    seeds = _seed_bags(tmp_path)
    for path in seeds["bag"]:
        assert sum(b.n_scans for b in read_recording(path)) == 4


def test_scene_noise_and_extent_are_bounded_with_the_limit_named(tmp_path) -> None:
    from drivers.sim.scene import load_scene
    from drivers.sim.spec import EXTENT_LIMIT_M, GRID_CELL_LIMIT
    from workbench.schema import ConfigError

    path = tmp_path / "scene.toml"
    path.write_text(
        'name = "x"\n[ground]\nkind = "heightfield"\nnoise_amplitude_m = 0.1\nnoise_scale_m = 0.004\n'
    )
    with pytest.raises(ConfigError) as err:
        load_scene(path)  # asked for 11.9 GiB before
    assert f"{path}: ground.noise_scale_m" in str(err.value)
    assert f"{GRID_CELL_LIMIT:.3g}" in str(err.value)
    path.write_text('name = "x"\n[ground]\nextent = [0, 1e12, 0, 1]\n')
    with pytest.raises(ConfigError, match=rf"ground.extent: .*±{EXTENT_LIMIT_M:g} m"):
        load_scene(path)


@pytest.mark.parametrize(
    ("text", "found"),
    [
        ("[1, 2]", "expected a JSON object, got list"),
        ("[" * 100_000 + "]" * 100_000, "nested deeper"),
        ('{"results": ' + "[" * 500 + "]" * 500 + "}", "nested deeper"),
        ('{"outputs": {"map.npz": "x"}}', "outputs.map.npz"),
        ('{"history": [1]}', "history[0]"),
        ('{"command": ["map"]}', "key 'command' must be a string"),
    ],
)
def test_a_lying_manifest_is_one_error_naming_it(tmp_path, capsys, text, found) -> None:
    run = tmp_path / "run"
    run.mkdir()
    (run / "manifest.json").write_text(text)
    capsys.readouterr()
    assert main(["report", str(run), "--out", str(tmp_path / "r.html")]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.count("workbench: error:") == 1, err
    assert str(run / "manifest.json") in err and found in err, err


def test_the_manifests_the_workbench_writes_follow_the_schema(tmp_path) -> None:
    from workbench.io.manifest import Manifest, load_manifest

    (tmp_path / "a.txt").write_text("x")
    m = Manifest(tmp_path, "map", inputs={"input": "x"})
    m.add_output(tmp_path / "a.txt", "text")
    m.results["deep"] = {"a": {"b": [1, 2, {"c": None}]}}
    m.write()
    doc = load_manifest(tmp_path)
    assert doc["outputs"]["a.txt"]["kind"] == "text"
    assert json.loads((tmp_path / "manifest.json").read_text()) == doc
