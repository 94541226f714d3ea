"""Every bad input is one clear error naming the file and the field or byte offset (issue 17,
item 5): each case of the issue's table, through the command a user would run. (Scene formulas
and scene meshes: tests/drivers/sim/test_formula.py.)"""

from __future__ import annotations

import gzip
import json
import zlib
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import make_block
from tests.workbench.conftest import synthetic_map
from workbench.app.cli import main
from workbench.io.mapfile import MapFileError, load_map, save_map
from workbench.rangelog import save_range_log


def _error(argv: list[str], capsys: pytest.CaptureFixture[str]) -> str:
    """The command fails with exit status 2 and one `workbench: error:` line (no traceback)."""
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err
    lines = [line for line in err.splitlines() if line.startswith("workbench: error:")]
    assert len(lines) == 1, err
    return lines[0]


@pytest.fixture
def good_log(tmp_path: Path) -> Path:
    return save_range_log(tmp_path / "good.npz", make_block(20, 181, seed=1, full=True))


@pytest.mark.parametrize("case", ["empty", "truncated"])
@pytest.mark.parametrize("command", ["convert", "map", "filter", "export"])
def test_a_zero_byte_or_truncated_npz(case, command, good_log, tmp_path, capsys) -> None:
    bad = tmp_path / f"{case}.npz"
    data = good_log.read_bytes()
    bad.write_bytes(b"" if case == "empty" else data[: len(data) // 2])
    out = tmp_path / "out"
    argv = {
        "convert": ["convert", str(bad), "--out", f"{out}.ply"],
        "map": ["map", "-i", str(bad), "-o", str(out)],
        "filter": ["filter", "-m", "none", "-i", str(bad), "-o", f"{out}.npz"],
        "export": ["export", str(bad), "--out", f"{out}.pcd"],
    }[command]
    line = _error(argv, capsys)
    assert str(bad) in line and (".npz" in line)
    assert not out.exists() and not Path(f"{out}.ply").exists()


PLY_HEADERS = {
    "negative count": (
        b"ply\nformat ascii 1.0\nelement vertex -5\nproperty float x\nend_header\n",
        "header line 3 (byte offset 21)",
    ),
    "count not a number": (
        b"ply\nformat ascii 1.0\nelement vertex inf\nproperty float x\nend_header\n",
        "header line 3 (byte offset 21)",
    ),
    "element without count": (
        b"ply\nformat ascii 1.0\nelement vertex\nproperty float x\nend_header\n",
        "header line 3",
    ),
    "property without name": (
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float\nend_header\n1\n",
        "header line 4 (byte offset 38)",
    ),
    "format without version": (
        b"ply\nformat ascii\nelement vertex 1\nproperty float x\nend_header\n1\n",
        "header line 2 (byte offset 4)",
    ),
    "unknown type": (
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty quux x\nend_header\n1\n",
        "unknown property type 'quux'",
    ),
    "no end_header": (b"ply\nformat ascii 1.0\nelement vertex 1\n", "no end_header"),
    "ascii body too short": (
        b"ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
        b"property float z\nend_header\n1 2 3\n",
        "truncated: 3 vertices x 3 properties need 9 values",
    ),
    "binary body too short": (
        b"ply\nformat binary_little_endian 1.0\nelement vertex 99999999999\nproperty float x\n"
        b"property float y\nproperty float z\nend_header\n\0\0\0\0",
        "truncated: 99999999999 vertices",
    ),
    "non-ASCII body": (
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty float y\n"
        b"property float z\nend_header\n1 \xff 3\n",
        "byte offset 102",
    ),
    "no x y z": (
        b"ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nend_header\n1\n",
        "missing y, z",
    ),
}


@pytest.mark.parametrize("case", list(PLY_HEADERS))
def test_malformed_ply_headers(case, tmp_path, capsys) -> None:
    data, where = PLY_HEADERS[case]
    bad = tmp_path / "bad.ply"
    bad.write_bytes(data)
    line = _error(["export", str(bad), "--out", str(tmp_path / "o.pcd")], capsys)
    assert str(bad) in line and where in line, line


CARMEN = {
    "negative count": ("FLASER -3 1 2 3 0 0 0 0 0 0 1.0 h 1.0", "got '-3'"),
    "zero count": ("FLASER 0 0 0 0 0 0 0 1.0 h 1.0", "got '0'"),
    "inf count": ("FLASER inf 1 2", "got 'inf'"),
    "nan count": ("FLASER nan 1 2", "got 'nan'"),
    "huge count": ("FLASER 1e12 1 2", "got '1e12'"),
    "fractional count": ("FLASER 2.5 1 2", "got '2.5'"),
    "robotlaser inf count": ("ROBOTLASER1 0 -1.57 3.14 0.0174 80 0.01 0 inf 1 2", "got 'inf'"),
    "robotlaser negative remissions": (
        "ROBOTLASER1 0 -1.57 3.14 0.0174 80 0.01 0 2 1 1 -4 0 0 0 0 0 0 0 0 0 0 0 1 h 1",
        "remission count must be an integer 0",
    ),
    "too few fields": ("FLASER 181 1 2 3", "needs 192 fields"),
    "a range that is not a number": ("FLASER 3 1 x 3 0 0 0 0 0 0 1.0 h 1.0", "'x'"),
}


@pytest.mark.parametrize("case", list(CARMEN))
def test_carmen_lines_with_bad_counts(case, tmp_path, capsys) -> None:
    line_text, what = CARMEN[case]
    log = tmp_path / "a.log"
    log.write_text("# a comment\n" + line_text + "\n")
    message = line_text.split()[0]
    argv = [
        "import",
        "-f",
        "carmen",
        str(log),
        "--message",
        message,
        "--out",
        str(tmp_path / "o.npz"),
    ]
    line = _error(argv, capsys)
    assert f"{log}:2: {message}" in line and what in line, line


def _gzip_one_line(path: Path, n_bytes: int) -> Path:
    """A gzip file whose text is `n_bytes` of 'a' without a newline (a few hundred kB)."""
    comp = zlib.compressobj(9, zlib.DEFLATED, 31)  # gzip container
    chunk = b"a" * (1 << 20)
    with path.open("wb") as fh:
        for _ in range(n_bytes // len(chunk)):
            fh.write(comp.compress(chunk))
        fh.write(comp.flush())
    return path


def test_a_carmen_gzip_bomb_on_one_line_fails_at_the_line_cap(tmp_path, capsys) -> None:
    from drivers.importers import CARMEN_MAX_LINE

    bomb = _gzip_one_line(tmp_path / "bomb.log.gz", 256 << 20)
    assert bomb.stat().st_size < 2 << 20
    line = _error(["import", "-f", "carmen", str(bomb), "--out", str(tmp_path / "o.npz")], capsys)
    assert str(bomb) in line and "line 1 (byte offset 0 of the decompressed text)" in line
    assert f"longer than {CARMEN_MAX_LINE} bytes" in line


def test_carmen_text_beyond_the_size_cap_is_refused(tmp_path) -> None:
    from drivers.importers.carmen import CarmenError, _open_text

    log = tmp_path / "many.log.gz"
    with gzip.open(log, "wt") as fh:
        fh.writelines("ODOM 0 0 0 0 0 0 1.0 h 1.0\n" for _ in range(1000))
    with _open_text(log) as lines:
        assert sum(1 for _ in lines) == 1000
    with pytest.raises(CarmenError, match=r"more than 10000 bytes of decompressed text"):
        with _open_text(log, max_bytes=10_000) as lines:
            for _ in lines:
                pass


MAP_KEYS = {
    "cell negative": ("cell", np.array(-1.0), "cell and quantum must be > 0"),
    "cell a string": ("cell", np.array("abc"), "key 'cell' must be one number"),
    "cell a vector": ("cell", np.zeros(3), "key 'cell' must be one number"),
    "quantum a string": ("quantum", np.array("x"), "key 'quantum' must be one number"),
    "origin of 3": ("origin", np.zeros(3), "key 'origin' must be 2 numbers"),
    "meta not JSON": ("meta", np.array("{not json"), "key 'meta' is not valid JSON"),
    "meta a list": ("meta", np.array("[1, 2]"), "key 'meta' must be a JSON object, got list"),
    "meta a number array": ("meta", np.zeros(2), "key 'meta' must be a JSON string"),
    "obstacles an object": ("obstacles", np.array("{}"), "'obstacles' must be a JSON array"),
    "a layer of strings": ("layer_height", np.array(["a", "b"]), "'layer_height' has dtype"),
}


@pytest.mark.parametrize("case", list(MAP_KEYS))
def test_map_npz_with_wrong_cell_or_meta(case, tmp_path, capsys) -> None:
    key, value, what = MAP_KEYS[case]
    good = save_map(tmp_path / "good.npz", synthetic_map())
    with np.load(good) as npz:
        arrays = dict(npz)
    arrays[key] = value
    bad = tmp_path / "bad.npz"
    np.savez(bad, **arrays)
    with pytest.raises(MapFileError) as err:
        load_map(bad)
    assert str(err.value).startswith(f"{bad}: ") and what in str(err.value)
    assert str(err.value).count(str(bad)) == 1
    for argv in (
        ["export", str(bad), "--out", str(tmp_path / "o.asc")],
        ["render", str(bad), "--out", str(tmp_path / "o.png"), "--size", "64x48"],
    ):
        line = _error(argv, capsys)
        assert str(bad) in line and what in line


@pytest.mark.parametrize(
    "doc, what",
    [
        ("[1, 2]", "expected a JSON object, got list"),
        ('"text"', "expected a JSON object, got str"),
        ('{"outputs": [1]}', "key 'outputs' must be an object"),
        ("{not json", "not valid JSON"),
    ],
)
def test_a_manifest_that_is_a_list(doc, what, tmp_path, capsys) -> None:
    from workbench.io.manifest import load_manifest

    run = tmp_path / "run"
    run.mkdir()
    (run / "manifest.json").write_text(doc)
    save_range_log(run / "scans.npz", make_block(5, 181))
    for argv in (
        ["export", str(run), "--out", str(run / "x.ply")],
        ["report", str(run)],
        ["render", str(run), "--out", str(tmp_path / "r.png"), "--size", "64x48"],
    ):
        line = _error(argv, capsys)
        assert f"{run / 'manifest.json'}: " in line and what in line, line
    if doc.startswith("[") or doc.startswith('"'):
        with pytest.raises(ValueError, match=what):
            load_manifest(run)


def test_a_later_command_replaces_a_manifest_that_is_not_an_object(tmp_path) -> None:
    from workbench.io.manifest import Manifest

    (tmp_path / "manifest.json").write_text("[1, 2]")
    Manifest(tmp_path, "render").write()
    assert json.loads((tmp_path / "manifest.json").read_text())["command"] == "render"


@pytest.mark.parametrize("option", ["--config", "--robot", "--filters"])
def test_non_utf8_toml(option, good_log, tmp_path, capsys) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_bytes(b'[[filters]]\nmethod = "\xff\xfe"\n')
    argv = ["map", "-i", str(good_log), "-o", str(tmp_path / "run"), option, str(bad)]
    line = _error(argv, capsys)
    assert f"{bad}: not UTF-8 text: byte 0xff at byte offset 22" in line
    line = _error(
        ["filter", "-c", str(bad), "-i", str(good_log), "-o", str(tmp_path / "o.npz")], capsys
    )
    assert f"{bad}: not UTF-8 text" in line
