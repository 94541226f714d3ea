"""The live map path's bookkeeping kernels (`workbench.maps._kernels.live`) against their numpy
references in `TickMapper`: the ring buffers' rows bit for bit, the drop counts the same."""

from __future__ import annotations

import numpy as np
import pytest

from workbench.geometry import Mount
from workbench.maps import GridConfig, MapConfig, TerrainConfig, _kernels
from workbench.maps.compiled import LIVE_SCANS, TickMapper
from workbench.maps.heightmap import HeightMap
from workbench.maps.memory import ObstacleMemory
from workbench.scan import ScanBlock


def _mapper(range_max: float, period: float) -> TickMapper:
    cfg = MapConfig(
        grid=GridConfig(range_max=range_max), terrain=TerrainConfig(update_period=period)
    )
    return TickMapper(HeightMap(store_surface=False), ObstacleMemory(), cfg, Mount())


def _scans(gen: np.random.Generator, n: int, t0: float, *, pose: bool, keep: bool) -> ScanBlock:
    ranges = gen.uniform(0.0, 100.0, (n, 9))
    ranges[gen.random((n, 9)) < 0.2] = np.nan
    ranges[0, 0] = 80.0  # exactly at range_max: mapped
    p = None
    if pose:
        p = gen.normal(0.0, 1.0, (n, 6))
        p[:, 4:] *= gen.random((n, 1)) < 0.5  # level scans and tilted ones
        p[:, 4:] *= 0.1
    return ScanBlock(
        t=t0 + np.cumsum(gen.uniform(0.005, 0.05, n)),
        ranges=ranges,
        angles=np.linspace(-1.0, 1.0, 9),
        pan=gen.normal(0.0, 0.1, n),
        tilt=gen.normal(-0.7, 0.1, n),
        pose=p,
        keep=gen.random((n, 9)) < 0.7 if keep else None,
    )


@pytest.mark.parametrize("range_max", [80.0, 0.0])
@pytest.mark.parametrize("period", [0.04, 0.0])
def test_the_kernels_write_what_the_references_write(range_max: float, period: float) -> None:
    gen = np.random.default_rng(int(range_max) + int(period * 100))
    fast, ref = _mapper(range_max, period), _mapper(range_max, period)
    t0 = 0.0
    for step in range(40):
        n = int(gen.integers(1, LIVE_SCANS + 1))
        block = _scans(gen, n, t0, pose=step % 3 != 0, keep=step % 2 == 0)
        t0 = float(block.t[-1])
        fast.record(block)
        if ref.angles is None:
            ref.start(block)
        ref._room(n)
        ref._record_reference(block)
        fast.store(block)
        ref._store_reference(block)
        assert (fast.n_in, fast.n_filtered, fast.k0) == (ref.n_in, ref.n_filtered, ref.k0)
        rows = slice(0, fast.n_in - fast.k0)
        np.testing.assert_array_equal(fast.kin[rows].view(np.uint64), ref.kin[rows].view(np.uint64))
        np.testing.assert_array_equal(fast.ranges[rows], ref.ranges[rows])
        assert fast.dropped_range == ref.dropped_range
        fast.n_mapped = ref.n_mapped = fast.n_in  # let the rings wrap
    assert fast.dropped_range > 0 or range_max == 0.0


def test_a_non_physical_inclinometer_pair_is_refused() -> None:
    block = _scans(np.random.default_rng(1), 1, 0.0, pose=True, keep=False)
    bad = block.replace(pose=block.pose + np.array([0, 0, 0, 0, 1.4, 1.4]))
    with pytest.raises(ValueError, match="not a physical inclinometer pair"):
        _mapper(80.0, 0.04).record(bad)


def test_compile_all_reports_its_time() -> None:
    assert _kernels.compile_all() >= 0.0
