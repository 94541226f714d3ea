"""Files from other projects' test suites (issue 24 item 7, issue 26): laspy, PDAL,
libE57Format's test data and PCL, kept under tests/data/thirdparty/ (SOURCES.md names each
file's repository, commit and path). Every one goes through `workbench map --input FILE` as a
user would run it: it maps, and then every finite point of the file — counted by the file's own
library (laspy, pye57, pypcd4, Open3D; the text files by their lines) — is counted in the map, in
every region; or it is one `workbench: error:` line naming the file and the field, for the files
listed in `REFUSED` with the reason. Never a traceback, never a hang."""

from __future__ import annotations

import re
import signal
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pytest

from workbench.app.cli import main
from workbench.io.cloud_readers import CLOUD_SUFFIXES, read_cloud
from workbench.io.mapfile import load_map

DATA = Path(__file__).resolve().parents[1] / "data" / "thirdparty"
FILES = sorted(
    str(p.relative_to(DATA))
    for p in DATA.rglob("*")
    if p.suffix.lower() in CLOUD_SUFFIXES and not p.name.startswith("LICENSE")
)
#: a file that takes longer than this is a hang (the first file compiles the map kernels)
HANG_S = 300

#: files refused on purpose: (a fragment the one error line must hold, why)
REFUSED = {
    "laspy/simple1_4.las": (
        "field 'y'",
        "its CRS is geographic but y reaches 100 (x 226): the coordinates are not degrees",
    ),
    "pdal/las_1.2-with-color-clipped.las": ("point_count", "the point data is cut short"),
    "pdal/las_permutations_1.2-no-points.las": (
        "point_count",
        "a header saying 1065 points and no point data",
    ),
    "pdal/las_garbage_nVariableLength.las": ("number_of_vlrs", "a garbage VLR count"),
    "pdal/las_no-points.las": ("no points", "a header with 0 points"),
    "pdal/laz_simple-laszip-compressor-version-1.2r0.laz": (
        "chunk table",
        "LASzip 1.2's variable chunks without a chunk table, which lazrs cannot decode",
    ),
    "pdal/pcd_missingheader.pcd": ("DATA", "numbers without a PCD header"),
    "pdal/ply_no_vertex.ply": ("vertex", "a header without a vertex element"),
    "pdal/ply_sized_dims.ply": ("'z'", "points with x and y only"),
    "pdal/ply_unsized_dims.ply": ("'z'", "points with x and y only"),
    "pdal/text_badheader.txt": ("'x' twice", "a header X,Y,X"),
    "pdal/text_text.txt": ("header field", "a sentence, not a cloud"),
    "pdal/text_utm17_3.txt": ("line 6 has 3 values, line 5 has 4", "rows of 3 and 4 values"),
    "libE57Format-test-data/bad-crc.e57": ("checksum", "a page checksum broken on purpose"),
    "libE57Format-test-data/empty.e57": ("no scans", "an E57 without scans"),
    "libE57Format-test-data/PinholeImageWithDistortionParameters.e57": (
        "no scans",
        "an image, no scan",
    ),
    "libE57Format-test-data/ZeroPoints.e57": ("no points", "a scan of 0 points"),
    "libE57Format-test-data/ZeroPointsInvalid.e57": (
        "zero records",
        "a scan of 0 points whose data section is invalid",
    ),
    "libE57Format-test-data/InvalidCVHeader.e57": (
        "no points",
        "a scan of 0 points with an invalid compressed-vector header",
    ),
    "pcl/stereo_left.pcd": ("no field 'x'", "an image (rgba only), no points"),
}


class Hang(Exception):
    """The file took longer than HANG_S."""


@contextmanager
def time_limit(seconds: int) -> Iterator[None]:
    def _alarm(signum: int, frame: object) -> None:
        raise Hang

    old = signal.signal(signal.SIGALRM, _alarm)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)


def finite_points(path: Path) -> int:
    """The file's points with finite x, y and z, as its own library reads them."""
    suffix = path.suffix.lower()
    if suffix in (".las", ".laz"):
        import laspy

        las = laspy.read(str(path))
        xyz = np.column_stack([las.x, las.y, las.z])
    elif suffix == ".e57":
        import pye57

        e57 = pye57.E57(str(path))
        try:
            scans = [e57.read_scan(k, ignore_missing_fields=True) for k in range(e57.scan_count)]
        finally:
            e57.close()
        xyz = np.concatenate(
            [np.column_stack([s["cartesianX"], s["cartesianY"], s["cartesianZ"]]) for s in scans]
        )
    elif suffix == ".pcd":
        xyz = _pcd_points(path)
    elif suffix == ".ply":
        import open3d as o3d

        xyz = o3d.t.io.read_point_cloud(str(path)).point["positions"].numpy()
    else:  # text: every line of numbers is a point
        rows = [
            re.split(r"[\s,;]+", line.strip())
            for line in path.read_text().splitlines()
            if re.fullmatch(r"\s*[-+0-9.eE]+([\s,;]+[-+0-9.eE]+)+\s*", line)
        ]
        xyz = np.array([[float(v) for v in row[:3]] for row in rows])
    return int(np.isfinite(np.asarray(xyz, np.float64)).all(axis=1).sum())


def _pcd_points(path: Path) -> np.ndarray:
    """pypcd4's x y z (any case); its ascii reader splits on spaces only, so a PCD with commas
    or tabs is read here from its DATA lines."""
    import pypcd4

    try:
        cloud = pypcd4.PointCloud.from_path(path)
    except ValueError:
        text = path.read_text()
        body = text[text.index("DATA ascii") :].splitlines()[1:]
        return np.array([[float(v) for v in re.split(r"[\s,]+", ln.strip())[:3]] for ln in body])
    names = [f.lower() for f in cloud.fields]
    table = cloud.numpy()
    return table[:, [names.index(a) for a in "xyz"]]


def test_the_corpus_is_there_and_covers_the_formats() -> None:
    """Every format the issue names has files, every refused file exists, and each file comes
    with its source."""
    suffixes = {Path(f).suffix.lower() for f in FILES}
    assert {".las", ".laz", ".e57", ".pcd", ".ply", ".txt"} <= suffixes
    assert set(REFUSED) <= set(FILES)
    assert list(DATA.rglob("*.bag")), "the ROS bag of a real scanner"
    sources = (DATA / "SOURCES.md").read_text()
    for name in FILES:
        assert f"`{name}`" in sources, name
    for project in {Path(f).parts[0] for f in FILES}:
        assert any((DATA / project).glob("LICENSE*")), project
    versions = set()
    import laspy

    for name in FILES:
        if Path(name).suffix.lower() in (".las", ".laz") and name not in REFUSED:
            with laspy.open(str(DATA / name)) as reader:
                versions.add((str(reader.header.version), reader.header.point_format.id))
    assert {v for v, _ in versions} >= {"1.0", "1.1", "1.2", "1.3", "1.4"}
    assert {f for _, f in versions} >= {0, 1, 2, 3, 4, 6, 7, 8, 10}


@pytest.mark.slow
@pytest.mark.parametrize("name", FILES)
def test_a_public_test_file_maps_every_point_or_is_one_clear_error(
    name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = DATA / name
    out = tmp_path / "run"
    capsys.readouterr()
    try:
        with time_limit(HANG_S):
            code = main(["map", "--input", str(path), "--out", str(out)])
    except Hang:
        pytest.fail(f"{name}: no result after {HANG_S} s")
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    if name in REFUSED:
        fragment, why = REFUSED[name]
        assert code == 2, (why, err)
        lines = [ln for ln in err.splitlines() if ln.startswith("workbench: error:")]
        assert len(lines) == 1 and str(path) in lines[0], err
        assert err.strip().splitlines()[-1] == lines[0], err  # one line: nothing after it
        assert fragment in lines[0], (why, lines[0])
        assert not out.exists()
        return
    assert code == 0, err
    layers = load_map(out / "map.npz")
    regions = layers.all_regions()
    hits = sum(int(r.layers["hits"].sum()) for r in regions)
    expected = finite_points(path)
    assert expected > 0
    assert hits == expected, (hits, expected, len(regions))
    assert layers.meta["points"] == expected


def _library_colours(path: Path) -> np.ndarray | None:
    """(n, 3) 8-bit colours as the file's own library reads them (16-bit values by their high
    byte), or None for a file without colours."""
    suffix = path.suffix.lower()
    if suffix in (".las", ".laz"):
        import laspy

        las = laspy.read(str(path))
        if "red" not in las.point_format.dimension_names:
            return None
        rgb = np.column_stack([las.red, las.green, las.blue]).astype(np.int64)
    elif suffix == ".pcd":
        import pypcd4

        head = path.read_bytes()[:4096].decode("ascii", "replace")
        fields = re.search(r"^FIELDS (.*)$", head, re.M)
        if fields is None or not {"rgb", "rgba", "red"} & set(fields.group(1).lower().split()):
            return None
        cloud = pypcd4.PointCloud.from_path(path)
        data = cloud.pc_data  # the file's own types (numpy() casts to float64)
        names = {f.lower(): f for f in cloud.fields}
        packed_name = names.get("rgb", names.get("rgba"))
        if packed_name is not None:
            col = np.ascontiguousarray(data[packed_name])
            packed = col.view(np.uint32).astype(np.int64)  # F4 or U4: the same 4 bytes
            return np.column_stack([(packed >> 16) & 255, (packed >> 8) & 255, packed & 255])
        if "red" not in names:
            return None
        rgb = np.column_stack([data[names[c]] for c in ("red", "green", "blue")]).astype(np.int64)
    else:
        return None
    return rgb >> 8 if rgb.size and rgb.max() > 255 else rgb


def _has_colours(path: Path) -> bool:
    """A LAS/LAZ point format or PCD FIELDS with colours (headers only)."""
    if path.suffix.lower() in (".las", ".laz"):
        import laspy

        with laspy.open(str(path)) as reader:
            return "red" in reader.header.point_format.dimension_names
    if path.suffix.lower() == ".pcd":
        head = path.read_bytes()[:4096].decode("ascii", "replace")
        fields = re.search(r"^FIELDS (.*)$", head, re.M)
        return fields is not None and bool(
            {"rgb", "rgba", "red"} & set(fields.group(1).lower().split())
        )
    return False


COLOURED = [name for name in FILES if name not in REFUSED and _has_colours(DATA / name)]


@pytest.mark.parametrize("name", COLOURED)
def test_colours_read_as_the_files_own_library_reads_them(name: str) -> None:
    """16-bit colours by their high byte, 8-bit values in 16-bit fields kept (never divided
    into black), PCL's packed rgb/rgba unpacked; PDAL's Red Green Blue PCD fields too."""
    path = DATA / name
    expected = _library_colours(path)
    assert expected is not None
    cloud = read_cloud(path)
    got = np.column_stack([cloud["red"], cloud["green"], cloud["blue"]]).astype(np.int64)
    if path.suffix.lower() == ".pcd":  # organised clouds: the reader keeps NaN points too
        assert got.shape == expected.shape
    np.testing.assert_array_equal(got, expected)


def test_16_bit_e57_colours_are_scaled_not_refused() -> None:
    """las2e57's cube stores 8-bit colours × 256 in 16-bit fields (limits 0…65535): pye57's
    own `read_scan_raw` reads them into uint8 and fails; we take the high byte, as libE57
    reads the values into a uint16 buffer."""
    import pye57
    from pye57 import libe57

    path = DATA / "libE57Format-test-data" / "ColourRepresentation.e57"
    e57 = pye57.E57(str(path))
    try:
        header = e57.get_header(0)
        n = header.point_count
        raw = {c: np.empty(n, np.uint16) for c in ("colorRed", "colorGreen", "colorBlue")}
        buffers = libe57.VectorSourceDestBuffer()
        for name, array in raw.items():
            buffers.append(libe57.SourceDestBuffer(e57.image_file, name, array, n, True, True))
        header.points.reader(buffers).read()
        with pytest.raises(Exception, match="colorRed"):
            e57.read_scan_raw(0, ignore_unsupported_fields=True)
    finally:
        e57.close()
    cloud = read_cloud(path)
    for ours, theirs in zip(("red", "green", "blue"), raw.values(), strict=True):
        np.testing.assert_array_equal(cloud[ours], theirs >> 8)
    assert {int(v) for v in np.unique(cloud["red"])} == {0, 255}


BAGS = sorted(str(p.relative_to(DATA)) for p in DATA.rglob("*.bag"))


def _laserscan_readings(path: Path) -> tuple[int, int]:
    """(LaserScan messages, finite ranges within [range_min, range_max]) as rosbags reads
    them."""
    from rosbags.highlevel import AnyReader

    scans = readings = 0
    with AnyReader([path]) as reader:
        connections = [c for c in reader.connections if c.msgtype == "sensor_msgs/msg/LaserScan"]
        for connection, _, raw in reader.messages(connections=connections):
            msg = reader.deserialize(raw, connection.msgtype)
            r = np.asarray(msg.ranges, np.float64)
            scans += 1
            readings += int((np.isfinite(r) & (r >= msg.range_min) & (r <= msg.range_max)).sum())
    return scans, readings


@pytest.mark.slow
@pytest.mark.parametrize("name", BAGS)
def test_a_real_bag_with_laserscan_and_no_jointstate_maps_every_reading(
    name: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """SICK's own LMS1xx bag (with /rosout, radar and PointCloud2 topics, no JointState):
    `map --input X.bag --filter none` maps every reading rosbags finds in range."""
    path = DATA / name
    assert f"`{name}`" in (DATA / "SOURCES.md").read_text()
    assert (path.parent / "LICENSE").is_file()
    scans, readings = _laserscan_readings(path)
    assert scans > 0 and readings > 0
    out = tmp_path / "run"
    with time_limit(HANG_S):
        code = main(["map", "--input", str(path), "--filter", "none", "--out", str(out)])
    err = capsys.readouterr().err
    assert code == 0 and "Traceback" not in err, err
    layers = load_map(out / "map.npz")
    assert layers.meta["scans"] == scans
    assert layers.meta["points"] == readings


@pytest.mark.parametrize(
    ("name", "factor"),
    [
        ("pdal/las_mvk-thin.las", 1200.0 / 3937.0),  # EPSG:26995 (metres) + ProjLinearUnits ftUS
        ("pdal/las_4_6_crop.las", 1200.0 / 3937.0),  # EPSG:2903, a CRS in ftUS itself
        ("laspy/autzen_trim.laz", 0.3048),  # a user-defined Lambert in international feet
        ("pdal/las_utm17.las", 1.0),  # EPSG:32617 + ProjLinearUnits metre
    ],
)
def test_las_units_from_the_crs_and_the_geotiff_units_key(name: str, factor: float) -> None:
    """Coordinates in metres whatever unit the file states: the CRS's own unit, or the GeoTIFF
    key ProjLinearUnits (3076) and VerticalUnits (4099) where they override the EPSG code, as
    libgeotiff reads them (PDAL's mvk-thin.las was mapped 3.28 times too large before)."""
    import laspy

    from workbench.app.cloudfiles import read_clouds

    path = DATA / name
    las = laspy.read(str(path))
    cloud = read_clouds([path])
    np.testing.assert_allclose(cloud.fields["x"], np.asarray(las.x) * factor, rtol=1e-12)
    np.testing.assert_allclose(cloud.fields["y"], np.asarray(las.y) * factor, rtol=1e-12)
    np.testing.assert_allclose(cloud.fields["z"], np.asarray(las.z) * factor, rtol=1e-12)
    assert any("converted to metres" in n for n in cloud.notes) == (factor != 1.0)


E57_FILES = [n for n in FILES if n.endswith(".e57") and n not in REFUSED]


@pytest.mark.parametrize("name", E57_FILES)
def test_e57_points_are_pye57s_in_the_common_frame(name: str) -> None:
    """Every scan's points (two scans in PDAL's A_B, A_moved_B, A_B_different_dims; none of
    these files has a pose other than the identity) in file order, as pye57's own `read_scan`
    gives them in the common frame; `station` numbers the scans."""
    import pye57

    path = DATA / name
    e57 = pye57.E57(str(path))
    try:
        scans = [e57.read_scan(k, ignore_missing_fields=True) for k in range(e57.scan_count)]
    finally:
        e57.close()
    expected = np.concatenate(
        [np.column_stack([s["cartesianX"], s["cartesianY"], s["cartesianZ"]]) for s in scans]
    )
    cloud = read_cloud(path)
    got = np.column_stack([cloud["x"], cloud["y"], cloud["z"]])
    np.testing.assert_allclose(got, expected, rtol=0, atol=1e-9)
    sizes = [s["cartesianX"].size for s in scans]
    np.testing.assert_array_equal(cloud["station"], np.repeat(np.arange(len(sizes)), sizes))


@pytest.mark.slow
def test_a_lazrs_panic_is_one_line_on_the_terminal(tmp_path: Path) -> None:
    """lazrs panics on LASzip 1.2's variable chunks without a chunk table; its Rust panic hook
    wrote the panic and (RUST_BACKTRACE=1) ~80 lines of backtrace to the terminal before our
    error line. The whole standard error of the command is that one line."""
    import os
    import subprocess
    import sys

    path = DATA / "pdal" / "laz_simple-laszip-compressor-version-1.2r0.laz"
    argv = [sys.executable, "-m", "workbench.app.cli", "map", "--input", str(path)]
    env = {**os.environ, "RUST_BACKTRACE": "1"}
    done = subprocess.run(
        [*argv, "--out", str(tmp_path / "run")],
        capture_output=True,
        text=True,
        env=env,
        timeout=HANG_S,
        check=False,
    )
    assert done.returncode == 2
    lines = done.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("workbench: error:"), done.stderr
    assert str(path) in lines[0] and "chunk table" in lines[0]


def test_pdal_pcd_with_las_dimensions_exports_them_as_las(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    """PDAL writes a LAS's dimensions into PCD as X Y Z Intensity ReturnNumber … GpsTime Red
    Green Blue (16-bit): `export` to LAS carries them into the LAS standard dimensions (it
    failed with "a cloud needs fields x, y, z", and a run made from it with "field 'gps_time'
    occurs more than once", a traceback)."""
    import laspy
    import pypcd4

    path = DATA / "pdal" / "pcd_autzen-utm.pcd"
    theirs = pypcd4.PointCloud.from_path(path).pc_data
    out = tmp_path / "cloud.las"
    assert main(["export", str(path), "--out", str(out)]) == 0, capsys.readouterr().err
    las = laspy.read(str(out))
    pairs = {
        "intensity": "Intensity",
        "classification": "Classification",
        "return_number": "ReturnNumber",
        "number_of_returns": "NumberOfReturns",
        "point_source_id": "PointSourceId",
        "gps_time": "GpsTime",
    }
    for ours, pdal in pairs.items():
        np.testing.assert_array_equal(np.asarray(las[ours]), theirs[pdal], err_msg=ours)
    assert int(theirs["Red"].max()) <= 255  # 8-bit values in 16-bit fields: written × 257
    np.testing.assert_array_equal(np.asarray(las.red), theirs["Red"].astype(np.uint16) * 257)
    assert "gps_time" not in las.point_format.extra_dimension_names
    run = tmp_path / "run"
    assert main(["map", "--input", str(path), "--out", str(run)]) == 0
    capsys.readouterr()
    assert main(["export", str(run), "--out", str(tmp_path / "run.las")]) == 0
    assert "Traceback" not in capsys.readouterr().err
    assert laspy.read(str(tmp_path / "run.las")).header.point_count == theirs.size


@pytest.mark.parametrize(
    ("name", "dimension"),
    [("laspy/extrabytes.las", "Colors"), ("laspy/unregistered_extra_bytes.las", "ExtraBytes")],
)
def test_array_extra_bytes_export_part_by_part(name: str, dimension: str, tmp_path: Path) -> None:
    """An extra-bytes dimension of several values (laspy's test files: 3 float64 `Colors`, 4
    undocumented bytes) is one field per part (`Colors_0` …), so the file exports (it was
    refused: "field 'Colors' has shape (1065, 3)")."""
    import laspy

    path = DATA / name
    theirs = np.asarray(laspy.read(str(path))[dimension])
    out = tmp_path / "cloud.las"
    assert main(["export", str(path), "--out", str(out)]) == 0
    back = laspy.read(str(out))
    for k in range(theirs.shape[1]):
        np.testing.assert_array_equal(np.asarray(back[f"{dimension}_{k}"]), theirs[:, k])
