"""Every filter's streaming form equals its batch form on the same data, however it is split."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from tests.workbench.filters.helpers import ground_block
from workbench.filters import get, names
from workbench.geometry import Mount
from workbench.scan import ScanBlock, ScanBlockError

VARIANTS = {
    "daf": [{}, {"sigma": 0.02, "v_target": 1.0, "v_robot": "pose", "neighbourhood": 8}],
    "cas": [{}, {"window": 7, "margin": 3, "c_min": 1}],
    "median": [{}, {"k": 1.0, "sigma": 0.02}],
    "temporal-median": [{}, {"number_of_observations": 4}, {"number_of_observations": 1}],
    "shadow": [{}, {"window": 2, "neighbors": 3, "remove_shadow_start_point": True}],
    "speckle": [{"max_range": 80.0}, {"filter_type": "radius_outlier", "filter_window": 2}],
    "sor": [{}, {"window": 5, "margin": 2, "nb_neighbors": 8}],
    "ror": [{"radius": 0.1, "nb_points": 3}, {"window": 6, "margin": 0, "radius": 0.1}],
    "none": [{}],
}


def _splits(block: ScanBlock, gen: np.random.Generator) -> list[ScanBlock]:
    n = block.n_scans
    cuts = np.sort(gen.choice(np.arange(1, n), size=int(gen.integers(1, min(8, n))), replace=False))
    return [block.scans(slice(a, b)) for a, b in itertools.pairwise([0, *cuts.tolist(), n])]


def _stream(stream, blocks):
    outs = [stream.push(b) for b in blocks] + [stream.flush()]
    return ScanBlock.concat([o for o in outs if o is not None])


def test_every_registered_filter_has_variants() -> None:
    assert sorted(VARIANTS) == sorted(names())


@pytest.mark.parametrize(
    ("name", "params"), [(n, p) for n, ps in VARIANTS.items() for p in ps], ids=str
)
def test_streaming_equals_batch(name: str, params: dict, mount: Mount) -> None:
    spec = get(name)
    gen = np.random.default_rng(len(name) + len(params))
    block = ground_block(24, 41, seed=len(name), spikes=0.05)
    block.ranges[gen.random(block.ranges.shape) < 0.05] = np.nan
    want = spec.batch(block, params, mount=mount)
    assert want.any() or name == "cas"
    for split in range(3):
        blocks = [block] if split == 0 else _splits(block, gen)
        got = _stream(spec.stream(params, mount=mount), blocks)
        np.testing.assert_array_equal(got.keep, want, err_msg=f"split {split}")
        np.testing.assert_array_equal(got.t, block.t)
    # single-scan pushes, the way a live source delivers them
    got = _stream(spec.stream(params, mount=mount), list(block))
    np.testing.assert_array_equal(got.keep, want)


def test_streams_check_their_input(mount: Mount) -> None:
    block = ground_block(4, 11)
    stream = get("median").stream()
    stream.push(block.scans(slice(2, 4)))
    with pytest.raises(
        ScanBlockError, match=r"push: scan time must increase, got t=0.0 after 0.12"
    ):
        stream.push(block.scans(slice(0, 2)))
    other = ground_block(4, 13)
    with pytest.raises(ScanBlockError, match=r"different beam layout \(13 beams\)"):
        s = get("daf").stream()
        s.push(block.scans(0))
        s.push(other.scans(1))
    with pytest.raises(TypeError, match="push: expected a ScanBlock, got ndarray"):
        get("none").stream().push(block.ranges)
