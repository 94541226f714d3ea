"""Progress: bars only on a terminal, one line per long step in a log, nothing with --quiet."""

from __future__ import annotations

import io
import sys

import pytest

from workbench.app.cli import main
from workbench.io import progress


class _Terminal(io.StringIO):
    def isatty(self) -> bool:
        return True


@pytest.fixture(autouse=True)
def _restore_quiet():
    yield
    progress.set_quiet(False)


def test_no_bar_when_stderr_is_not_a_terminal(monkeypatch) -> None:
    log = io.StringIO()
    monkeypatch.setattr(sys, "stderr", log)
    assert list(progress.bar(range(50), desc="map", unit="scan")) == list(range(50))
    assert log.getvalue() == ""
    progress.note("report: 3 sections")
    assert log.getvalue() == "report: 3 sections\n"


def test_a_bar_on_a_terminal_and_none_when_quiet(monkeypatch) -> None:
    tty = _Terminal()
    monkeypatch.setattr(sys, "stderr", tty)
    for _ in progress.bar(range(5), desc="map", unit="scan"):
        pass
    assert "map: 100%" in tty.getvalue() and "5/5" in tty.getvalue()
    tty.seek(0), tty.truncate()
    progress.set_quiet(True)
    for _ in progress.bar(range(5), desc="map"):
        pass
    progress.note("not shown")
    with progress.step("export"):
        pass
    assert tty.getvalue() == ""


def test_step_says_what_and_how_long(capsys) -> None:
    with progress.step("render: the map of m.npz -> m.png"):
        pass
    err = capsys.readouterr().err.splitlines()
    assert err[0] == "render: the map of m.npz -> m.png …"
    assert err[1].startswith("render: the map of m.npz -> m.png: ") and err[1].endswith(" s")


def test_quiet_is_a_global_option(tmp_path, capsys) -> None:
    from tests.conftest import make_block
    from workbench.rangelog import save_range_log

    log = save_range_log(tmp_path / "scans.npz", make_block(4, 31, seed=1, full=True))
    argv = [
        "export",
        str(log),
        "--out",
        str(tmp_path / "c.ply"),
        "--force",
    ]  # the second run replaces
    assert main(argv) == 0
    loud = capsys.readouterr()
    assert "export: ply -> " in loud.err and "c.ply" in loud.out
    assert main(["--quiet", *argv]) == 0
    quiet = capsys.readouterr()
    assert quiet.err == "" and "c.ply" in quiet.out
    assert not progress.is_quiet()  # for this command only


def test_a_command_run_by_a_quiet_command_stays_quiet(tmp_path, capsys, monkeypatch) -> None:
    from tests.conftest import make_block
    from workbench.app.commands import export as export_command
    from workbench.rangelog import save_range_log

    log = save_range_log(tmp_path / "scans.npz", make_block(4, 31, seed=1, full=True))
    inner = ["export", str(log), "--out", str(tmp_path / "c.ply")]
    real = export_command.run

    def outer(args):  # like the demo: a command that runs `workbench export` as a step
        return main(inner) if args.list else real(args)

    monkeypatch.setattr(export_command, "run", outer)
    assert main(["--quiet", "export", "--list"]) == 0
    assert capsys.readouterr().err == ""
