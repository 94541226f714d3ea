"""The comparative study: its config, the map scores against ground truth, an end-to-end run."""

from __future__ import annotations

import json
import math
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from workbench.app.cli import main
from workbench.maps import MapLayers
from workbench.resources import CONFIG_DIR
from workbench.schema import ConfigError
from workbench.study.compare import (
    SCORE_KEYS,
    FilterSweep,
    grid_cells,
    load_compare_config,
    map_metrics,
    run_compare,
)
from workbench.study.tables import mark_pareto, pareto_front

SHIPPED = CONFIG_DIR / "experiments" / "compare.toml"

TINY = """
description = "tiny"
scenes = ["yard"]
robot_speeds = [0.25]
target_speeds = [1.0]
seconds = 1.2
seed = 7
[[artifacts]]
name = "harsh"
model = { impulse_rate = 0.01 }
[[filters]]
method = "none"
[[filters]]
method = "daf"
param = "sigma"
values = [0.01, 0.05]
[[filters]]
method = "daf"
name = "daf+v"
grid = { sigma = [0.01], v_target = [0.0, 1.0] }
fixed = { v_robot = "pose" }
"""


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "compare.toml"
    path.write_text(text)
    return path


def test_shipped_config_grid() -> None:
    config = load_compare_config(SHIPPED)
    drives, cells = grid_cells(config)
    assert len(drives) == 2 * 2 * 1  # artifact levels x robot speeds x pedestrian speeds
    n_settings = sum(len(f.settings()) for f in config.filters)
    assert len(cells) == len(drives) * n_settings
    assert len({d["seed"] for d in drives}) == len(drives)
    # seeds come from the config and the cell: the same grid again gives the same seeds
    assert [d["seed"] for d in grid_cells(config)[0]] == [d["seed"] for d in drives]
    labels = {c["label"] for c in cells}
    assert {
        "none",
        "daf sigma=0.03",
        "daf+velocity sigma=0.03 v_target=1.0",
        "daf-default",
        "sor nb_neighbors=30 std_ratio=2.0",
        "sor-dedup std_ratio=2.0",
        "cas delta_h=0.06 c_min=3",
        "cas-support neighbourhood=2 min_neighbours=6",
    } <= labels
    # every family sweeps more than one parameter value: no baseline is one design point
    families = {c["family"] for c in cells}
    assert families == {
        "none",
        "daf",
        "median",
        "temporal-median",
        "shadow",
        "speckle",
        "sor",
        "ror",
        "cas",
    }
    for family in families - {"none"}:
        swept = {c["label"] for c in cells if c["family"] == family}
        assert len(swept) >= 6, family
    assert all(c["dedup"] == (c["filter"] == "sor-dedup") for c in cells)


def test_a_grid_sweeps_every_combination() -> None:
    sweep = FilterSweep(
        "median", grid={"k": [2.0, 3.0], "sigma": [0.01, 0.02, 0.03]}, fixed={"x": 1}
    )
    settings = sweep.settings()
    assert [tuple(s["swept"].values()) for s in settings] == [
        (k, s) for k in (2.0, 3.0) for s in (0.01, 0.02, 0.03)
    ]
    assert settings[4]["params"] == {"x": 1, "k": 3.0, "sigma": 0.02}
    assert sweep.family == "median"
    assert FilterSweep("daf", name="daf+v", param="sigma", values=(0.01,)).family == "daf"
    assert FilterSweep("none").settings() == [{"swept": {}, "params": {}}]


def test_pareto_front_known_answers() -> None:
    # cost (lost) down, benefit (removed) up; (0.3, 0.8) is dominated by (0.2, 0.8)
    cost = [0.0, 0.1, 0.2, 0.3, 0.2, math.nan, 0.5]
    benefit = [0.0, 0.6, 0.8, 0.8, 0.8, 1.0, 0.99]
    assert pareto_front(cost, benefit).tolist() == [True, True, True, False, True, False, True]
    assert pareto_front([], []).tolist() == []
    rows = [
        {"family": "a", "valid_lost": 0.1, "valid_lost_obstacle": 0.2, "artefacts_removed": 0.5},
        {"family": "a", "valid_lost": 0.2, "valid_lost_obstacle": 0.1, "artefacts_removed": 0.4},
        {"family": "b", "valid_lost": 0.3, "valid_lost_obstacle": 0.3, "artefacts_removed": 0.45},
    ]
    mark_pareto(rows)
    assert [r["pareto_valid"] for r in rows] == [True, False, True]  # b alone is its own front
    assert [r["pareto_valid_all"] for r in rows] == [True, False, False]
    assert [r["pareto_obstacle"] for r in rows] == [True, True, True]
    assert [r["pareto_obstacle_all"] for r in rows] == [True, True, False]


def _static_cloud_block():
    """A still scanner seeing a wall 2 m ahead for 30 scans (every code repeats: exact copies)
    and one stray impulse."""
    from workbench.scan import ScanBlock

    n_scans, n_beams = 30, 41
    angles = np.deg2rad(np.linspace(-10, 10, n_beams))
    ranges = np.round(2.0 / np.cos(angles), 2)[None, :].repeat(n_scans, axis=0)
    labels = np.zeros(ranges.shape, np.uint8)
    ranges[10, 20], labels[10, 20] = 7.5, 2  # an impulse far behind the wall
    return ScanBlock(
        t=np.arange(n_scans) * 0.04,
        ranges=ranges,
        angles=angles,
        pan=np.zeros(n_scans),
        tilt=np.zeros(n_scans),
        labels=labels,
    )


def test_open3d_sor_drops_exact_copies_and_dedup_keeps_them() -> None:
    from workbench.filters.sor import SorParams, sor_filter
    from workbench.geometry import Mount
    from workbench.study.dedup import dedup_keep, duplicate_fraction, duplicates

    block, mount = _static_cloud_block(), Mount()
    valid = block.labels == 0
    assert duplicate_fraction(block, mount, valid) == 1.0  # every valid point repeats 29 times
    assert duplicates(np.array([[0.0, 0, 0], [1, 0, 0], [0, 0, 0]])).tolist() == [True, False, True]
    plain = sor_filter(block, mount=mount, nb_neighbors=20, std_ratio=2.0)
    # Open3D keeps a point only when its mean k-NN distance is > 0: 20 copies of it are nearer
    # than any other point, so every valid reading is dropped; the zeros still count in the
    # cloud's mean distance (not its sum), so the threshold collapses and the impulse goes too
    assert not plain.any()
    dedup = dedup_keep(block, "sor", SorParams(), mount=mount)
    assert dedup[valid].all() and not dedup[10, 20]
    with pytest.raises(ValueError, match="only sor, ror"):
        dedup_keep(block, "daf", SorParams(), mount=mount)


@pytest.mark.parametrize(
    ("edit", "match"),
    [
        ('method = "none"', r"filters\[0\]\.method: unknown filter 'nope'"),
        ("values = [0.01, 0.05]", r"filters\[1\]\.sigma: out of range: got -1\.0"),
        ("impulse_rate = 0.01", r"artifacts\[0\]\.model\.warp: unknown beam model key"),
        ('scenes = ["yard"]', r"scenes\[0\]: no scene 'atlantis'"),
        ("robot_speeds = [0.25]", r"robot_speeds\[0\]: must be in \(0, 2\] m/s, got 9\.0"),
        ('param = "sigma"', "values: param and values go together"),
        ('name = "daf+v"', "grid: give either param/values or grid, not both"),
        ("v_target = [0.0, 1.0]", r"grid\.v_target: must be a non-empty list"),
        ('method = "daf"\nname', "dedup: only sor, ror run on de-duplicated points"),
    ],
)
def test_config_errors_name_the_key(tmp_path: Path, edit: str, match: str) -> None:
    bad = {
        'method = "none"': 'method = "nope"',
        "values = [0.01, 0.05]": "values = [0.01, -1.0]",
        "impulse_rate = 0.01": "warp = 2.0",
        'scenes = ["yard"]': 'scenes = ["atlantis"]',
        "robot_speeds = [0.25]": "robot_speeds = [9.0]",
        'param = "sigma"': 'param = ""',
        'name = "daf+v"': 'name = "daf+v"\nparam = "k"\nvalues = [1]',
        "v_target = [0.0, 1.0]": "v_target = []",
        'method = "daf"\nname': 'method = "median"\ndedup = true\nname',
    }[edit]
    with pytest.raises(ConfigError, match=match):
        load_compare_config(_write(tmp_path, TINY.replace(edit, bad, 1)))


def test_two_sweeps_of_one_method_need_names(tmp_path: Path) -> None:
    text = TINY + '[[filters]]\nmethod = "daf"\n'
    with pytest.raises(ConfigError, match="two \\[\\[filters\\]\\] share a name"):
        load_compare_config(_write(tmp_path, text))
    assert load_compare_config(_write(tmp_path, text + 'name = "daf-default"\n'))


def _truth_map(scene, origin=(2.0, -2.0), shape=(120, 120), cell=0.03) -> MapLayers:
    from workbench.maps.gradient import gradient

    gt = scene.ground_truth(np.asarray(origin), cell, shape)
    inside = np.isfinite(gt.heights)
    g = gradient(np.where(inside, gt.heights, np.nan))
    return MapLayers(
        origin=np.asarray(origin),
        cell=cell,
        quantum=0.02,
        layers={
            "height": gt.heights.copy(),
            "hits": inside.astype(np.int32),
            "memory": np.where(inside, (g > 0.04) * 2, -1).astype(np.int8),
        },
    )


def test_map_metrics_of_the_truth_and_of_a_spoiled_map() -> None:
    from drivers.sim.scene import load_scene

    scene = load_scene(CONFIG_DIR / "scenes" / "yard.toml")
    perfect = _truth_map(scene)
    ok = map_metrics(perfect, scene)
    assert ok["step_recall"] == 1.0 and ok["step_precision"] == 1.0
    assert ok["false_obstacles"] == 0 and ok["height_rmse_m"] == 0.0
    assert ok["objects_seen"] >= 1 and ok["object_recall"] == 1.0
    assert ok["object_recall_strict"] == 1.0  # every true obstacle cell of every object marked
    assert ok["obstacle_regions"] >= 1 and ok["object_precision"] == 1.0
    spoiled = _truth_map(scene)
    flat = np.argwhere(spoiled.layers["memory"] == 0)
    far = flat[np.argmax(np.abs(flat - np.array(spoiled.shape) / 2).sum(axis=1))]
    spoiled.layers["memory"][tuple(far)] = 3  # an obstacle cell far from anything
    spoiled.layers["height"] += 0.01  # 1 cm too high everywhere
    bad = map_metrics(spoiled, scene)
    assert bad["false_obstacles"] == 1
    # the stray cell is one more region, and a wrong one
    assert bad["obstacle_regions"] == ok["obstacle_regions"] + 1
    assert bad["object_precision"] == pytest.approx(
        ok["obstacle_regions"] / bad["obstacle_regions"]
    )
    assert bad["height_rmse_m"] == pytest.approx(0.01)
    assert bad["step_precision"] < 1.0
    blind = _truth_map(scene)
    blind.layers["memory"][blind.layers["memory"] > 0] = 0  # nothing marked
    none = map_metrics(blind, scene)
    assert none["step_recall"] == 0.0 and none["object_recall"] == 0.0
    assert none["object_recall_strict"] == 0.0
    assert math.isnan(none["step_precision"])


class _Page(HTMLParser):
    def __init__(self) -> None:
        super().__init__()
        self.images: list[str] = []
        self.links: list[str] = []

    def handle_starttag(self, tag, attrs):
        attrs = dict(attrs)
        if tag == "img":
            self.images.append(attrs["src"])
        if tag == "a":
            self.links.append(attrs["href"])


def test_compare_end_to_end_is_reproducible(tmp_path: Path, capsys) -> None:
    cfg = _write(tmp_path, TINY)
    assert (
        main(
            ["compare", "--config", str(cfg), "--out", str(tmp_path / "a"), "--scheduler", "serial"]
        )
        == 0
    )
    printed = capsys.readouterr().out
    assert "1 drives x 5 filter settings = 5 cells (0 failed)" in printed
    a = json.loads((tmp_path / "a" / "results.json").read_text())
    run_compare(load_compare_config(cfg), tmp_path / "b", scheduler="serial", render=False)
    # a re-run reproduces every score byte for byte; the timings live apart
    for name in ("results.csv", "results.json", "cells.md"):
        assert (tmp_path / "a" / name).read_bytes() == (tmp_path / "b" / name).read_bytes(), name
    assert set(SCORE_KEYS) <= set(a["cells"][0])
    assert "readings_per_s" not in a["cells"][0]
    timings = (tmp_path / "a" / "timings.csv").read_text().splitlines()
    assert timings[0] == "id,label,readings_per_s,filter_seconds,map_seconds"
    assert timings[1].startswith("acq000,(simulation),") and len(timings) == 1 + 1 + 5
    by_label = {r["label"]: r for r in a["cells"]}
    assert by_label["none"]["valid_lost"] == 0.0 and by_label["none"]["impulse_removed"] == 0.0
    assert by_label["daf sigma=0.01"]["impulse_removed"] > 0.5
    assert by_label["daf sigma=0.01"]["valid_lost"] >= by_label["daf sigma=0.05"]["valid_lost"]
    assert by_label["daf sigma=0.01"]["latency_scans"] == 1  # the DAF's one-scan delay
    run = tmp_path / "a"
    csv_head = (run / "results.csv").read_text().splitlines()[0]
    assert csv_head.startswith("id,scene,artifacts,robot_speed,target_speed,seed,filter")
    manifest = json.loads((run / "manifest.json").read_text())
    assert manifest["seeds"] == {"acq000": grid_cells(load_compare_config(cfg))[0][0]["seed"]}
    assert by_label["daf+v sigma=0.01 v_target=1.0"]["family"] == "daf"
    assert by_label["daf+v sigma=0.01 v_target=0.0"]["param"] == "sigma,v_target"
    # the summary: artefacts removed = recall of "reject", Pareto flags per family and overall
    summary = {r["label"]: r for r in a["summary"]}
    assert summary["none"]["artefacts_removed"] == 0.0
    assert summary["none"]["pareto_valid"] and summary["none"]["pareto_valid_all"]  # loses 0
    daf = [r for r in a["summary"] if r["family"] == "daf"]
    assert any(r["pareto_valid"] for r in daf) and any(r["pareto_obstacle"] for r in daf)
    for r in daf:  # a dominated setting has a family member at least as good on both
        if not r["pareto_valid"]:
            assert any(
                o["valid_lost"] <= r["valid_lost"]
                and o["artefacts_removed"] >= r["artefacts_removed"]
                for o in daf
                if o is not r
            )
    assert "Pareto-optimal settings per family" in (run / "summary.md").read_text()
    assert sorted(p.name for p in (run / "figures").glob("*.png")) == [
        "overview.png",
        "pareto_daf.png",
        "pareto_fronts.png",
        "pareto_none.png",
        "sweep_daf.png",
        "sweep_daf_v.png",
        "sweep_none.png",
    ]
    page = _Page()
    text = (run / "report.html").read_text()
    page.feed(text)
    assert len(page.images) == 7 and all(
        s.startswith("data:image/png;base64,") for s in page.images
    )
    assert "Pareto front" in text and "pareto_fronts.png" in text
    assert all((run / link).exists() for link in page.links)
    assert {"results.csv", "cells.md", "timings.csv"} <= set(page.links)
