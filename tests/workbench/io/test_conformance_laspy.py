"""laspy + lazrs, the readers of LAS users, on every LAS/LAZ the workbench writes: single
returns (return 1 of 1), LAZ wherever LAS works, extra bytes whose descriptions carry units and
the tilt sign, one time base (adjusted standard GPS time) for `export RUN --out x.las` and the
bundle, LAS standard fields carried through an export, 8-bit colours in 16-bit fields read
right, and a run made from a LAS exported as LAS."""

from __future__ import annotations

from pathlib import Path

import laspy
import numpy as np
import pytest

from workbench.app.cli import main
from workbench.io.las import read_las, write_las

DRIVE = ["drive", "--seconds", "0.5", "--speed", "0.3", "--via", "inprocess", "--seed", "5"]


@pytest.fixture(scope="module")
def drive_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    run = tmp_path_factory.mktemp("las") / "drive"
    assert main([*DRIVE, "--out", str(run)]) == 0
    return run


@pytest.mark.parametrize("suffix", [".las", ".laz"])
def test_laspy_reads_single_returns_and_described_extra_bytes(
    drive_run: Path, tmp_path: Path, suffix: str
) -> None:
    out = tmp_path / f"cloud{suffix}"
    assert main(["export", str(drive_run), "--out", str(out)]) == 0
    las = laspy.read(out)
    assert las.header.are_points_compressed == (suffix == ".laz")
    assert las.header.point_count > 1000
    assert set(np.unique(las.return_number)) == {1} == set(np.unique(las.number_of_returns))
    described = {e.name: e.description for e in las.point_format.extra_dimensions}
    assert described["range"] == "range (m)" and "(rad)" in described["angle"]
    assert "REP103" in described["tilt"] and "(rad)" in described["pan"]
    assert all(len(d) <= 32 for d in described.values())


def test_one_time_base_for_the_file_and_the_bundle(drive_run: Path, tmp_path: Path) -> None:
    single = tmp_path / "cloud.las"
    assert main(["export", str(drive_run), "--out", str(single)]) == 0
    assert main(["export", str(drive_run), "--format", "all", "--out", str(tmp_path / "b")]) == 0
    a, b = laspy.read(single), laspy.read(tmp_path / "b" / "cloud.las")
    for las in (a, b):
        assert las.header.global_encoding.gps_time_type == laspy.header.GpsTimeType.STANDARD
        assert 3e8 < float(las.gps_time.min()) < 2e9  # adjusted standard GPS time of 2019-2063
    np.testing.assert_array_equal(a.gps_time, b.gps_time)


def _las_with_attributes(path: Path, *, eight_bit: bool) -> dict[str, np.ndarray]:
    gen = np.random.default_rng(3)
    n = 500
    header = laspy.LasHeader(point_format=7, version="1.4")
    header.scales = np.full(3, 1e-3)
    las = laspy.LasData(header)
    las.x, las.y, las.z = gen.uniform(0, 5, n), gen.uniform(0, 5, n), gen.uniform(0, 1, n)
    want = {
        "intensity": gen.integers(0, 4000, n).astype(np.uint16),
        "classification": gen.choice([2, 5, 6], n).astype(np.uint8),
        "red": gen.integers(0, 256, n).astype(np.uint16),
        "green": gen.integers(0, 256, n).astype(np.uint16),
        "blue": gen.integers(0, 256, n).astype(np.uint16),
    }
    scale = 1 if eight_bit else 257
    for name, values in want.items():
        las[name] = values * scale if name in ("red", "green", "blue") else values
    las.return_number = np.ones(n, np.uint8)
    las.number_of_returns = np.ones(n, np.uint8)
    las.write(str(path))
    return want


@pytest.mark.parametrize("eight_bit", [True, False], ids=["8-bit-in-16", "16-bit"])
def test_laspy_attributes_survive_read_and_export(tmp_path: Path, eight_bit: bool) -> None:
    src = tmp_path / "src.las"
    want = _las_with_attributes(src, eight_bit=eight_bit)
    cloud = read_las(src)
    for c in ("red", "green", "blue"):
        np.testing.assert_array_equal(cloud[c], want[c])  # not black, not wrapped
    out = tmp_path / "out.laz"
    assert main(["export", str(src), "--out", str(out)]) == 0
    back = laspy.read(out)
    np.testing.assert_array_equal(back.intensity, want["intensity"])
    np.testing.assert_array_equal(back.classification, want["classification"])
    for c in ("red", "green", "blue"):
        np.testing.assert_array_equal(np.asarray(back[c]) >> 8, want[c])


def test_a_run_made_from_a_las_exports_as_las(tmp_path: Path) -> None:
    src = tmp_path / "src.las"
    want = _las_with_attributes(src, eight_bit=True)
    run = tmp_path / "run"
    assert main(["map", "--input", str(src), "--cell", "0.1", "--out", str(run)]) == 0
    out = tmp_path / "run.las"
    assert main(["export", str(run), "--out", str(out)]) == 0
    back = laspy.read(out)
    assert back.header.point_count == 500
    assert sorted(back.classification.tolist()) == sorted(want["classification"].tolist())


def test_write_las_rgb_as_8_bit_is_scaled(tmp_path: Path) -> None:
    cloud = {
        "x": np.arange(3.0),
        "y": np.zeros(3),
        "z": np.zeros(3),
        "red": np.array([0, 128, 255], np.uint8),
        "green": np.zeros(3, np.uint8),
        "blue": np.zeros(3, np.uint8),
    }
    las = laspy.read(write_las(tmp_path / "c.las", cloud))
    np.testing.assert_array_equal(las.red, [0, 128 * 257, 65535])
