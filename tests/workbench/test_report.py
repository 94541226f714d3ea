"""The HTML report leads with results: the summary's scores are the scorers' on the files, its
renders' legends are those of `workbench render`, its 3D views are self-contained plotly, and it
opens in headless Chromium without console errors."""

from __future__ import annotations

import json
import re
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import make_block
from tests.workbench.conftest import CELL, N_X, N_Y, ORIGIN, synthetic_map
from workbench.app.cli import main
from workbench.app.rig import default_mount
from workbench.io.manifest import Manifest
from workbench.io.mapfile import save_map
from workbench.metrics import reading_metrics
from workbench.rangelog import load_range_log, save_range_log

PAD = (3, 2)  # the truth grid starts 3 cells before the map in x and 2 in y


def _truth(path: Path) -> Path:
    """The synthetic map's truth: its tilted ground, the box (id 1) and the ring (id 2) it found,
    and a third object (id 3) it missed; the map's diagonal pair of cells is on flat ground."""
    nx, ny = N_X + 2 * PAD[0], N_Y + 2 * PAD[1]
    origin = np.array(ORIGIN) - np.array(PAD) * CELL
    xc = origin[0] + (np.arange(nx) + 0.5) * CELL
    heights = np.repeat((0.05 * (xc - (ORIGIN[0] + 0.5 * CELL)))[:, None], ny, axis=1)
    ids = np.zeros((nx, ny), np.int32)
    px, py = PAD
    ids[px + 4 : px + 9, py + 3 : py + 7] = 1
    ring = np.zeros((nx, ny), bool)
    ring[px + 20 : px + 27, py + 10 : py + 17] = True
    ring[px + 22 : px + 25, py + 12 : py + 15] = False
    ids[ring] = 2
    ids[px + 10 : px + 13, py + 20 : py + 24] = 3
    for k, h in ((1, 0.12), (2, 0.08), (3, 0.10)):
        heights[ids == k] += h
    objects = [
        {
            "id": k,
            "name": f"object-{k}",
            "kind": "box",
            "height": h,
            "obstacle": True,
            "moving": False,
        }
        for k, h in ((1, 0.12), (2, 0.08), (3, 0.10))
    ]
    np.savez(
        path,
        heights=heights.astype(np.float32),
        obstacle=(ids > 0).astype(np.int8),
        object_ids=ids,
        origin=origin,
        cell=np.float64(CELL),
        min_height=np.float64(0.04),
        objects=np.array(json.dumps(objects)),
    )
    return path


@pytest.fixture
def run_dir(tmp_path, monkeypatch) -> Path:
    """A simulated drive's run: range log, filtered log (keep, labels), map, ground truth."""
    monkeypatch.setenv("WORKBENCH_RENDERER", "matplotlib")  # fast and the same everywhere
    run = tmp_path / "run"
    block = make_block(30, 91, seed=5, full=True)
    save_range_log(run / "scans.npz", block.replace(keep=None))
    save_range_log(run / "filtered-daf.npz", block)
    save_map(run / "map.npz", synthetic_map())
    _truth(run / "ground_truth.npz")
    m = Manifest(
        run,
        "drive",
        inputs={"scene": "synthetic"},
        config={"pan_deg": [-119.99999999999999, 0.30000000000000004]},
        seeds={"simulator": 5},
    )
    for name, kind in (
        ("scans.npz", "range-log"),
        ("filtered-daf.npz", "range-log"),
        ("map.npz", "map"),
        ("ground_truth.npz", "ground-truth"),
    ):
        m.add_output(run / name, kind)
    m.results = {"drive": {"scans": 30, "points": 2000, "wall_seconds": 1.5}, "f1": 0.12345}
    m.write()
    return run


def _summary(text: str) -> str:
    return text[text.index('id="summary"') : text.index("id=figures")]


def test_the_summary_comes_first_with_the_scorers_numbers(run_dir) -> None:
    from workbench.report import write_report

    text = write_report(run_dir, default_mount=default_mount).read_text()
    order = [
        text.index(k) for k in ('id="summary"', "id=figures", "id=interactive", 'id="details"')
    ]
    assert order == sorted(order)
    summary = _summary(text)
    # the filter: the reading scorer on the filtered log, not a number from the manifest
    block = load_range_log(run_dir / "filtered-daf.npz")
    s = reading_metrics(block.labels, block.keep, valid_mask=np.isfinite(block.ranges))
    assert f"{100 * s['impulse_removed']:.1f} % of {s['n_impulse']}" in summary
    assert f"{100 * s['valid_lost']:.2f} % of {s['n_valid']}" in summary
    assert f"{s['f1']:.4g}" in summary and "0.1234" not in summary
    # the map against the truth on disk: the box and the ring found, the third object missed;
    # the map's two isolated cells are the false obstacle cells
    assert "<b>2 of 3</b>" in summary
    row = summary[summary.index("<b>2 of 3</b>") :].split("</tr>")[0]
    assert "<td class=num>2 (" in row
    # the planner check on the map as the Nav2 export writes it, from the drive's route: the
    # object the map missed is the one the robot can drive into
    assert "<b>blocked 2 of 3</b> (reachable: object-3)" in row
    # configuration collapsed, numbers for people
    config = text[text.index("Configuration, inputs and seeds") :]
    assert text.rfind("<details>", 0, text.index("Configuration, inputs and seeds")) > 0
    people = re.sub(r"<pre>.*?</pre>", "", text, flags=re.S)  # the raw manifest.json aside
    assert "−120, 0.3" in config and "119.99999" not in people
    assert "0.30000000000000004" not in people


def test_the_3d_views_are_self_contained_and_state_their_subsample(run_dir) -> None:
    from workbench.report import write_report

    text = write_report(run_dir, max_points=500, default_mount=default_mount).read_text()
    scripts = re.findall(r"<script[^>]*>", text)
    assert all("src=" not in s for s in scripts)
    assert not re.search(r"<(?:link|img|iframe)[^>]+(?:src|href)=\"https?://", text)
    big = [len(b) for b in re.findall(r"<script>(.*?)</script>", text, flags=re.S)]
    assert sum(n > 1_000_000 for n in big) == 1  # plotly.js, once
    assert text.count("Plotly.newPlot(") == 2  # the cloud and the map
    n = int(np.isfinite(load_range_log(run_dir / "scans.npz").ranges).sum())
    assert f"500 of {n:,} points shown" in text


def test_report_renders_have_the_legends_of_workbench_render(run_dir, tmp_path, monkeypatch):
    import workbench.viz.renders as renders
    from workbench.report import write_report

    seen: list[tuple[str, tuple]] = []
    real = renders.cloud_colours

    def recording(cloud, color="height", **kw):
        rgb, highlight, legend = real(cloud, color, **kw)
        seen.append((color, legend.swatches))
        return rgb, highlight, legend

    monkeypatch.setattr(renders, "cloud_colours", recording)
    other = tmp_path / "elsewhere" / "keep.png"
    argv = ["--quiet", "render", str(run_dir / "filtered-daf.npz"), "--color", "keep"]
    assert main([*argv, "--out", str(other)]) == 0
    standalone = [sw for c, sw in seen if c == "keep"]
    seen.clear()
    write_report(run_dir, default_mount=default_mount)
    in_report = [sw for c, sw in seen if c == "keep"]
    assert standalone and in_report == standalone  # counts of every point, not of a subsample
    # a render `workbench render` wrote into the run is embedded as it is
    mine = run_dir / "render-keep.png"
    assert main([*argv, "--out", str(mine)]) == 0
    seen.clear()
    text = write_report(run_dir, default_mount=default_mount).read_text()
    assert not [c for c, _ in seen if c == "keep"]
    import base64

    assert base64.b64encode(mine.read_bytes()).decode() in text


def test_report_3d_views_draw_in_headless_chromium_without_console_errors(run_dir, tmp_path):
    """The browser test (`make test-browser` installs Debian's chromium)."""
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        pytest.skip("chromium is not installed (make test-browser installs it)")
    from workbench.report import write_report

    report = write_report(run_dir, default_mount=default_mount)
    flags = [
        "--headless",
        "--no-sandbox",
        "--disable-gpu",
        "--disable-background-networking",
        "--disable-component-update",
        "--disable-sync",
        "--no-first-run",
        "--enable-unsafe-swiftshader",  # WebGL in software, for plotly's 3D views
        "--enable-logging=stderr",
        "--v=0",
        "--virtual-time-budget=15000",  # let the scripts draw before the DOM is read
    ]
    proc = subprocess.run(
        [
            chromium,
            *flags,
            f"--user-data-dir={tmp_path / 'profile'}",
            "--dump-dom",
            report.as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=240,
        check=False,
    )
    dom = proc.stdout
    assert "plot-cloud" in dom, proc.stderr[-2000:]
    console = [line for line in proc.stderr.splitlines() if "CONSOLE" in line]
    errors = [line for line in console if re.search(r"Uncaught|Error|Failed to load", line)]
    assert errors == [], errors
    for div in ("plot-cloud", "plot-map"):  # plotly drew a 3D scene (a WebGL canvas) in each
        start = dom.index(f'id="{div}"')
        assert "gl-container" in dom[start : start + 20_000], div
