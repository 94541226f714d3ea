"""Nav2: the map_server maps checked against map_server's own rule (loadMapFromFile,
re-implemented here from nav2_map_server/src/map_io.cpp, PyYAML + the PGM bytes)."""

from __future__ import annotations

import numpy as np
import pytest
import yaml

from tests.workbench.conftest import CELL, N_X, N_Y, ORIGIN
from workbench.io import export
from workbench.io.nav2 import Nav2Error, read_nav2, write_nav2


def _parse_pgm(data: bytes) -> np.ndarray:
    """Binary PGM (P5) → (rows, cols) uint8, written out by hand (comments allowed)."""
    assert data[:2] == b"P5"
    fields, i = [], 2
    while len(fields) < 3:
        if data[i : i + 1] == b"#":
            i = data.index(b"\n", i) + 1
        elif data[i : i + 1].isspace():
            i += 1
        else:
            j = i
            while not data[j : j + 1].isspace():
                j += 1
            fields.append(int(data[i:j]))
            i = j
    width, height, maxval = fields
    assert maxval == 255
    return np.frombuffer(data[i + 1 :], np.uint8).reshape(height, width)


def _map_server(doc: dict, pixels: np.ndarray, alpha: np.ndarray | None = None) -> np.ndarray:
    """map_server loadMapFromFile, cell by cell as the C++ loop does; returns msg.data as
    (height, width) with row 0 = the bottom of the map (data[width * (height - y - 1) + x])."""
    height, width = pixels.shape
    data = np.zeros(width * height, np.int8)
    for y in range(height):
        for x in range(width):
            shade = pixels[y, x] / 255.0
            occ = shade if doc["negate"] else 1.0 - shade
            mode = doc.get("mode", "trinary")
            if mode == "trinary":
                if doc["occupied_thresh"] < occ:
                    cell = 100
                elif occ < doc["free_thresh"]:
                    cell = 0
                else:
                    cell = -1
            elif mode == "scale":
                if alpha is not None and alpha[y, x] != 255:
                    cell = -1
                elif doc["occupied_thresh"] < occ:
                    cell = 100
                elif occ < doc["free_thresh"]:
                    cell = 0
                else:
                    cell = int(
                        np.rint(
                            (occ - doc["free_thresh"])
                            / (doc["occupied_thresh"] - doc["free_thresh"])
                            * 100
                        )
                    )
            else:  # raw
                value = round(shade * 255)
                cell = value if 0 <= value <= 100 else -1
            data[width * (height - y - 1) + x] = cell
    return data.reshape(height, width)


def test_trinary_map_gives_back_the_obstacle_memory(tmp_path, layers) -> None:
    out = export(layers, tmp_path / "map.yaml")
    assert [p.name for p in out.paths] == ["map.yaml", "map.pgm"]
    doc = yaml.safe_load((tmp_path / "map.yaml").read_text())
    assert doc["image"] == "map.pgm" and doc["mode"] == "trinary" and doc["negate"] == 0
    assert doc["resolution"] == CELL
    assert doc["origin"] == [ORIGIN[0], ORIGIN[1], 0.0]
    pixels = _parse_pgm((tmp_path / doc["image"]).read_bytes())
    assert pixels.shape == (N_Y, N_X)
    assert set(np.unique(pixels).tolist()) == {0, 205, 254}
    grid = _map_server(doc, pixels)  # grid[j, i]: j along y from the bottom, i along x
    memory = layers.layers["memory"]
    expected = np.where(memory >= 1, 100, np.where(memory == 0, 0, -1)).T
    np.testing.assert_array_equal(grid, expected)
    # the origin is the lower-left corner: grid cell (i, j) centre is origin + (i + ½, j + ½)·res
    xc, yc = layers.cell_centres()
    for m, n in [(5, 4), (23, 11), (33, 20)]:
        i = int((xc[m] - doc["origin"][0]) / doc["resolution"])
        j = int((yc[n] - doc["origin"][1]) / doc["resolution"])
        assert (i, j) == (m, n) and grid[j, i] == 100
    occupancy, _ = read_nav2(tmp_path / "map.yaml")
    np.testing.assert_array_equal(occupancy, expected.T)


def test_usual_free_thresh_reads_unknown_as_free_and_is_refused(tmp_path, layers) -> None:
    with pytest.raises(
        Nav2Error, match=r"make map_server read pixel 205 as 0, not -1 \(mode trinary\)"
    ):
        write_nav2(tmp_path / "m.yaml", layers, free_thresh=0.25)
    assert not (tmp_path / "m.yaml").exists()


def test_raw_map_carries_the_memory_count(tmp_path, layers) -> None:
    out = export(layers, tmp_path / "raw.yaml", fmt="nav2-raw")
    doc = yaml.safe_load(out.paths[0].read_text())
    assert doc["mode"] == "raw"
    grid = _map_server(doc, _parse_pgm(out.paths[1].read_bytes()))
    memory = layers.layers["memory"].T.astype(int)
    expected = np.where(memory < 0, -1, np.rint(100 * memory / 9))
    np.testing.assert_array_equal(grid, expected)
    assert out.info["occupancy_per_count"] == pytest.approx(100 / 9)


def test_scale_map_has_alpha_for_unknown(tmp_path, layers) -> None:
    from PIL import Image

    out = export(layers, tmp_path / "scale.yaml", fmt="nav2-scale")
    doc = yaml.safe_load(out.paths[0].read_text())
    assert doc["mode"] == "scale" and out.paths[1].suffix == ".png"
    with Image.open(out.paths[1]) as img:
        rgba = np.asarray(img.convert("RGBA"))
    grid = _map_server(doc, rgba[..., :3].mean(axis=2), rgba[..., 3])
    memory = layers.layers["memory"].T.astype(int)
    np.testing.assert_array_equal(grid, np.where(memory < 0, -1, np.rint(100 * memory / 9)))


def test_nav2_needs_a_memory_layer(tmp_path, layers) -> None:
    del layers.layers["memory"]
    with pytest.raises(Nav2Error, match=r"has no 'memory' layer"):
        write_nav2(tmp_path / "m.yaml", layers)


def test_nav2_writes_the_avoidance_layer_by_default_and_the_memory_on_request(
    tmp_path, layers
) -> None:
    memory = layers.layers["memory"]
    avoidance = memory.copy()
    avoidance[(memory == 0) & (np.arange(memory.shape[0])[:, None] % 3 == 0)] = 1  # closed
    layers.layers["avoidance"] = avoidance
    out = export(layers, tmp_path / "map.yaml")
    assert out.info["layer"] == "avoidance"
    assert "segmentation for avoidance" in (tmp_path / "map.yaml").read_text()
    occupancy, _ = read_nav2(tmp_path / "map.yaml")
    want = np.where(avoidance >= 1, 100, np.where(avoidance == 0, 0, -1))
    np.testing.assert_array_equal(occupancy, want)
    raw = export(layers, tmp_path / "raw.yaml", layer="memory")
    assert raw.info["layer"] == "memory"
    occupancy, _ = read_nav2(tmp_path / "raw.yaml")
    np.testing.assert_array_equal(
        occupancy, np.where(memory >= 1, 100, np.where(memory == 0, 0, -1))
    )
    with pytest.raises(Nav2Error, match=r"no 'height' layer to write"):
        write_nav2(tmp_path / "h.yaml", layers, layer="height")
    del layers.layers["avoidance"]
    with pytest.raises(Nav2Error, match=r"no 'avoidance' layer"):
        write_nav2(tmp_path / "a.yaml", layers, layer="avoidance")
