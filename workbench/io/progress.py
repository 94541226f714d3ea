"""Progress for people: bars on a terminal, a line per step in a log, nothing with `--quiet`.

Every command that works for more than a couple of seconds says so through this module:

- `bar(...)` is a tqdm bar on standard error when it is a terminal; when standard error is a
  file or a pipe (CI, `2> log`) there is no bar, so logs do not fill with carriage returns.
- `note(text)` prints one line on standard error (a step of a report, an export, a render),
  on a terminal and in a log alike.
- `workbench --quiet` (or `set_quiet(True)`) silences both; results still go to standard output.
"""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable, Iterator
from contextlib import contextmanager
from typing import Any

__all__ = ["bar", "is_quiet", "note", "set_quiet", "step"]

_QUIET = False


def set_quiet(quiet: bool) -> None:
    """Silence (or restore) every bar and note of this process."""
    global _QUIET
    _QUIET = bool(quiet)


def is_quiet() -> bool:
    return _QUIET


def _terminal() -> bool:
    try:
        return sys.stderr.isatty()
    except (AttributeError, ValueError):  # replaced or closed stderr
        return False


def bar(iterable: Iterable[Any] | None = None, **kwargs: Any) -> Any:
    """A `tqdm` bar on stderr, disabled when quiet or when stderr is not a terminal.

    Takes tqdm's arguments (``total``, ``desc``, ``unit``, ``leave`` …); ``disable=True`` in
    `kwargs` also disables it.
    """
    from tqdm import tqdm

    kwargs.setdefault("file", sys.stderr)
    kwargs["disable"] = bool(kwargs.get("disable")) or _QUIET or not _terminal()
    return tqdm(iterable, **kwargs)


def note(text: str) -> None:
    """One line of progress on stderr (unless quiet)."""
    if not _QUIET:
        print(text, file=sys.stderr, flush=True)


@contextmanager
def step(text: str) -> Iterator[None]:
    """Announce a step (``text …``) and, when it ends, how long it took (``text: 2.3 s``)."""
    note(f"{text} …")
    start = time.monotonic()
    yield
    note(f"{text}: {time.monotonic() - start:.1f} s")
