"""Pictures fit for a paper: robust colour scales, marked artifacts, labels that do not collide,
the projection behind the metre labels, no "-0.00"."""

from __future__ import annotations

import numpy as np
import pytest

from tests.workbench.conftest import scene_cloud
from workbench.maps import MapLayers
from workbench.viz import colours
from workbench.viz.camera import camera_for, project

BOXES = (0.03, 0.05, 0.10, 0.20, 0.40)


def _yard(seed: int = 0, outliers: float = 0.01) -> dict[str, np.ndarray]:
    """Flat ground (σ 1 cm) 0.5 m up, 3–40 cm boxes, a 0.96 m wall, and `outliers` of the points
    far impulses 5 … 60 m up or down."""
    gen = np.random.default_rng(seed)
    parts = [0.5 + gen.normal(0, 0.01, 40_000)]
    parts += [np.full(800, 0.5 + h) for h in BOXES]
    parts.append(np.full(6_000, 0.5 + 0.96))
    z = np.concatenate(parts)
    k = round(outliers * z.size / (1 - outliers))
    far = gen.uniform(5, 60, k) * gen.choice([-1, 1], k)
    z = np.concatenate([z, 0.5 + far])
    return {"x": gen.uniform(0, 10, z.size), "y": gen.uniform(0, 5, z.size), "z": z}


def test_height_scale_spreads_the_boxes_despite_walls_and_far_impulses() -> None:
    cloud = _yard()
    rgb, _, legend = colours.cloud_colours(cloud, "height")
    scale = legend.scale
    assert scale is not None
    assert scale.ground == pytest.approx(0.5, abs=0.005)  # ground-relative, not z = 0
    assert scale.hi == pytest.approx(0.96, abs=0.01)  # the 98th percentile: the wall, not 60 m
    t = scale.position(np.array(BOXES))
    # every box has its own part of the ramp: 3 cm above the ground, 40 cm below the wall
    assert np.all(np.diff(t) > 0.05)
    assert t[0] - scale.position(np.array(0.0)) > 0.08
    assert 1.0 - t[-1] > 0.1
    # a linear ramp to the wall would put the 3, 5 and 10 cm boxes within 0.1 of each other
    linear = (np.array(BOXES) - scale.lo) / (scale.hi - scale.lo)
    assert linear[2] - linear[0] < 0.1 < t[2] - t[0]
    # and the picture's colours follow the scale: box points differ from ground points
    ground = rgb[:40_000].mean(axis=0)
    box3 = rgb[40_000:40_800].mean(axis=0)
    assert np.abs(box3 - ground).max() > 0.1


def test_percentiles_are_what_sets_the_range() -> None:
    clean = colours.height_scale(_yard(outliers=0.0)["z"])
    noisy = colours.height_scale(_yard(outliers=0.01)["z"])
    assert noisy.hi == pytest.approx(clean.hi, abs=0.02)
    assert noisy.lo == pytest.approx(clean.lo, abs=0.02)
    # with the min / max instead the far impulses would set it
    z = _yard(outliers=0.01)["z"]
    assert z.max() - 0.5 > 5


def test_ticks_are_round_heights_in_order_with_the_ground() -> None:
    scale = colours.HeightScale(ground=0.2, lo=-0.02, hi=0.96)
    ticks = scale.ticks(min_gap=0.08)
    values = [v for v, _ in ticks]
    positions = [t for _, t in ticks]
    assert 0.0 in values and 0.96 in values
    assert positions == sorted(positions)
    assert np.all(np.diff(positions) >= 0.08 - 1e-9)
    assert set(values) - {-0.02, 0.96} <= {0.0, 0.05, 0.1, 0.2, 0.5}


def test_fmt_m_never_writes_a_negative_zero() -> None:
    assert colours.fmt_m(-0.0001) == "0.00"
    assert colours.fmt_m(-0.004) == "0.00"
    assert colours.fmt_m(-0.006) == "-0.01"
    assert colours.fmt_m(0.73) == "0.73"
    assert colours.HeightScale(ground=-0.001, lo=-0.01, hi=1.0).label.endswith("z = 0.00 m")


def test_height_colours_mark_the_artifact_classes() -> None:
    cloud = scene_cloud(n_ground=3000)
    rgb, highlight, legend = colours.cloud_colours(cloud, "height")
    label = cloud["label"]
    for code, name in ((1, "mixed"), (2, "impulse")):
        sel = label == code
        np.testing.assert_allclose(
            rgb[sel], np.tile(colours.hex_rgb(colours.LABEL_COLOURS[code]), (sel.sum(), 1))
        )
        assert any(text == f"{name} ({int(sel.sum())})" for text, _ in legend.swatches)
    np.testing.assert_array_equal(highlight, label != 0)
    # the scale comes from the valid points only
    valid_only = colours.height_scale(cloud["z"][label == 0])
    assert legend.scale == valid_only


def test_the_projection_puts_labels_where_open3d_draws(monkeypatch) -> None:
    """Single red points rendered by Open3D land within 1.5 px of `project` (the metre labels
    of 3D views and the ticks of top views rely on it)."""
    from scipy import ndimage

    from workbench.viz import backend

    monkeypatch.setenv("WORKBENCH_RENDERER", "open3d")
    if backend.renderer_backend() != "open3d":
        pytest.skip("no Open3D renderer here")
    size = (320, 240)
    pts = np.array([[0, 0, 0], [4, 0, 0], [0, 3, 0], [4, 3, 1.0], [2, 1.5, 0.5]])
    for view in ("iso", "top"):
        camera = camera_for(pts, view, size)
        geoms = [(f"p{k}", pts[k : k + 1], np.array([[1.0, 0, 0]]), None, 7.0) for k in range(5)]
        image, used = backend.try_open3d(geoms, camera, size)
        if image is None:
            pytest.skip(f"the Open3D renderer failed here ({used})")
        red = (image[..., 0] > 200) & (image[..., 1] < 80) & (image[..., 2] < 80)
        lab, n = ndimage.label(red)
        assert n == 5
        found = np.array(ndimage.center_of_mass(red, lab, range(1, n + 1)))[:, ::-1]  # (u, v)
        want = project(camera, size, pts)
        dist = np.linalg.norm(found[:, None] - want[None], axis=2).min(axis=0)
        assert dist.max() < 1.5, (view, dist)


def _crowded_map() -> MapLayers:
    """12 × 8 m, 5 cm cells: 30 objects of 0.15 × 0.15 m in two tight rows, a few 1-cell specks,
    a wall on the edge."""
    n_x, n_y = 240, 160
    memory = np.zeros((n_x, n_y), np.int8)
    height = np.zeros((n_x, n_y))
    for k in range(15):
        for row in (60, 66):
            m0 = 20 + 13 * k
            memory[m0 : m0 + 3, row : row + 3] = 5
            height[m0 : m0 + 3, row : row + 3] = 0.2
    for m in (10, 50, 90):
        memory[m, 120] = 3
    memory[:, n_y - 1] = 9
    from workbench.maps.segmentation import segment_obstacles

    obstacles = segment_obstacles(memory, height, origin=(0.0, 0.0), cell=0.05, min_cells=1)
    return MapLayers(
        origin=np.zeros(2),
        cell=0.05,
        quantum=0.02,
        layers={"height": height, "memory": memory},
        obstacles=obstacles,
    )


def test_obstacle_labels_do_not_overlap_each_other_or_the_title() -> None:
    from workbench.viz.plots import LABEL_MIN_AREA_M2, obstacle_map_figure

    layers = _crowded_map()
    fig = obstacle_map_figure(layers)
    fig.canvas.draw()
    renderer = fig.canvas.get_renderer()
    labels = [t for t in fig.findobj() if getattr(t, "get_gid", lambda: None)() == "obstacle-label"]
    texts = [t.get_text() for t in labels]
    objects = [o for o in layers.obstacles if o["kind"] == "object"]
    big = {str(o["id"]) for o in objects if o["area_m2"] >= LABEL_MIN_AREA_M2}
    small = {str(o["id"]) for o in objects if o["area_m2"] < LABEL_MIN_AREA_M2}
    assert len(big) == 30 and len(small) == 3
    assert set(texts) <= big and not set(texts) & small  # specks and walls carry no label
    assert len(texts) >= 20  # most of the crowded row is labelled
    boxes = [t.get_window_extent(renderer) for t in labels]
    for i, a in enumerate(boxes):
        for b in boxes[i + 1 :]:
            assert not (a.x0 < b.x1 and b.x0 < a.x1 and a.y0 < b.y1 and b.y0 < a.y1)
    ax = fig.axes[0]
    frame = ax.get_window_extent(renderer)
    title = ax.title.get_window_extent(renderer)
    for box in boxes:
        assert frame.x0 <= box.x0 and box.x1 <= frame.x1
        assert frame.y0 <= box.y0 and box.y1 <= frame.y1
        assert box.y1 <= title.y0
    # nor do they cover the objects they name
    from matplotlib.transforms import Bbox

    for o in objects:
        if str(o["id"]) in big:
            b = o["bbox"]
            obj = Bbox(ax.transData.transform([(b[0], b[1]), (b[2], b[3])]))
            for box in boxes:
                assert not (
                    obj.x0 < box.x1 and box.x0 < obj.x1 and obj.y0 < box.y1 and box.y0 < obj.y1
                )
