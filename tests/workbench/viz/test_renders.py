"""Renders: the right size, not blank, the same bytes on a second run; the fallback warns."""

from __future__ import annotations

import numpy as np
import pytest

from tests.conftest import make_block
from tests.workbench.conftest import scene_cloud
from workbench.viz import backend as render_backend
from workbench.viz import renders

SIZE = (320, 240)


def _pixels(path) -> np.ndarray:
    from PIL import Image

    with Image.open(path) as img:
        return np.asarray(img.convert("RGB")).astype(float)


def _check(path, size=SIZE) -> None:
    px = _pixels(path)
    assert px.shape == (size[1], size[0], 3)
    assert px.std() > 8  # not blank
    # more than the legend: the picture's middle has content too
    assert px[size[1] // 3 :, size[0] // 3 :].std() > 3


@pytest.mark.parametrize("backend", ["open3d", "matplotlib"])
@pytest.mark.parametrize(
    ("color", "view"), [("keep", "iso"), ("height", "top"), ("label", "front")]
)
def test_cloud_render_is_sized_not_blank_and_repeatable(
    tmp_path, monkeypatch, backend, color, view
) -> None:
    monkeypatch.setenv("WORKBENCH_RENDERER", backend)
    cloud = scene_cloud(n_ground=2000)
    a = renders.render_cloud(cloud, tmp_path / "a.png", color=color, view=view, size=SIZE)
    b = renders.render_cloud(cloud, tmp_path / "b.png", color=color, view=view, size=SIZE)
    _check(a)
    assert a.read_bytes() == b.read_bytes()


def test_map_and_mesh_renders(tmp_path, monkeypatch, layers) -> None:
    monkeypatch.setenv("WORKBENCH_RENDERER", "open3d")
    a = renders.render_map(layers, tmp_path / "map.png", size=SIZE)
    b = renders.render_map(layers, tmp_path / "map2.png", size=SIZE)
    _check(a)
    assert a.read_bytes() == b.read_bytes()
    monkeypatch.setenv("WORKBENCH_RENDERER", "matplotlib")
    _check(renders.render_map(layers, tmp_path / "map_mpl.png", view="iso", size=SIZE))


def test_class_colours_come_from_the_map(tmp_path, monkeypatch, layers) -> None:
    monkeypatch.setenv("WORKBENCH_RENDERER", "matplotlib")
    xc, yc = layers.cell_centres()
    cloud = {
        "x": np.repeat(xc, yc.size),
        "y": np.tile(yc, xc.size),
        "z": np.zeros(xc.size * yc.size),
    }
    rgb, highlight, legend = renders.cloud_colours(cloud, "class", layers=layers)
    obstacle = (layers.layers["memory"] >= 1).ravel()
    np.testing.assert_array_equal(highlight, obstacle)
    np.testing.assert_allclose(
        rgb[obstacle], np.broadcast_to(renders.CLASS_COLOURS[2], rgb[obstacle].shape)
    )
    assert legend.swatches[2][0] == f"obstacle ({int(obstacle.sum())})"
    _check(renders.render_cloud(cloud, tmp_path / "c.png", color="class", layers=layers, size=SIZE))


def test_fallback_warns_when_open3d_cannot_start(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("WORKBENCH_RENDERER", "auto")
    monkeypatch.setattr(render_backend, "_open3d_can_render", lambda: False)
    with pytest.warns(renders.RenderWarning, match=r"cannot start here; drawing with matplotlib"):
        path = renders.render_cloud(scene_cloud(n_ground=500), tmp_path / "f.png", size=SIZE)
    _check(path)


def test_render_errors_name_the_choice(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("WORKBENCH_RENDERER", "matplotlib")
    cloud = scene_cloud(n_ground=200)
    with pytest.raises(
        ValueError, match=r"colour must be one of height, keep, label, class, got 'rgb'"
    ):
        renders.render_cloud(cloud, tmp_path / "x.png", color="rgb")
    with pytest.raises(
        ValueError, match=r"view must be one of iso, front, side, oblique, top, got 'up'"
    ):
        renders.render_cloud(cloud, tmp_path / "x.png", view="up")
    del cloud["keep"]
    with pytest.raises(ValueError, match=r"colour 'keep' needs a 'keep' field"):
        renders.render_cloud(cloud, tmp_path / "x.png", color="keep")
    monkeypatch.setenv("WORKBENCH_RENDERER", "vulkan")
    with pytest.raises(
        ValueError, match=r"WORKBENCH_RENDERER must be auto, open3d or matplotlib, got 'vulkan'"
    ):
        renders.renderer_backend()


def test_range_time_plot_and_other_plots(tmp_path) -> None:
    from workbench.viz.plots import plot_metric_bars, plot_range_time, plot_sigma

    block = make_block(40, 61, seed=9, full=True)
    a = plot_range_time(block, tmp_path / "rt.png")
    b = plot_range_time(block, tmp_path / "rt2.png")
    assert a.read_bytes() == b.read_bytes()
    assert _pixels(a).std() > 10
    _check(
        plot_sigma([(0, 2, 0.01), (2, 8, 0.02), (8, 30, 0.035)], tmp_path / "s.png"),
        size=(715, 396),
    )
    bars = plot_metric_bars(
        {"daf": {"precision": 0.9, "recall": 0.98}, "median": {"precision": 0.7, "recall": 0.5}},
        tmp_path / "m.png",
    )
    assert _pixels(bars).std() > 10
    with pytest.raises(ValueError, match=r"beam 99 out of range 0 … 60"):
        plot_range_time(block, tmp_path / "x.png", beams=[99])


def test_a_render_that_takes_too_long_falls_back_with_a_warning(tmp_path, monkeypatch) -> None:
    monkeypatch.setenv("WORKBENCH_RENDERER", "open3d")
    monkeypatch.setenv("WORKBENCH_RENDER_TIMEOUT", "0.001")
    monkeypatch.setattr(render_backend, "_BROKEN", [])
    with pytest.warns(
        renders.RenderWarning, match=r"did not finish a frame in 0.001 s; drawing with matplotlib"
    ):
        path = renders.render_cloud(scene_cloud(n_ground=500), tmp_path / "t.png", size=SIZE)
    _check(path)
    assert render_backend._BROKEN  # the rest of the run draws with matplotlib straight away
