"""The real-recordings experiment: the depth-edge measure, the statistics, an end-to-end run."""

from __future__ import annotations

import gzip
import json
from pathlib import Path

import numpy as np
import pytest

from drivers.importers import THREEDTK_MOUNT, load_3dtk_scan, save_3dtk_scan
from experiments import realdata, realdata_pictures, realdata_recordings
from workbench.scan import ScanBlock

from ..conftest import SHARED_DATA


def test_depth_edges_known_answer() -> None:
    nan = np.nan
    ranges = np.array(
        [[1.0, 1.0, 1.1, 3.0, 3.0, nan, 3.0, 1.0], [2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0, 2.0]]
    )
    edge = realdata_recordings.depth_edges(ranges, 0.3)
    np.testing.assert_array_equal(edge, [[0, 0, 1, 1, 0, 0, 1, 1], [0, 0, 0, 0, 0, 0, 0, 0]])


def _slow_edges(ranges: np.ndarray, jump: float) -> np.ndarray:
    out = np.zeros(ranges.shape, bool)
    for i in range(ranges.shape[0]):
        for j in range(ranges.shape[1]):
            if not np.isfinite(ranges[i, j]):
                continue
            for k in (j - 1, j + 1):
                if 0 <= k < ranges.shape[1] and np.isfinite(ranges[i, k]):
                    out[i, j] |= abs(ranges[i, j] - ranges[i, k]) > jump
    return out


@pytest.mark.parametrize("jump", [0.05, 0.3, 2.0])
def test_depth_edges_equal_a_slow_loop(jump: float) -> None:
    gen = np.random.default_rng(11)
    ranges = np.cumsum(gen.normal(0, 0.3, (12, 40)), axis=1) + 10
    ranges[gen.random(ranges.shape) < 0.1] = np.nan
    np.testing.assert_array_equal(
        realdata_recordings.depth_edges(ranges, jump), _slow_edges(ranges, jump)
    )


def test_rejection_stats_known_answer() -> None:
    ranges = np.array([[1.0, 1.0, 5.0, 5.0, np.nan, 0.1]])
    keep = np.array([[True, False, False, True, False, True]])
    # edges: beams 1 and 2 (1 m -> 5 m); beam 5 has only a NaN neighbour. 5 valid readings
    s = realdata.rejection_stats(ranges, keep, jump=0.3, near=0.25)
    assert (s["valid"], s["rejected"], s["edges"], s["rejected_at_edges"]) == (5, 2, 2, 2)
    assert s["rejected_frac"] == pytest.approx(0.4)
    assert s["at_edges_share"] == 1.0 and s["edge_rejected_frac"] == 1.0
    assert s["elsewhere_rejected_frac"] == 0.0 and np.isnan(s["edge_enrichment"])
    assert s["near"] == 1 and s["near_rejected_frac"] == 0.0


def _write_small_recordings(root: Path) -> None:
    # a nodding scan of a wall with a box in front of it: depth edges along the box's sides
    n_lines, n_beams = 24, 91
    angles = np.deg2rad(np.linspace(-90, 90, n_beams))
    ranges = np.tile(np.where(np.abs(np.degrees(angles)) < 20, 2.0, 4.0), (n_lines, 1))
    ranges += np.random.default_rng(0).normal(0, 0.005, ranges.shape)
    block = ScanBlock(
        t=np.arange(n_lines) / 37.5,
        ranges=ranges,
        angles=angles,
        pan=np.zeros(n_lines),
        tilt=np.deg2rad(np.linspace(-20, 20, n_lines)),
    )
    (root / "3dtk-nodding-sick").mkdir(parents=True)
    save_3dtk_scan(root / "3dtk-nodding-sick" / "scan000.3d", block)
    (root / "carmen-sick-2d").mkdir()
    lines = []
    for i in range(10):
        r = " ".join(f"{v:.2f}" for v in np.where(np.arange(180) % 50 < 25, 3.0, 6.0))
        lines.append(f"FLASER 180 {r} {0.1 * i} 0 0 {0.1 * i} 0 0 {i}.0 h {i}.0\n")
    with gzip.open(root / "carmen-sick-2d" / "intel-corrected.log.gz", "wt") as fh:
        fh.writelines(lines)


def test_run_end_to_end_on_small_recordings(tmp_path: Path) -> None:
    data = tmp_path / "real"
    _write_small_recordings(data)
    out = tmp_path / "run"
    done = realdata.run(
        out, data_dir=data, filter_names=["daf"], scheduler="serial", render_3d=False
    )
    results = done["results"]
    assert [(r["dataset"], r["variant"]) for r in results] == [
        (ds, v)
        for ds in ("3dtk/scan000", "carmen/intel")
        for v in ("daf", "daf δ=3cm", "daf δ=8cm")
    ]
    assert not any("error" in r for r in results)
    # the numbers are the filter's own decision on the imported block
    from workbench import filters

    block = load_3dtk_scan(data / "3dtk-nodding-sick" / "scan000.3d")
    keep = filters.get("daf").batch(block, None, mount=THREEDTK_MOUNT)
    first = results[0]
    assert first["rejected"] == int((np.isfinite(block.ranges) & ~keep).sum())
    np.testing.assert_array_equal(realdata_recordings.unpack_keep(first), keep)
    assert first["edges"] == int(realdata_recordings.depth_edges(block.ranges).sum()) > 0
    # the tables and pictures
    csv_lines = (out / "results.csv").read_text().splitlines()
    assert csv_lines[0].startswith("dataset,variant,scans,beams,valid,rejected")
    assert len(csv_lines) == 1 + len(results)
    assert "| 3dtk/scan000 | daf |" in (out / "results.md").read_text()
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["results"] == {"cells": 6, "failed": 0}
    from PIL import Image

    names = sorted(p.name for p in (out / "figures").glob("*.png"))
    assert names == [
        "3dtk_height_maps.png",
        "3dtk_scan000_removed.png",
        "carmen_intel_removed.png",
        "rejected_fractions.png",
    ]
    for name in names:
        pixels = np.asarray(Image.open(out / "figures" / name).convert("L"), float)
        assert pixels.std() > 5  # not blank


def test_run_reports_a_failing_filter_as_a_row(tmp_path: Path, monkeypatch) -> None:
    data = tmp_path / "real"
    _write_small_recordings(data)
    monkeypatch.setattr(realdata, "EXTRA_VARIANTS", {"daf bad": [{"method": "daf", "sigma": -1.0}]})
    done = realdata.run(
        tmp_path / "run", data_dir=data, filter_names=["daf"], scheduler="serial", render=False
    )
    bad = [r for r in done["results"] if r["variant"] == "daf bad"]
    assert len(bad) == 2 and all("sigma" in r["error"] for r in bad)


def test_no_recordings_is_an_error(tmp_path: Path) -> None:
    with pytest.raises(FileNotFoundError, match="no 3dtk-nodding-sick/scan"):
        realdata.run(tmp_path / "run", data_dir=tmp_path)


@pytest.mark.skipif(
    not (SHARED_DATA / "real" / "3dtk-nodding-sick").is_dir(), reason="shared data absent"
)
def test_daf_rejections_concentrate_at_depth_edges_on_the_3dtk_scan() -> None:
    desc = realdata_recordings.datasets(SHARED_DATA / "real", quick=True)[0]
    assert desc["dataset"] == "3dtk/scan000"
    res = realdata.run_cell({**desc, "variant": "daf", "chain": [{"method": "daf"}]})
    assert res["valid"] == 81360 - 1481  # every LMS special code is NaN, nothing else
    assert res["edge_rejected_frac"] > res["elsewhere_rejected_frac"]


def test_3d_views_render_the_scan_by_height_and_by_decision(tmp_path: Path, monkeypatch) -> None:
    import workbench.viz.renders as renders

    data = tmp_path / "real"
    _write_small_recordings(data)
    calls = []

    def fake_render(cloud, path, *, color, view, title, **kw):
        calls.append((Path(path).name, color, view, int(np.asarray(cloud["keep"]).sum()), title))
        Path(path).write_bytes(b"png")
        return Path(path)

    monkeypatch.setattr(renders, "render_cloud", fake_render)
    desc = realdata_recordings.datasets(data)[0]
    results = [
        realdata.run_cell({**desc, "variant": v, "chain": c})
        for v, c in (
            ("daf δ=3cm", [{"method": "daf", "sigma": 0.03}]),
            ("sor", [{"method": "sor"}]),
        )
    ]
    paths = realdata_pictures.render_3d_views(desc, results, tmp_path)
    assert [p.name for p in paths] == [
        "3dtk_scan000_height.png",
        "3dtk_scan000_daf_3cm.png",
        "3dtk_scan000_sor.png",
    ]
    block = load_3dtk_scan(data / "3dtk-nodding-sick" / "scan000.3d")
    n_valid = int(np.isfinite(block.ranges).sum())
    assert calls[0][1:4] == ("height", "iso", n_valid)  # no filter: every point kept
    for (_, color, _, kept, title), res in zip(calls[1:], results, strict=True):
        assert color == "keep" and kept == res["valid"] - res["rejected"]
        assert f"{res['rejected_frac']:.1%} rejected" in title
