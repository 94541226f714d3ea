"""Never overwrite without asking: the one place every command checks, stages and commits what
it writes.

* A **file** output that exists is refused unless ``--force`` (`check_file`); the file itself is
  written through `workbench.atomic` (a temporary beside it, renamed into place), so a killed
  run leaves no half file under the final name. Temporaries of killed runs (their pid is in the
  name) are removed the next time that output is written.
* A **run directory** is built in a staging directory beside it (``.NAME.staging-ID``) and
  renamed into place when complete, manifest last (`StagedDir`, `run_directory`). The rename is
  done under an exclusive `flock` on ``.NAME.lock`` beside the directory, so two runs into one
  ``--out`` never mix: the directory is entirely one run's. An existing non-empty directory is
  refused unless ``--force`` (replace it: the old run stays readable until the new one is in
  place) or ``--resume`` (continue it: the old run is hard-linked into the staging directory
  first). ``--force`` replaces only a run of the same command (``.workbench-run`` or
  ``manifest.json`` says which): never a folder the workbench did not write, and never, say, a
  survey's scans with a drive.
* A killed run leaves only its staging directory (and its lock file); the next run into the same
  place removes it (its lock is free) and rolls back a replacement cut half way.

Standard library only.
"""

from __future__ import annotations

import argparse
import atexit
import contextlib
import errno
import fcntl
import json
import logging
import os
import re
import shutil
import socket
import sys
import time
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

from workbench.errors import WorkbenchError

__all__ = [
    "MARKER",
    "OutputExistsError",
    "StagedDir",
    "add_force_argument",
    "check_file",
    "clean_stale",
    "dir_lock",
    "final_path",
    "run_command",
    "run_directory",
    "scope",
    "staged_path",
    "unknown_file",
    "unstage",
    "unstaged_output",
]

#: the hidden file in every run directory naming the command that wrote it
MARKER = ".workbench-run"

_STAGING = ".staging-"
_OLD = ".old-"


class OutputExistsError(WorkbenchError, FileExistsError):
    """An output exists and the command was not told to replace it (one line: path and flag)."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else "output exists"


def add_force_argument(
    p: argparse.ArgumentParser, *, resume: bool = False, what: str = "the output"
) -> None:
    """``--force`` (and ``--resume`` for commands that can continue a run directory)."""
    p.add_argument(
        "--force",
        action="store_true",
        help=f"replace {what} if it exists (default: refuse)",
    )
    if resume:
        p.add_argument(
            "--resume",
            action="store_true",
            help="continue the existing run directory: keep its files, add or redo steps",
        )


# --- liveness of temporaries -------------------------------------------------------------------


def _pid_alive(pid: int) -> bool:
    if pid == os.getpid():
        return True
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    return True


_TMP_PID = re.compile(r"^\.(?P<stem>.*)\.(?P<pid>\d+)\.[^.]+\.tmp")


def clean_stale(path: str | Path) -> list[Path]:
    """Remove what killed runs left beside `path`: atomic-writer temporaries of a dead process
    (``.STEM.PID.XXXX.tmpSUFFIX``) and staging directories whose lock is free. Returns them."""
    path = Path(path)
    parent = path.parent
    removed: list[Path] = []
    if not parent.is_dir():
        return removed
    for tmp in parent.glob(f".{glob_escape(path.stem)}.*.tmp*"):
        m = _TMP_PID.match(tmp.name)
        if m and m["stem"] == path.stem and not _pid_alive(int(m["pid"])):
            with contextlib.suppress(OSError):
                tmp.unlink()
                removed.append(tmp)
    for lock in parent.glob(f".{glob_escape(path.name)}{_STAGING}*.lock"):
        fd = _try_lock(lock)
        if fd is None:
            continue  # a live run
        try:
            stage = lock.with_suffix("")
            if stage.exists():
                shutil.rmtree(stage, ignore_errors=True)
                removed.append(stage)
            lock.unlink(missing_ok=True)
        finally:
            os.close(fd)
    return removed


def glob_escape(text: str) -> str:
    return re.sub(r"([*?\[])", r"[\1]", text)


def _try_lock(path: Path) -> int | None:
    try:
        fd = os.open(path, os.O_RDWR)
    except OSError:
        return None
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        return None
    return fd


# --- checks ------------------------------------------------------------------------------------


def check_file(path: str | Path | None, *, force: bool, flag: str = "--force") -> Path | None:
    """Refuse an existing output file unless `force`; clean what killed runs left beside it.

    Raises `OutputExistsError` (an OSError: the CLI prints it as one line, exit status 2).
    """
    if path is None:
        return None
    path = Path(path)
    if path.is_dir():
        msg = f"{path}: is a directory; give a file name for this output"
        raise OutputExistsError(msg)
    if path.exists() and not force:
        msg = f"{path}: exists; pass {flag} to replace it"
        raise OutputExistsError(msg)
    clean_stale(path)
    return path


def _is_empty_dir(path: Path) -> bool:
    return path.is_dir() and not any(path.iterdir())


def run_command(path: str | Path) -> str | None:
    """The command that wrote run directory `path` (the marker the workbench wrote), or None.
    A `manifest.json` alone is not enough: anyone can write one."""
    try:
        doc = json.loads((Path(path) / MARKER).read_text())
    except (OSError, ValueError):
        return None
    if isinstance(doc, dict) and isinstance(doc.get("command"), str):
        return doc["command"]
    return None


def _listed(run_dir: Path) -> set[str]:
    """The files the manifest of `run_dir` lists (its `outputs`, relative paths)."""
    try:
        doc = json.loads((run_dir / "manifest.json").read_text())
    except (OSError, ValueError, RecursionError):
        return set()
    outputs = doc.get("outputs") if isinstance(doc, dict) else None
    return {str(k) for k in outputs} if isinstance(outputs, dict) else set()


def unknown_file(path: str | Path) -> Path | None:
    """The first file under run directory `path` that no run wrote, or None: every file must be
    a run's marker or manifest, or be listed in the manifest of a run directory it lies in (a
    bundle exported into a run lists its files in both)."""
    path = Path(path)
    runs: dict[Path, set[str]] = {}
    above = path.absolute().parent  # a bundle inside a run: the run's manifest lists its files
    while (above / MARKER).is_file():
        runs[above] = _listed(above)
        above = above.parent
    for here, dirs, files in os.walk(path.absolute()):
        dirs.sort()
        folder = Path(here)
        if MARKER in files:
            runs[folder] = _listed(folder)
        for name in sorted(files):
            f = folder / name
            if f.is_symlink() or not f.is_file():
                return f
            if folder in runs and name in (MARKER, "manifest.json"):
                continue
            if name.startswith(".") and name.endswith(".lock") and f.stat().st_size == 0:
                continue  # the flock file of a run directory inside (`dir_lock`)
            if not any(
                f.is_relative_to(run) and str(f.relative_to(run)) in listed
                for run, listed in runs.items()
            ):
                return f
    return None


def _check_dir(
    path: Path,
    command: str,
    *,
    force: bool,
    resume: bool,
    resumable: bool = False,
    late: bool = False,
) -> None:
    """Whether `command` may write run directory `path` (raises OutputExistsError if not)."""
    if path.exists() and not path.is_dir():
        msg = f"{path}: exists and is not a directory; pass another --out"
        raise OutputExistsError(msg)
    if not path.exists() or _is_empty_dir(path):
        return
    if not (force or resume):
        extra = " (or --resume to continue it)" if resumable else ""
        when = (
            "appeared while this run was working (this run's output is dropped)"
            if late
            else "exists"
        )
        msg = f"{path}: a non-empty run directory {when}; pass --force to replace it{extra}"
        raise OutputExistsError(msg)
    owner = run_command(path)
    if owner is None:
        msg = (
            f"{path}: not a workbench run directory (no {MARKER} written by the workbench); "
            "not replacing it even with --force: pass another --out"
        )
        raise OutputExistsError(msg)
    if owner != command:
        msg = (
            f"{path}: holds a `{owner}` run; `{command} --force` replaces only a `{command}` "
            "run: pass another --out"
        )
        raise OutputExistsError(msg)
    stranger = unknown_file(path) if force and not resume else None
    if stranger is not None:
        msg = (
            f"{path}: {stranger.relative_to(path.absolute())} is not a file the previous `{command}` run "
            "wrote (its manifest does not list it); not replacing the directory even with "
            "--force: move that file away or pass another --out"
        )
        raise OutputExistsError(msg)


# --- locks -------------------------------------------------------------------------------------


def _lock_path(path: Path) -> Path:
    return path.parent / f".{path.name}.lock"


@contextlib.contextmanager
def dir_lock(path: str | Path, *, shared: bool = False) -> Iterator[None]:
    """Hold the `flock` of run directory `path` (``.NAME.lock`` beside it): exclusive to replace
    or update it, shared to read several of its files as one run."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd = os.open(_lock_path(path), os.O_RDWR | os.O_CREAT, 0o666)
    try:
        fcntl.flock(fd, fcntl.LOCK_SH if shared else fcntl.LOCK_EX)
        yield
    finally:
        os.close(fd)  # releases the lock


def _fsync_dir(path: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(path, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


def _recover(path: Path) -> None:
    """Under the lock: a replacement cut between its two renames left ``.NAME.old-*`` and no
    NAME: put the old run back; other old copies are leftovers (removed)."""
    for old in sorted(path.parent.glob(f".{glob_escape(path.name)}{_OLD}*")):
        if not old.is_dir():
            continue
        if not path.exists():
            os.rename(old, path)
        else:
            shutil.rmtree(old, ignore_errors=True)


# --- staging -----------------------------------------------------------------------------------

#: staging directory -> final directory, for every staged directory of this process
_ACTIVE: dict[str, str] = {}
#: staging directory -> pid of the process that made it (a forked child never removes it)
_OWNER: dict[str, int] = {}
_SCOPES: list[list[StagedDir]] = []


def final_path(path: str | Path) -> Path:
    """`path` with every staging directory in it replaced by the directory it becomes."""
    text = str(Path(path).absolute())
    for _ in range(8):
        new = _map_text(text)
        if new == text:
            break
        text = new
    return Path(text)


def staged_path(path: str | Path) -> Path:
    """Where `path`, named by the directory a staging directory becomes, is while it stages (the
    inverse of `final_path`); `path` as it is when no staging directory becomes it."""
    text = start = str(Path(path).absolute())
    for _ in range(8):  # a run staged inside another one's staging directory: both steps
        for stage, final in sorted(_ACTIVE.items(), key=lambda kv: -len(kv[1])):
            if text == final or text.startswith(final + os.sep):
                text = stage + text[len(final) :]
                break
        else:
            break
    return Path(text) if text != start else Path(path)


def _map_text(text: str) -> str:
    for stage, final in sorted(_ACTIVE.items(), key=lambda kv: -len(kv[0])):
        if text == stage or text.startswith(stage + os.sep):
            return final + text[len(stage) :]
    return text


def unstage(value: Any) -> Any:
    """`value` (JSON-ready data) with the staging directories in its strings named by their
    final names, so a manifest written while staging names the files where they end up."""
    if not _ACTIVE:
        return value
    if isinstance(value, str):
        out = value
        for stage in sorted(_ACTIVE, key=len, reverse=True):
            if stage in out:
                out = out.replace(stage, str(final_path(stage)))
        return out
    if isinstance(value, dict):
        return {unstage(k): unstage(v) for k, v in value.items()}
    if isinstance(value, list):
        return [unstage(v) for v in value]
    return value


class _UnstagedStream:
    """A text stream that names the staging directories in what it writes by their final names."""

    def __init__(self, stream: Any) -> None:
        self.stream = stream

    def write(self, text: str) -> int:
        self.stream.write(unstage(text))
        return len(text)

    def __getattr__(self, name: str) -> Any:  # flush, isatty, fileno, encoding, …
        return getattr(self.stream, name)


@contextlib.contextmanager
def unstaged_output() -> Iterator[None]:
    """While it lasts, what this process prints on stdout and stderr (progress notes, warnings and
    the log handlers writing there included) names every staging directory by the directory it
    becomes, so a user reads final paths only (the demo's steps are given its staging directory).
    A path split across two writes is not caught; `print` and the log write a line at once."""
    out, err = sys.stdout, sys.stderr
    handlers = [
        h
        for h in logging.getLogger().handlers
        if isinstance(h, logging.StreamHandler) and (h.stream is out or h.stream is err)
    ]
    sys.stdout, sys.stderr = _UnstagedStream(out), _UnstagedStream(err)
    for h in handlers:
        h.setStream(_UnstagedStream(h.stream))
    try:
        yield
    finally:
        sys.stdout, sys.stderr = out, err
        for h in handlers:
            h.setStream(h.stream.stream)


class StagedDir:
    """A run directory being written: ``.path`` is the staging directory, ``.final`` the
    directory it becomes on `commit()`; `abort()` (or leaving the ``with`` by an exception)
    removes it. Creating one checks the target at once (fail before the work, not after).

    Parameters
    ----------
    final : the run directory (``--out``).
    command : the command writing it (recorded in ``.workbench-run``; ``--force`` replaces only
        a directory written by the same command).
    force : replace an existing run of `command`. resume : start from a copy of it (hard links).
    resumable : the command has ``--resume`` (the refusal says so).
    """

    def __init__(
        self,
        final: str | Path,
        *,
        command: str,
        force: bool = False,
        resume: bool = False,
        resumable: bool = False,
    ) -> None:
        self.given = Path(final)
        self.final = self.given.absolute()
        self.command, self.force, self.resume = command, force, resume
        self.resumable = resumable or resume
        self.final.parent.mkdir(parents=True, exist_ok=True)
        with dir_lock(self.final):  # what killed runs left: rolled back or removed
            _recover(self.final)
            clean_stale(self.final)
        _check_dir(self.final, command, force=force, resume=resume, resumable=self.resumable)
        self._lock_fd, self.path = self._make_stage()
        self.committed = False
        _ACTIVE[str(self.path)] = str(self.final)
        _OWNER[str(self.path)] = os.getpid()
        if _SCOPES:
            _SCOPES[-1].append(self)
        if resume and self.final.is_dir():
            shutil.copytree(self.final, self.path, copy_function=_link_or_copy, dirs_exist_ok=True)
        marker = {
            "command": command,
            "pid": os.getpid(),
            "host": socket.gethostname(),
            "started": time.time(),
            "resumed": bool(resume and self.final.is_dir()),
        }
        (self.path / MARKER).write_text(json.dumps(marker) + "\n")

    def _make_stage(self) -> tuple[int, Path]:
        for _ in range(100):
            ident = f"{os.getpid()}-{uuid.uuid4().hex[:8]}"
            stage = self.final.parent / f".{self.final.name}{_STAGING}{ident}"
            lock = stage.with_name(stage.name + ".lock")
            try:
                fd = os.open(lock, os.O_RDWR | os.O_CREAT | os.O_EXCL, 0o666)
            except FileExistsError:
                continue
            fcntl.flock(fd, fcntl.LOCK_EX)
            # a cleaner may have taken the fresh lock file for a dead run's before we locked it
            if os.fstat(fd).st_ino != _ino(lock):
                os.close(fd)
                continue
            stage.mkdir()
            return fd, stage
        msg = f"{self.final}: cannot create a staging directory beside it"
        raise OSError(errno.EEXIST, msg)

    def __enter__(self) -> Path:
        return self.path

    def __exit__(self, exc_type: Any, exc: Any, tb: Any) -> None:
        if exc_type is None:
            self.commit()
        else:
            self.abort()

    def final_of(self, path: str | Path) -> Path:
        """Where `path` (inside the staging directory) ends up (spelt like the --out given)."""
        return self.given / Path(path).absolute().relative_to(self.path)

    def commit(self) -> Path:
        """Rename the staging directory into place (under the lock) and return the final path.
        An existing run (allowed by --force/--resume) is renamed aside first and removed after;
        a run that appeared meanwhile without them is an `OutputExistsError` (this one is
        dropped)."""
        if self.committed:
            return self.final
        try:
            with dir_lock(self.final):
                _recover(self.final)
                exists = self.final.exists() and not _is_empty_dir(self.final)
                if exists:
                    _check_dir(
                        self.final,
                        self.command,
                        force=self.force,
                        resume=self.resume,
                        resumable=self.resumable,
                        late=True,
                    )
                    old = self.final.with_name(f".{self.final.name}{_OLD}{uuid.uuid4().hex[:8]}")
                    os.rename(self.final, old)
                    os.rename(self.path, self.final)
                    _fsync_dir(self.final.parent)
                    shutil.rmtree(old, ignore_errors=True)
                else:
                    if self.final.is_dir():
                        self.final.rmdir()
                    os.rename(self.path, self.final)
                    _fsync_dir(self.final.parent)
        except BaseException:
            self.abort()
            raise
        self.committed = True
        self._release()
        return self.final

    def abort(self) -> None:
        """Drop the staging directory (nothing appears under the final name)."""
        if self.committed:
            return
        shutil.rmtree(self.path, ignore_errors=True)
        self._release()

    def _release(self) -> None:
        _ACTIVE.pop(str(self.path), None)
        _OWNER.pop(str(self.path), None)
        if self._lock_fd is not None:
            lock = self.path.with_name(self.path.name + ".lock")
            lock.unlink(missing_ok=True)
            os.close(self._lock_fd)
            self._lock_fd = None


def _ino(path: Path) -> int:
    try:
        return os.stat(path).st_ino
    except OSError:
        return -1


def _link_or_copy(src: str, dst: str) -> None:
    try:
        os.link(src, dst)
    except OSError:
        shutil.copy2(src, dst)


@contextlib.contextmanager
def run_directory(
    final: str | Path,
    *,
    command: str,
    force: bool = False,
    resume: bool = False,
    resumable: bool = False,
) -> Iterator[Path]:
    """``with run_directory(OUT, command=...) as stage:`` write into `stage`, manifest last;
    on success it becomes OUT, on an exception it is removed."""
    staged = StagedDir(final, command=command, force=force, resume=resume, resumable=resumable)
    with staged as stage:
        yield stage


@contextlib.contextmanager
def scope() -> Iterator[None]:
    """Abort every staged directory created inside (and not committed) when the scope ends: the
    CLI runs each command in one, so a failing command leaves nothing staged behind."""
    mine: list[StagedDir] = []
    _SCOPES.append(mine)
    try:
        yield
    finally:
        _SCOPES.remove(mine)
        for staged in mine:
            staged.abort()


@atexit.register
def _abort_all() -> None:
    for stage in list(_ACTIVE):
        if _OWNER.get(stage) != os.getpid():
            continue
        shutil.rmtree(stage, ignore_errors=True)
        Path(stage + ".lock").unlink(missing_ok=True)
