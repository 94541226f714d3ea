"""Seeded random layouts (a scene file's `[random]` table): the same seed the same layout,
another seed another, every placing rule kept, errors that name the file and the key."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from drivers.sim.layout import LayoutConfig, draw_layout
from drivers.sim.scene import load_scene, scene_from_mapping
from drivers.sim.spec import rect_corners
from workbench.resources import CONFIG_DIR
from workbench.schema import ConfigError

SHIPPED = ("clutter", "swell")
HEIGHTS = [0.03, 0.035, 0.05, 0.10, 0.40]


def _layout(seed: int = 0, **over) -> dict:
    table = {
        "seed": seed,
        "region": [0.5, 8.0, -2.0, 2.0],
        "path_clearance_m": 0.5,
        "gap_m": 0.4,
        "objects": [
            {"kind": "box", "heights": HEIGHTS},
            {"kind": "ditch", "height": [0.1, 0.3], "length": [1.2, 2.0], "yaw_deg": [-20, 20]},
            {"kind": "cylinder", "name": "post", "count": 2, "height": [0.5, 1.0]},
        ],
    }
    return {**table, **over}


def _scene(seed: int | None = None, **over):
    data = {"name": "t", "ground": {"extent": [-2.0, 10.0, -4.0, 4.0]}, "random": _layout(**over)}
    return scene_from_mapping(data, source="t.toml", seed=seed)


def _footprint(o) -> np.ndarray:
    if o.kind == "cylinder":
        return rect_corners(o.center, 2 * o.radius, 2 * o.radius, 0.0)
    return rect_corners(o.center, o.size[0], o.size[1], math.radians(o.yaw_deg))


def test_same_seed_same_layout_other_seed_other_layout() -> None:
    a, b, c = _scene(seed=3), _scene(seed=3), _scene(seed=4)
    assert a.objects == b.objects
    assert [o.center for o in a.objects] != [o.center for o in c.objects]
    assert _scene().objects == _scene(seed=0).objects  # the table's own seed
    assert "layout seed 4" in c.config.description


@settings(max_examples=25, deadline=None)
@given(st.integers(0, 2**31 - 1))
def test_every_layout_keeps_the_placing_rules(seed: int) -> None:
    scene = _scene(seed=seed)
    kinds = [o.kind for o in scene.objects]
    assert kinds.count("box") == len(HEIGHTS) and kinds.count("ditch") == 1
    assert kinds.count("cylinder") == 2
    assert sorted(o.size[2] for o in scene.objects if o.kind == "box") == HEIGHTS
    circles = []
    for o in scene.objects:
        c = _footprint(o)
        assert c[:, 0].min() >= 0.5 - 1e-9 and c[:, 0].max() <= 8.0 + 1e-9  # inside the region
        assert c[:, 1].min() >= -2.0 - 1e-9 and c[:, 1].max() <= 2.0 + 1e-9
        # the whole footprint on one side of the drive's line, at least the clearance from it
        assert np.all(c[:, 1] >= 0.5 - 1e-3) or np.all(c[:, 1] <= -0.5 + 1e-3)
        circles.append((*o.center, 0.5 * float(np.hypot(*(c[2] - c[0])))))
    for i, (x, y, r) in enumerate(circles):
        for a, b, q in circles[:i]:
            assert math.hypot(x - a, y - b) >= r + q + 0.4 - 2e-3  # (centres rounded to 1 mm)


def test_truth_has_every_random_object() -> None:
    scene = _scene(seed=1)
    truth = {o["name"]: o for o in scene.objects_truth()}
    ditch = next(o for o in scene.objects if o.kind == "ditch")
    assert truth[ditch.name]["height"] == pytest.approx(-ditch.size[2])  # a ditch goes down
    box = next(o for o in scene.objects if o.kind == "box" and o.size[2] == 0.40)
    gt = scene.ground_truth(np.array([box.center[0] - 0.05, box.center[1] - 0.05]), 0.1, (1, 1))
    assert gt.heights[0, 0] == pytest.approx(0.40)


def test_shipped_layouts_load_for_every_seed_and_differ() -> None:
    for name in SHIPPED:
        path = CONFIG_DIR / "scenes" / f"{name}.toml"
        layouts = [
            tuple(getattr(o, "center", None) for o in load_scene(path, seed=s).objects)
            for s in range(100)
        ]
        assert len(set(layouts)) == 100
        scene = load_scene(path, seed=7)
        kinds = {o.kind for o in scene.objects}
        assert {"box", "ditch", "step", "cylinder"} <= kinds
        boxes = [o.size[2] for o in scene.objects if o.kind == "box"]
        assert min(boxes) == pytest.approx(0.03) and max(boxes) == pytest.approx(0.40)
        assert sum(h < 0.04 for h in boxes) == 2  # two bumps below the threshold


def test_errors_name_the_file_and_the_key() -> None:
    with pytest.raises(ConfigError, match=r"t\.toml: random\.region: .*min < max"):
        _scene(region=[8.0, 0.5, -2.0, 2.0])
    with pytest.raises(ConfigError, match=r"t\.toml: random\.objects\[0\]: kind"):
        _scene(objects=[{"kind": "ramp"}])
    with pytest.raises(ConfigError, match=r"random\.objects\[0\]: height: .*lo <= hi"):
        _scene(objects=[{"kind": "box", "height": [0.4, 0.1]}])
    with pytest.raises(ConfigError, match=r"random\.objects\[0\]: count: no room"):
        _scene(objects=[{"kind": "box", "count": 200}])
    with pytest.raises(ConfigError, match=r"random: seed 3 given, but the scene has no layout"):
        scene_from_mapping({"name": "t"}, source="t.toml", seed=3)


def test_layout_seed_in_a_sim_url() -> None:
    from drivers.url import open_source

    url = "sim://configs/scenes/clutter.toml?mode=drive&seconds=0.2&scans=5&layout_seed=5"
    with open_source(url) as blocks:
        assert next(iter(blocks)).n_scans == 5
    with (
        pytest.raises(ConfigError, match=r"yard\.toml: random: seed 2 given, but .* no layout"),
        open_source("sim://configs/scenes/yard.toml?layout_seed=2"),
    ):
        pass


def test_draw_layout_is_the_scene_files_objects() -> None:
    table = _layout(seed=9)
    config = LayoutConfig(
        **{**table, "objects": tuple(table["objects"]), "region": (0.5, 8.0, -2.0, 2.0)}
    )
    drawn = draw_layout(config, "t.toml")
    assert [d["center"] for d in drawn] == [list(o.center) for o in _scene(seed=9).objects]
