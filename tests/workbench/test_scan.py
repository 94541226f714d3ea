"""ScanBlock validation and the range log round trip."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from tests.conftest import make_block
from workbench.rangelog import RangeLogError, load_range_log, save_range_log
from workbench.scan import ScanBlock, ScanBlockError

OPTIONAL = ("beam_time", "pose", "codes", "labels", "keep")


def _assert_same(a: ScanBlock, b: ScanBlock) -> None:
    for name in ("t", "ranges", "angles", "pan", "tilt", *OPTIONAL):
        x, y = getattr(a, name), getattr(b, name)
        if x is None:
            assert y is None, name
        else:
            assert y.dtype == x.dtype, name
            np.testing.assert_array_equal(x, y, err_msg=name)
    assert a.meta == b.meta


@pytest.mark.parametrize("full", [False, True])
def test_range_log_round_trip(tmp_path: Path, full: bool) -> None:
    block = make_block(7, 361, seed=5, full=full)
    path = save_range_log(tmp_path / "log.npz", block)
    _assert_same(block, load_range_log(path))


@pytest.mark.parametrize("name", OPTIONAL)
def test_range_log_round_trip_each_optional_field_alone(tmp_path: Path, name: str) -> None:
    full = make_block(3, 11, seed=2, full=True)
    block = make_block(3, 11, seed=2).replace(**{name: getattr(full, name)})
    _assert_same(block, load_range_log(save_range_log(tmp_path / "one.npz", block)))


def _write(path: Path, **arrays: np.ndarray) -> Path:
    np.savez(path, **arrays)
    return path


def _base_arrays() -> dict[str, np.ndarray]:
    b = make_block(3, 5)
    return {k: getattr(b, k) for k in ("t", "ranges", "angles", "pan", "tilt")}


def test_missing_key_names_file_and_key(tmp_path: Path) -> None:
    arrays = _base_arrays()
    del arrays["tilt"]
    path = _write(tmp_path / "bad.npz", **arrays)
    with pytest.raises(RangeLogError, match=r"bad\.npz: missing key 'tilt'"):
        load_range_log(path)


def test_wrong_shape_names_file_and_key(tmp_path: Path) -> None:
    arrays = _base_arrays()
    arrays["pan"] = np.zeros(4)
    path = _write(tmp_path / "shape.npz", **arrays)
    with pytest.raises(
        RangeLogError, match=r"shape\.npz: key 'pan': expected shape \(3,\), got \(4,\)"
    ):
        load_range_log(path)


def test_wrong_dtype_names_file_and_key(tmp_path: Path) -> None:
    arrays = _base_arrays()
    arrays["labels"] = np.full((3, 5), 1.5)
    path = _write(tmp_path / "dtype.npz", **arrays)
    with pytest.raises(
        RangeLogError, match=r"dtype\.npz: key 'labels': expected dtype uint8, got float64"
    ):
        load_range_log(path)


def test_string_array_names_file_and_key(tmp_path: Path) -> None:
    arrays = _base_arrays()
    arrays["t"] = np.array(["a", "b", "c"])
    path = _write(tmp_path / "str.npz", **arrays)
    with pytest.raises(RangeLogError, match=r"str\.npz: key 't' has dtype <U1"):
        load_range_log(path)


def test_unknown_key_is_refused(tmp_path: Path) -> None:
    path = _write(tmp_path / "extra.npz", **_base_arrays(), intensity=np.zeros((3, 5)))
    with pytest.raises(RangeLogError, match=r"extra\.npz: unknown key 'intensity'"):
        load_range_log(path)


def test_not_an_npz(tmp_path: Path) -> None:
    path = tmp_path / "junk.npz"
    path.write_bytes(b"hello")
    with pytest.raises(RangeLogError, match=r"junk\.npz: not a range log"):
        load_range_log(path)


def test_bad_meta_json(tmp_path: Path) -> None:
    path = _write(tmp_path / "meta.npz", **_base_arrays(), meta=np.array("{nope"))
    with pytest.raises(RangeLogError, match=r"meta\.npz: key 'meta' is not valid JSON"):
        load_range_log(path)


def test_save_is_atomic_and_keeps_the_old_file_on_failure(tmp_path: Path) -> None:
    path = save_range_log(tmp_path / "keep.npz", make_block(2, 5))
    before = path.read_bytes()
    with pytest.raises(RangeLogError, match="not JSON-serialisable"):
        save_range_log(path, make_block(2, 5).replace(meta={"bad": object()}))
    assert path.read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["keep.npz"]


def test_non_increasing_time_is_refused() -> None:
    with pytest.raises(
        ScanBlockError, match=r"t: must be strictly increasing, t\[1\]=1\.0 then t\[2\]=1\.0"
    ):
        ScanBlock(
            t=[0.0, 1.0, 1.0],
            ranges=np.ones((3, 2)),
            angles=[0, 1],
            pan=np.zeros(3),
            tilt=np.zeros(3),
        )


def test_non_finite_time_is_refused() -> None:
    with pytest.raises(ScanBlockError, match=r"t: must be finite, found nan"):
        ScanBlock(
            t=[0.0, np.nan],
            ranges=np.ones((2, 2)),
            angles=[0, 1],
            pan=np.zeros(2),
            tilt=np.zeros(2),
        )


def test_negative_range_is_refused() -> None:
    with pytest.raises(ScanBlockError, match=r"ranges: must be >= 0 or NaN"):
        ScanBlock(t=[0.0], ranges=[[-1.0, 1.0]], angles=[0, 1], pan=[0.0], tilt=[0.0])


def test_ranges_must_be_2d() -> None:
    with pytest.raises(ScanBlockError, match=r"ranges: expected a 2-D"):
        ScanBlock(t=[0.0], ranges=[1.0, 2.0], angles=[0, 1], pan=[0.0], tilt=[0.0])


def test_slicing_and_concat_are_inverse() -> None:
    block = make_block(6, 9, seed=4, full=True)
    parts = [block.scans(slice(0, 2)), block.scans(slice(2, 3)), block.scans(slice(3, None))]
    _assert_same(block, ScanBlock.concat(parts))
    assert [len(s) for s in block] == [1] * 6


def test_concat_refuses_mixed_optional_fields() -> None:
    a, b = make_block(2, 5), make_block(2, 5, full=True)
    b = b.replace(t=b.t + 10)
    with pytest.raises(ScanBlockError, match="present in some blocks"):
        ScanBlock.concat([a, b])
