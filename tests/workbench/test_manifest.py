from pathlib import Path

from workbench.io.manifest import Manifest, file_sha256, load_manifest


def test_manifest_records_outputs_with_hashes_and_merges_runs(tmp_path: Path) -> None:
    (tmp_path / "a.txt").write_text("hello")
    m = Manifest(tmp_path, "survey", seeds={"scene": 1})
    m.add_output(tmp_path / "a.txt", "text")
    m.write()
    (tmp_path / "b.txt").write_text("world")
    m2 = Manifest(tmp_path, "drive", seeds={"noise": 2})
    m2.add_output(tmp_path / "b.txt", "text")
    m2.write()
    got = load_manifest(tmp_path)
    assert set(got["outputs"]) == {"a.txt", "b.txt"}
    assert got["outputs"]["a.txt"]["sha256"] == file_sha256(tmp_path / "a.txt")
    assert got["seeds"] == {"scene": 1, "noise": 2}
    # the run keeps the command that made it; later ones are history, their settings nested
    assert got["command"] == "survey" and got["history"][0]["command"] == "drive"
    m3 = Manifest(tmp_path, "render", config={"color": "height"})
    m3.write()
    got = load_manifest(tmp_path)
    assert got["config"]["render"] == {"color": "height"} and "color" not in got["config"]
    assert [h["command"] for h in got["history"]] == ["drive", "render"]


def test_jsonable_gives_standard_json() -> None:
    import json

    import numpy as np

    from workbench.io.manifest import jsonable

    value = {1: np.float32(0.5), "a": (np.int64(3), float("nan")), "b": np.array([1.0, np.inf])}
    assert jsonable(value) == {"1": 0.5, "a": [3, None], "b": [1.0, None]}
    json.dumps(jsonable(value), allow_nan=False)
