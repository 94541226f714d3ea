"""Never overwrite without asking (issue 17, item 1): every command refuses an existing output
unless --force; run directories are staged beside --out and renamed into place under a lock, so
two runs into one --out never mix, and a killed run leaves nothing under the final name."""

from __future__ import annotations

import json
import logging
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import numpy as np
import pytest

from tests.conftest import REPO, make_block
from tests.workbench.maps.synth import drive_log
from tests.workbench.maps.test_pipeline import BOXES
from workbench.app.cli import main
from workbench.io import write_ply
from workbench.io.manifest import file_sha256
from workbench.io.rundirs import (
    MARKER,
    OutputExistsError,
    StagedDir,
    check_file,
    final_path,
    run_directory,
    staged_path,
    unstaged_output,
)
from workbench.rangelog import save_range_log


@pytest.fixture(scope="module")
def log(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("inputs") / "drive.npz"
    return save_range_log(path, drive_log(n_scans=60, boxes=BOXES, noise=0.002, seed=2))


def _refused(argv: list[str], path: Path, capsys: pytest.CaptureFixture[str]) -> str:
    """The command exits 2 with one line naming `path` and --force; `path` is untouched."""
    before = path.read_bytes() if path.is_file() else sorted(p.name for p in path.iterdir())
    capsys.readouterr()
    assert main(argv) == 2
    err = capsys.readouterr().err.strip()
    assert err.count("\n") == 0, err
    assert str(path) in err and "--force" in err, err
    after = path.read_bytes() if path.is_file() else sorted(p.name for p in path.iterdir())
    assert after == before
    return err


def _sentinel(path: Path) -> Path:
    path.write_bytes(b"precious\n")
    return path


def test_every_file_command_refuses_an_existing_output(log, tmp_path, capsys) -> None:
    block = make_block(n_scans=40, n_beams=181, seed=3)
    static = save_range_log(
        tmp_path / "static.npz", block.replace(pan=0 * block.pan, tilt=0 * block.tilt)
    )
    cloud = tmp_path / "cloud.ply"
    assert main(["convert", str(log), "--out", str(cloud)]) == 0
    carmen = tmp_path / "a.log"
    carmen.write_text("FLASER 181 " + " ".join(["2.0"] * 181) + " 0 0 0 0 0 0 1.0 host 1.0\n")
    cases = {
        "convert": ["convert", str(log), "--out", "{}"],
        "filter": ["filter", "-m", "none", "-i", str(log), "-o", "{}"],
        "calibrate": ["calibrate", "-i", str(static), "-o", "{}"],
        "export": ["export", str(cloud), "--out", "{}"],
        "render": ["render", str(cloud), "--out", "{}", "--size", "64x48"],
        "import": ["import", "-f", "carmen", str(carmen), "--out", "{}"],
        "report": ["report", str(tmp_path), "--out", "{}"],
    }
    suffix = {"calibrate": ".toml", "export": ".pcd", "render": ".png", "report": ".html"}
    for name, argv in cases.items():
        target = _sentinel(tmp_path / f"{name}-out{suffix.get(name, '.npz')}")
        argv = [a.replace("{}", str(target)) for a in argv]
        _refused(argv, target, capsys)
        assert target.read_bytes() == b"precious\n", name


def test_force_replaces_a_file_and_a_killed_writers_temporary_is_cleaned(log, tmp_path) -> None:
    out = _sentinel(tmp_path / "cloud.ply")
    dead = subprocess.Popen([sys.executable, "-c", "pass"])
    dead.wait()
    stale = tmp_path / f".cloud.{dead.pid}.abcd1234.tmp.ply"  # what a kill -9 mid-write leaves
    stale.write_bytes(b"half")
    mine = tmp_path / f".cloud.{os.getpid()}.efgh5678.tmp.ply"  # a live writer's: kept
    mine.write_bytes(b"live")
    assert main(["convert", str(log), "--out", str(out), "--force"]) == 0
    assert out.read_bytes().startswith(b"ply\n")
    assert not stale.exists() and mine.exists()


def test_replay_and_record_refuse_an_existing_file(log, tmp_path, capsys) -> None:
    rec = _sentinel(tmp_path / "old.mcap")
    _refused(["record", "--port", f"npz://{log}", "--out", str(rec), "--count", "3"], rec, capsys)
    npz = _sentinel(tmp_path / "scans.npz")
    _refused(["replay", str(rec), "--out", str(npz)], npz, capsys)


def test_map_refuses_a_run_directory_and_force_replaces_it_whole(log, tmp_path, capsys) -> None:
    out = tmp_path / "run"
    assert main(["map", "-i", str(log), "-o", str(out), "--filter", "none"]) == 0
    old = file_sha256(out / "map.npz")
    _refused(["map", "-i", str(log), "-o", str(out), "--filter", "none"], out, capsys)
    (out / "maps").mkdir()
    (out / "maps" / "extra.txt").write_text("not from the old run\n")
    # a file the old run's manifest does not list: refused even with --force, naming it
    line = _refused(
        ["map", "-i", str(log), "-o", str(out), "--filter", "none", "--force"], out, capsys
    )
    assert "maps/extra.txt" in line
    assert (out / "maps" / "extra.txt").exists() and file_sha256(out / "map.npz") == old
    (out / "maps" / "extra.txt").unlink()
    (out / "maps").rmdir()
    (out / "obstacles.json").unlink()  # a file of the old run missing is fine
    assert main(["map", "-i", str(log), "-o", str(out), "--filter", "none", "--force"]) == 0
    # replaced as a whole
    assert sorted(p.name for p in out.iterdir()) == [
        MARKER,
        "manifest.json",
        "map.npz",
        "obstacles.json",
    ]
    assert [p.name for p in tmp_path.iterdir() if p.name.startswith(".run.")] == [".run.lock"]


def test_force_never_replaces_another_commands_run_or_a_foreign_folder(
    log, tmp_path, capsys
) -> None:
    survey = tmp_path / "survey"
    plan = tmp_path / "plan.toml"
    plan.write_text(
        "azimuth_min_deg = -10.0\nazimuth_max_deg = 10.0\ntilt_min_deg = -5.0\ntilt_max_deg = 0.0\n"
    )
    argv = ["--scene", "configs/scenes/room.toml", "--via", "inprocess", "--out", str(survey)]
    assert main(["survey", "--plan", str(plan), *argv]) == 0
    scans = file_sha256(survey / "scans.npz")
    for flags in ([], ["--force"]):
        _refused(["drive", "--seconds", "0.5", "--no-map", *argv, *flags], survey, capsys)
    assert file_sha256(survey / "scans.npz") == scans  # the survey's scans stay
    home = tmp_path / "home"
    home.mkdir()
    (home / "thesis.tex").write_text("years of work\n")
    _refused(["map", "-i", str(log), "-o", str(home), "--force"], home, capsys)
    assert (home / "thesis.tex").read_text() == "years of work\n"


@pytest.mark.parametrize("planted", ["manifest", "manifest and marker"])
def test_force_keeps_a_folder_with_a_planted_manifest(log, tmp_path, capsys, planted) -> None:
    """Issue 26: any manifest.json with a "command" key was trusted and the folder removed. A
    planted manifest (and even a marker) does not make thesis.tex a file a run wrote."""
    p = tmp_path / "p"
    p.mkdir()
    (p / "thesis.tex").write_text("years of work\n")
    (p / "manifest.json").write_text('{"command": "map", "outputs": {"map.npz": {}}}')
    if planted == "manifest and marker":
        (p / MARKER).write_text('{"command": "map"}')
    run = tmp_path / "run"
    assert main(["map", "-i", str(log), "-o", str(run), "--filter", "none"]) == 0
    for argv in (
        ["map", "-i", str(log), "-o", str(p), "--filter", "none", "--force"],
        ["export", str(run), "--format", "all", "--out", str(p), "--force"],
    ):
        line = _refused(argv, p, capsys)
        # no marker: not a run directory; a marker: thesis.tex named (or another command's run)
        why = "thesis.tex" if planted != "manifest" and argv[0] == "map" else MARKER
        assert why in line or (argv[0] == "export" and "holds a `map` run" in line), line
        assert (p / "thesis.tex").read_text() == "years of work\n"


def test_the_demo_prints_final_paths_only(tmp_path, capsys, monkeypatch) -> None:
    """The steps write into the staging directory beside DIR; what the user reads names DIR."""
    monkeypatch.setenv("WORKBENCH_RENDERER", "matplotlib")  # fast and the same everywhere
    out = tmp_path / "demo"
    steps = ["--steps", "survey,drive,filter,map,report"]
    capsys.readouterr()
    assert main(["demo", "--quick", "--via", "inprocess", "--out", str(out), *steps]) == 0
    printed = capsys.readouterr()
    assert ".staging-" not in printed.out + printed.err
    assert f"report: {out / 'report.html'}\n" in printed.out  # the report step
    assert f"report: {out / 'report.html'} (" in printed.err  # the report's own last note
    assert f"{out / 'drive' / 'filtered-daf.npz'}: daf kept" in printed.out  # a command's line
    page = (out / "report.html").read_text()
    assert ".staging-" not in page and f'<p class="muted">{out}</p>' in page  # its title too
    # the map's truth is found where it is while the demo stages, and named where it ends up
    assert '<span class="muted">(demo/drive/ground_truth.npz)</span>' in page
    assert "no ground truth on disk" not in page


def test_unstaged_output_names_the_final_directory(tmp_path, capsys) -> None:
    stage = StagedDir(tmp_path / "run", command="test")
    handler = logging.StreamHandler(sys.stderr)
    logging.getLogger().addHandler(handler)
    try:
        with unstaged_output():
            print(stage.path / "a.npz")
            print(f"{stage.path}/b", file=sys.stderr)
            logging.getLogger("workbench.test").warning("wrote %s", stage.path / "c")
        print(stage.path)  # after it: as it is
    finally:
        logging.getLogger().removeHandler(handler)
        stage.abort()
    final = tmp_path / "run"
    printed = capsys.readouterr()
    assert printed.out == f"{final / 'a.npz'}\n{stage.path}\n"
    assert printed.err == f"{final}/b\nwrote {final / 'c'}\n"
    assert handler.stream is sys.stderr  # the log handler writes where it did before


def test_staged_path_is_the_inverse_of_final_path(tmp_path) -> None:
    outer = StagedDir(tmp_path / "demo", command="test")
    inner = StagedDir(outer.path / "map", command="test")  # a step's run inside the demo's
    try:
        final = tmp_path / "demo" / "map" / "map.npz"
        assert staged_path(final) == inner.path / "map.npz"
        assert final_path(staged_path(final)) == final
        assert staged_path(tmp_path / "demo") == outer.path
        assert staged_path("elsewhere/x.npz") == Path("elsewhere/x.npz")  # as it is
    finally:
        inner.abort()
        outer.abort()
    assert staged_path(final) == final  # nothing stages any more


def test_demo_refuses_then_force_or_resume(tmp_path, capsys) -> None:
    out = tmp_path / "demo"
    argv = ["demo", "--quick", "--via", "inprocess", "--out", str(out), "--steps", "drive"]
    assert main(argv) == 0
    scans = file_sha256(out / "drive" / "scans.npz")
    _refused(argv, out, capsys)
    # --resume: the drive stays, the filter step is added
    assert main([*argv[:-1], "filter", "--resume"]) == 0
    assert file_sha256(out / "drive" / "scans.npz") == scans
    assert (out / "drive" / "filtered-daf.npz").exists()
    manifest = json.loads((out / "manifest.json").read_text())
    assert {"drive", "filter"} <= set(manifest["results"])
    assert ".staging-" not in json.dumps(manifest)  # paths name the final directory
    # --force: a fresh demo replaces the old one when it is complete (what `make demo` does)
    assert main([*argv, "--force"]) == 0
    assert not (out / "drive" / "filtered-daf.npz").exists()
    assert [p.name for p in tmp_path.iterdir() if ".staging-" in p.name] == []


# --- staging, locks, kill -9 ---------------------------------------------------------------------

_STAGE_AND_HANG = textwrap.dedent(
    """
    import sys, time
    from workbench.io.rundirs import StagedDir
    stage = StagedDir(sys.argv[1], command="map", force=True)
    (stage.path / "map.npz").write_bytes(b"half a run")
    print(stage.path, flush=True)
    time.sleep(60)
    """
)


def _python(code: str, *args: str) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    return subprocess.Popen(
        [sys.executable, "-c", code, *args], stdout=subprocess.PIPE, text=True, env=env
    )


def test_a_killed_run_leaves_nothing_under_the_final_name_and_is_cleaned_next_time(
    tmp_path,
) -> None:
    out = tmp_path / "run"
    proc = _python(_STAGE_AND_HANG, str(out))
    stage = Path(proc.stdout.readline().strip())
    assert stage.parent == tmp_path and (stage / "map.npz").exists()
    # a live run's staging directory is not touched by another run
    with run_directory(tmp_path / "run", command="map") as other:
        (other / "manifest.json").write_text("{}")
    assert stage.exists()
    proc.send_signal(signal.SIGKILL)
    proc.wait()
    assert (out / "manifest.json").exists() and not (out / "map.npz").exists()
    with run_directory(out, command="map", force=True) as again:
        (again / "manifest.json").write_text("{}")
    assert not stage.exists() and not Path(f"{stage}.lock").exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == [".run.lock", "run"]


def test_a_replacement_cut_between_its_renames_is_rolled_back(tmp_path) -> None:
    out = tmp_path / "run"
    with run_directory(out, command="map") as stage:
        (stage / "manifest.json").write_text('{"command": "map", "n": 1}')
    os.rename(out, tmp_path / ".run.old-deadbeef")  # killed after the first rename
    assert not out.exists()
    with pytest.raises(OutputExistsError, match="--force"):
        StagedDir(out, command="map")  # the old run is back, so it is refused again
    assert json.loads((out / "manifest.json").read_text())["n"] == 1


def test_an_exception_drops_the_staging_directory(tmp_path) -> None:
    out = tmp_path / "run"
    with pytest.raises(RuntimeError), run_directory(out, command="map") as stage:
        (stage / "map.npz").write_bytes(b"x")
        raise RuntimeError
    assert sorted(p.name for p in tmp_path.iterdir()) == [".run.lock"]


def test_check_file_names_the_path_and_the_flag(tmp_path) -> None:
    path = _sentinel(tmp_path / "x.ply")
    with pytest.raises(OutputExistsError) as err:
        check_file(path, force=False)
    assert str(err.value) == f"{path}: exists; pass --force to replace it"
    assert check_file(path, force=True) == path
    with pytest.raises(OutputExistsError, match="is a directory"):
        check_file(tmp_path, force=True)


def _run_map(log: Path, out: Path) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    argv = [sys.executable, "-m", "workbench.app.cli", "-q", "map", "-i", str(log), "-o", str(out)]
    return subprocess.Popen(
        [*argv, "--filter", "none", "--force"],
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
    )


def _entirely_one_run(out: Path, sources: set[str]) -> str:
    """The run directory is one run's: every hash in its manifest matches, and the map, the
    obstacle list and the manifest name the same input."""
    from workbench.io.mapfile import load_map

    manifest = json.loads((out / "manifest.json").read_text())
    assert set(manifest["outputs"]) == {"map.npz", "obstacles.json"}
    for rel, info in manifest["outputs"].items():
        assert file_sha256(out / rel) == info["sha256"], rel
    source = manifest["inputs"]["source"]
    assert source in sources
    assert load_map(out / "map.npz").meta["input"] == source
    assert json.loads((out / MARKER).read_text())["command"] == "map"
    return source


def _kill_while_staging(proc: subprocess.Popen, out: Path, after: float) -> bool:
    """SIGKILL `proc` `after` s once its staging directory beside `out` exists (it is writing
    the run); False if it ended first."""
    pattern = f".{out.name}.staging-{proc.pid}-*"
    deadline = time.monotonic() + 120
    while proc.poll() is None and not any(out.parent.glob(pattern)):
        if time.monotonic() > deadline:
            return False
        time.sleep(0.005)
    time.sleep(after)
    if proc.poll() is not None:
        return False
    proc.send_signal(signal.SIGKILL)
    return True


def test_two_map_runs_into_one_out_one_killed_never_mix(tmp_path) -> None:
    """Two `map` runs race for one --out; the second is killed at a random moment while it
    writes its staging directory (3 rounds), then both complete (last round): the directory is
    always entirely one run's, and a later run cleans what the killed ones left."""
    a = save_range_log(tmp_path / "a.npz", drive_log(n_scans=120, boxes=BOXES, seed=2))
    b = save_range_log(tmp_path / "b.npz", drive_log(n_scans=120, boxes=BOXES[:1], seed=5))
    out = tmp_path / "run"
    rng = np.random.default_rng(17)
    seen, killed = set(), 0
    for after in (*rng.uniform(0.0, 0.3, 3), None):
        first, second = _run_map(a, out), _run_map(b, out)
        if after is not None:
            _kill_while_staging(second, out, after)
        assert first.wait(timeout=300) == 0, first.stderr.read()
        killed += second.wait(timeout=300) == -signal.SIGKILL
        seen.add(_entirely_one_run(out, {str(a), str(b)}))
    # both runs completed in the last round (the later commit wins, whole)
    assert second.returncode == 0 and killed >= 1
    # a third run cleans what the killed runs left
    assert main(["map", "-i", str(a), "-o", str(out), "--filter", "none", "--force"]) == 0
    assert [p.name for p in tmp_path.iterdir() if ".staging-" in p.name] == []
    assert seen <= {str(a), str(b)}


def test_staged_paths_in_the_manifest_name_the_final_directory(log, tmp_path) -> None:
    out = tmp_path / "bundle"
    run = tmp_path / "maprun"
    assert main(["map", "-i", str(log), "-o", str(run), "--filter", "none"]) == 0
    assert main(["export", str(run), "--format", "all", "--out", str(out)]) == 0
    manifest = json.loads((out / "manifest.json").read_text())
    assert ".staging-" not in json.dumps(manifest)
    for rel, info in manifest["outputs"].items():
        assert file_sha256(out / rel) == info["sha256"]
    # inside the run: the bundle folder first, then the run's own manifest lists its files
    assert main(["export", str(run), "--format", "all", "--out", str(run / "exports")]) == 0
    doc = json.loads((run / "manifest.json").read_text())
    assert "exports/obstacles.json" in doc["outputs"]
    assert main(["export", str(run), "--format", "all", "--out", str(run / "exports")]) == 2
    assert main(["export", str(run), "-f", "all", "-o", str(run / "exports"), "--force"]) == 0


def test_write_ply_temporaries_carry_the_pid(tmp_path) -> None:
    from workbench.atomic import atomic_path

    with atomic_path(tmp_path / "a.ply") as tmp:
        assert f".a.{os.getpid()}." in tmp.name
        write_ply(tmp, {"x": np.zeros(2), "y": np.zeros(2), "z": np.zeros(2)})
