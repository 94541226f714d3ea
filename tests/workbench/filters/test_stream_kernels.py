"""The streaming DAF's compiled push (`_daf_kernels.daf_push`) against its numpy reference
(`_daf_stream.ReferenceWindow`: `daf_reference` on each scan's window): every decision the
same, on scans with deliberate ties (cm and mm codes, in metres), NaN, runs of NaN, time gaps,
mixed units and codes that are not the readings, pushed 1, 7 or all scans at a time."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from workbench.filters import _daf_kernels
from workbench.filters.daf import DafParams, DynamicAdaptiveFilter, daf_reference, robot_speed
from workbench.filters.sigma import SigmaTable
from workbench.scan import ScanBlock

PER = {"cm": 100, "mm": 1000}

PARAMS = [
    {"sigma": 0.01},
    {"sigma": 0.01, "v_target": 0.25},  # δ = 2 cm: ties at 2 codes (cm) and 20 (mm)
    {"sigma": 0.0, "neighbourhood": 8},
    {"sigma": 0.01, "v_target": 0.25, "v_robot": 0.25, "neighbourhood": 8},
    {"sigma": 0.02, "v_target": 0.5, "v_robot": "pose"},
    {"sigma": 0.01, "v_robot": "pose", "neighbourhood": 8},
    {"sigma": SigmaTable(edges=(0.0, 2.52, 2.6, 40.0), sigma=(0.01, 0.0, 0.02))},
    {
        "sigma": SigmaTable(edges=(0.0, 2.55, 40.0), sigma=(0.02, 0.01)),
        "v_target": 0.25,
        "v_robot": "pose",
    },
]


def _scans(kind: str, n: int, beams: int, gen: np.random.Generator, t0: float) -> ScanBlock:
    """n scans whose neighbours differ by 0–3 cm steps (ties at every δ of PARAMS), 8 % NaN,
    a run of NaN beams, irregular times (some spacings equal, some gaps) and a wandering pose.

    kind : "cm" / "mm" — codes in those units; "metres" — codes without units; "none" — no
    codes; "edited" — cm codes that are not the readings (one range moved by 0.3 mm a scan)."""
    units = "mm" if kind == "mm" else "cm"
    per = PER[units]
    step = per // 100
    moves = gen.choice([0, 1, 2, 3], size=(n, beams)) * gen.choice([-1, 1], size=(n, beams))
    moves[:, 1:] *= step
    base = 250 * step + np.cumsum(moves, axis=1)
    codes = base + gen.integers(-2, 3, (n, 1)) * step
    codes[gen.random((n, beams)) < 0.04] += gen.integers(5, 40) * step  # spikes
    ranges = codes / per
    ranges[gen.random((n, beams)) < 0.08] = np.nan
    if beams > 6:
        a = int(gen.integers(0, beams - 5))
        ranges[int(gen.integers(0, n)), a : a + 5] = np.nan  # a gap in a scan
    if kind == "edited":
        ranges[np.arange(n), gen.integers(0, beams, n)] += 0.0003
    codes = np.where(np.isnan(ranges), 0, codes).astype(np.uint16)
    dt = gen.choice([0.04, 0.04, 0.04, 0.0625, 0.25], size=n)  # equal spacings and gaps
    t = t0 + np.cumsum(dt)
    pose = np.zeros((n, 6))
    pose[:, :3] = np.cumsum(gen.normal(0.0, 0.01, (n, 3)), axis=0)
    return ScanBlock(
        t=t,
        ranges=ranges,
        angles=np.linspace(-1.0, 1.0, beams),
        pan=np.zeros(n),
        tilt=np.full(n, -0.7),
        pose=pose,
        codes=None if kind == "none" else codes,
        meta={} if kind in ("metres", "none") else {"units": units},
    )


def _stream(blocks: list[ScanBlock], params: dict, *, kernels: bool, mp) -> ScanBlock:
    mp.setenv(_daf_kernels.ENV, "1" if kernels else "0")
    f = DynamicAdaptiveFilter(DafParams(**params))
    outs = [f.push(b) for b in blocks]
    outs.append(f.flush())
    return ScanBlock.concat([o for o in outs if o is not None])


def _pushes(block: ScanBlock, size: int) -> list[ScanBlock]:
    n = block.n_scans
    size = size or n
    return [block.scans(slice(a, min(n, a + size))) for a in range(0, n, size)]


@pytest.mark.parametrize("kind", ["cm", "mm", "metres", "none", "edited"])
@pytest.mark.parametrize("params", PARAMS, ids=str)
def test_the_kernel_is_the_reference(kind: str, params: dict, monkeypatch) -> None:
    for seed in range(3):
        gen = np.random.default_rng(seed)
        block = _scans(kind, int(gen.integers(1, 30)), int(gen.integers(1, 24)), gen, 0.0)
        want = None
        for size in (1, 7, 0):  # 0: the whole block in one push
            pushes = _pushes(block, size)
            got = _stream(pushes, params, kernels=True, mp=monkeypatch).keep
            ref = _stream(pushes, params, kernels=False, mp=monkeypatch).keep
            np.testing.assert_array_equal(got, ref, err_msg=f"seed {seed}, pushes of {size}")
            want = got if want is None else want
            np.testing.assert_array_equal(got, want, err_msg=f"the split changed it: {size}")
        if params.get("v_robot") != "pose":  # the batch DAF on the whole block
            batch = daf_reference(block, **params)
            np.testing.assert_array_equal(want, batch, err_msg=f"batch, seed {seed}")


@pytest.mark.parametrize("params", PARAMS, ids=str)
def test_mixed_streams(params: dict, monkeypatch) -> None:
    """Pushes of changing units (cm, mm, none, codes that are not the readings): each scan on
    the codes only where its whole window is in one units."""
    gen = np.random.default_rng(7)
    blocks, t0 = [], 0.0
    for kind in gen.choice(["cm", "mm", "metres", "edited"], size=12):
        part = _scans(str(kind), int(gen.integers(1, 9)), 19, gen, t0)
        t0 = float(part.t[-1])
        blocks.append(part)
    singles = [s for b in blocks for s in b]
    sevens = [p for b in blocks for p in _pushes(b, 7)]
    want = _stream(singles, params, kernels=False, mp=monkeypatch).keep
    for pushes in (singles, sevens, blocks):
        np.testing.assert_array_equal(
            _stream(pushes, params, kernels=True, mp=monkeypatch).keep, want
        )
        np.testing.assert_array_equal(
            _stream(pushes, params, kernels=False, mp=monkeypatch).keep, want
        )
    assert 0 < want.sum() < want.size


def test_ties_are_kept_in_the_kernel(monkeypatch) -> None:
    """δ = σ + v_target·T = 1 cm + 1 cm: a neighbour 2 cm away is kept, 3 cm away is not."""
    codes = np.array([[250, 252, 255], [252, 250, 258], [249, 252, 261]])
    for units, scale in (("cm", 1), ("mm", 10)):
        per = PER[units]
        block = ScanBlock(
            t=np.arange(3) * 0.04,
            ranges=codes * scale / per,
            angles=np.zeros(3),
            pan=np.zeros(3),
            tilt=np.zeros(3),
            codes=(codes * scale).astype(np.uint16),
            meta={"units": units},
        )
        for pushes in (list(block), [block]):
            for kernels in (True, False):
                got = _stream(
                    pushes, {"sigma": 0.01, "v_target": 0.25}, kernels=kernels, mp=monkeypatch
                )
                assert got.keep.tolist() == [
                    [True, True, False],
                    [True, True, False],
                    [False, True, False],
                ]
        # in metres (no codes) the same: 2.52 − 2.50 is not exactly 0.02
        plain = block.replace(codes=None)
        assert (
            _stream(
                [plain], {"sigma": 0.01, "v_target": 0.25}, kernels=True, mp=monkeypatch
            ).keep.tolist()
            == got.keep.tolist()
        )


def test_the_ring_is_reused_and_restarts(monkeypatch) -> None:
    gen = np.random.default_rng(3)
    block = _scans("cm", 20, 11, gen, 0.0)
    monkeypatch.setenv(_daf_kernels.ENV, "1")
    f = DynamicAdaptiveFilter(sigma=0.01, v_robot="pose")
    first = [f.push(s) for s in block]
    units = f._window.scan[:, _daf_kernels.S_UNITS]
    assert units.tolist() == [1] * _daf_kernels.RING  # on the cm codes
    first.append(f.flush())
    ring = f._window.ring
    again = [f.push(s) for s in block] + [f.flush()]
    assert f._window.ring is ring  # preallocated once
    assert ring.shape == (2, _daf_kernels.RING, 11)
    for a, b in itertools.zip_longest(first, again):
        assert (a is None) == (b is None)
        if a is not None:
            np.testing.assert_array_equal(a.keep, b.keep)
    assert f.flush() is None
    other = _scans("cm", 3, 5, gen, 0.0)  # another beam layout after a flush
    assert [o.n_beams for o in (f.push(other), f.flush()) if o is not None] == [5, 5]


def test_the_speed_is_robot_speed_bit_for_bit() -> None:
    """The kernel's speed of a scan from its window is `robot_speed` on that window, bit for bit
    (numpy.gradient's uniform and non-uniform formulas, one-sided at the ends, 0 alone)."""
    gen = np.random.default_rng(11)
    for _ in range(300):
        n = int(gen.integers(1, 4))
        t = np.cumsum(gen.choice([0.04, 0.04, 1 / 37.5, 0.1, 0.25], size=n)) + gen.choice([0, 0.3])
        pose = np.zeros((n, 6))
        pose[:, :3] = gen.normal(0.0, 1.0, (n, 3))
        want = robot_speed(t, pose)
        tp = np.column_stack([np.zeros(n), t, pose[:, :3]])  # units, t, x, y, z
        for i in range(n):
            got = _daf_kernels._speed(tp, i - 1, i, i + 1 if i + 1 < n else -1)
            assert np.float64(got).view(np.uint64) == want[i].view(np.uint64), (t, i)


def test_compile_all_reports_its_time() -> None:
    assert _daf_kernels.compile_all() >= 0.0
