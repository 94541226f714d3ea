"""The commands (export, render, view, report) end to end on a small run directory, the HTML
report parsed and every image and link resolved, and (with Chromium) opened headless."""

from __future__ import annotations

import base64
import json
import re
import shutil
import subprocess
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import make_block
from tests.workbench.conftest import synthetic_map
from workbench.app.cli import main
from workbench.io.manifest import Manifest
from workbench.io.mapfile import save_map
from workbench.rangelog import save_range_log


@pytest.fixture
def run_dir(tmp_path, monkeypatch) -> Path:
    """A run like a drive: range log, a filtered range log with keep, a map, a manifest."""
    monkeypatch.setenv("WORKBENCH_RENDERER", "matplotlib")  # fast and the same everywhere
    run = tmp_path / "run"
    block = make_block(30, 91, seed=5, full=True)
    save_range_log(run / "scans.npz", block.replace(keep=None))
    save_range_log(run / "filtered-daf.npz", block)
    save_map(run / "map.npz", synthetic_map())
    m = Manifest(run, "drive", config={"scene": "synthetic"}, seeds={"simulator": 5})
    for name, kind in (
        ("scans.npz", "range-log"),
        ("filtered-daf.npz", "range-log"),
        ("map.npz", "map"),
    ):
        m.add_output(run / name, kind)
    m.results = {
        "filters": {
            "daf": {"precision": 0.91, "recall": 0.98},
            "none": {"precision": 0.0, "recall": 0.0},
        }
    }
    m.write()
    return run


class _Collect(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.images: list[str] = []
        self.links: list[str] = []

    def handle_starttag(self, tag, attrs) -> None:
        a = dict(attrs)
        if tag == "img":
            self.images.append(a["src"])
        if tag == "a":
            self.links.append(a["href"])


def test_export_bundle_then_report_links_every_output(run_dir, capsys) -> None:
    assert main(["export", str(run_dir), "--format", "all", "--out", str(run_dir / "exports")]) == 0
    printed = capsys.readouterr().out
    assert "exports/nav2/obstacles.pgm  (nav2)" in printed and "exports/cloud.las  (las)" in printed
    manifest = json.loads((run_dir / "manifest.json").read_text())
    exported = {k for k, v in manifest["outputs"].items() if v["kind"] == "export"}
    assert {
        "exports/cloud.pcd",
        "exports/height.tif",
        "exports/terrain.glb",
        "exports/obstacles.gpkg",
    } <= exported
    assert "exports/obstacles.geojson" not in exported  # no GeoJSON without --crs
    assert manifest["outputs"]["exports/height16.png"]["scale_m"] == 0.001

    assert main(["report", str(run_dir)]) == 0
    report = Path(capsys.readouterr().out.strip())
    assert report == run_dir / "report.html"
    parser = _Collect()
    parser.feed(report.read_text())
    assert len(parser.images) >= 6
    for src in parser.images:
        assert src.startswith("data:image/png;base64,")
        assert base64.b64decode(src.split(",", 1)[1])[:8] == b"\x89PNG\r\n\x1a\n"
    for href in parser.links:
        if href.startswith("#"):
            continue
        assert not re.match(r"[a-z]+://", href), href
        assert (report.parent / href).exists(), href
    linked = {h for h in parser.links if not h.startswith("#")}
    manifest = json.loads((run_dir / "manifest.json").read_text())
    assert {k for k in manifest["outputs"] if k != "report.html"} <= linked
    text = report.read_text()
    assert "precision" in text and "0.91" in text and "simulator" in text


def test_export_single_files_and_errors(run_dir, tmp_path, capsys) -> None:
    out = tmp_path / "o"
    assert main(["export", str(run_dir / "scans.npz"), "--out", str(out / "c.pcd"), "--ascii"]) == 0
    assert (out / "c.pcd").read_bytes().count(b"DATA ascii") == 1
    assert (
        main(
            [
                "export",
                str(run_dir / "map.npz"),
                "--format",
                "nav2-raw",
                "--out",
                str(out / "m.yaml"),
            ]
        )
        == 0
    )
    manifest = json.loads((out / "manifest.json").read_text())
    assert manifest["outputs"]["m.pgm"]["kind"] == "export"
    assert manifest["outputs"]["m.yaml"]["mode"] == "raw"
    assert main(["export", str(run_dir / "map.npz"), "--out", str(out / "m.pcd")]) == 2
    assert "a map cannot be written as .pcd" in capsys.readouterr().err
    assert main(["export", "--list"]) == 0
    assert "nav2-scale" in capsys.readouterr().out


def test_render_command_writes_a_png_and_records_it(run_dir, tmp_path, capsys) -> None:
    from PIL import Image

    out = tmp_path / "r" / "keep.png"
    assert (
        main(
            [
                "render",
                str(run_dir / "filtered-daf.npz"),
                "--out",
                str(out),
                "--color",
                "keep",
                "--size",
                "400x300",
            ]
        )
        == 0
    )
    with Image.open(out) as img:
        assert img.size == (400, 300) and np.asarray(img).std() > 8
    assert (
        json.loads((out.parent / "manifest.json").read_text())["outputs"]["keep.png"]["kind"]
        == "render"
    )
    assert main(["render", str(run_dir / "map.npz"), "--out", str(out), "--size", "40"]) == 2
    assert "--size must be WIDTHxHEIGHT, got '40'" in capsys.readouterr().err


def test_view_without_a_display_points_to_render(run_dir, monkeypatch, capsys) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    assert main(["view", str(run_dir)]) == 1
    out = capsys.readouterr().out
    assert "no display" in out and f"workbench render {run_dir} --out view.png" in out


def test_viewer_state_toggles(layers) -> None:
    from tests.workbench.conftest import scene_cloud
    from workbench.viz.viewer import ViewerState

    cloud = scene_cloud(n_ground=300)
    state = ViewerState(cloud, layers)
    n = cloud["x"].size
    assert state.points()[0].shape == (n, 3)
    assert state.next_subset() == "kept"
    assert len(state.points()[0]) == int((cloud["keep"] != 0).sum())
    assert state.next_subset() == "removed"
    assert [state.next_colour() for _ in range(4)] == ["keep", "label", "class", "height"]
    assert state.surface() is None and state.next_layer() == "height"
    assert len(state.surface().faces) > 0
    assert state.next_layer() == "memory" and state.surface() is not None


def test_report_opens_in_headless_chromium_without_console_errors(run_dir, tmp_path) -> None:
    """The browser test (`make test-browser` installs Debian's chromium)."""
    chromium = shutil.which("chromium") or shutil.which("chromium-browser")
    if chromium is None:
        pytest.skip("chromium is not installed (make test-browser installs it)")
    from workbench.report import write_report

    report = write_report(run_dir)
    shot = tmp_path / "report.png"
    proc = subprocess.run(
        [
            chromium,
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-default-apps",
            "--disable-sync",
            "--no-first-run",
            "--metrics-recording-only",
            "--enable-logging=stderr",
            "--v=0",
            "--window-size=1280,2400",
            f"--screenshot={shot}",
            report.as_uri(),
        ],
        capture_output=True,
        text=True,
        timeout=180,
        check=False,
    )
    assert shot.exists(), proc.stderr[-2000:]
    console = [line for line in proc.stderr.splitlines() if "CONSOLE" in line]
    errors = [line for line in console if re.search(r"Uncaught|Error|Failed to load", line)]
    assert errors == [], errors
    from PIL import Image

    with Image.open(shot) as img:
        assert np.asarray(img.convert("RGB")).astype(float).std() > 10
