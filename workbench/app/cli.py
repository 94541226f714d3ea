"""The `workbench` command: one entry point, one subcommand per module in `workbench.app.commands`.

Each command module defines `register(subparsers)` (argparse only, cheap) and does its heavy
imports inside the function it runs, so `workbench --help` stays fast. A command appears when
its module exists: nothing here is a placeholder.
"""

from __future__ import annotations

import argparse
import importlib
import logging
import pkgutil
import sys
from collections.abc import Sequence
from typing import Any

import workbench
from workbench.app import commands
from workbench.errors import WorkbenchError

__all__ = ["build_parser", "main"]

REPORT = "the command line, the traceback above and `workbench --version`"


class _StoreOnce(argparse._StoreAction):
    """argparse's ``store`` that refuses a second value: an option given twice is an error, never
    the last one silently kept (options that take several use ``action="append"``)."""

    def __call__(self, parser, namespace, values, option_string=None):  # type: ignore[no-untyped-def]
        if option_string is not None:
            seen = namespace.__dict__.setdefault("_options_given", set())
            if self.dest in seen:
                parser.error(f"{option_string}: given more than once (it takes one value)")
            seen.add(self.dest)
        super().__call__(parser, namespace, values, option_string)


class _Parser(argparse.ArgumentParser):
    """An ArgumentParser whose plain options take one value once (`_StoreOnce`); its
    subcommands' parsers are of the same class."""

    def __init__(self, *args, **kwargs) -> None:  # type: ignore[no-untyped-def]
        super().__init__(*args, **kwargs)
        self.register("action", None, _StoreOnce)
        self.register("action", "store", _StoreOnce)


def build_parser() -> argparse.ArgumentParser:
    parser = _Parser(
        prog="workbench",
        description="Point-cloud workbench for a SICK LMS291 on a pan/tilt turret.",
    )
    parser.add_argument("--version", action="version", version=f"workbench {workbench.__version__}")
    parser.add_argument("-v", "--verbose", action="count", default=0, help="more log output")
    parser.add_argument(
        "--debug",
        action="store_true",
        help="on an error, print the whole chain of causes with their tracebacks",
    )
    parser.add_argument(
        "-q",
        "--quiet",
        action="store_true",
        help="no progress bars or progress lines on stderr (results and errors still print)",
    )
    sub = parser.add_subparsers(dest="command", metavar="COMMAND")
    for info in sorted(pkgutil.iter_modules(commands.__path__), key=lambda m: m.name):
        if info.name.startswith("_"):
            continue
        module = importlib.import_module(f"{commands.__name__}.{info.name}")
        module.register(sub)
    return parser


def main(argv: Sequence[str] | None = None) -> int:
    parser = build_parser()
    args = parser.parse_args(argv)
    logging.basicConfig(
        level=logging.WARNING - 10 * min(args.verbose, 2),
        format="%(levelname)s %(name)s: %(message)s",
    )
    if not getattr(args, "run", None):
        parser.print_help()
        return 0
    from workbench.io import progress

    was_quiet = progress.is_quiet()  # a command run by another one (the demo's steps) stays quiet
    progress.set_quiet(was_quiet or args.quiet)
    from workbench.io.rundirs import scope

    previous = _on_sigterm()
    try:
        with scope():  # a failing command leaves no staged run directory behind
            return int(args.run(args) or 0)
    except WorkbenchError as err:
        if args.debug:
            raise
        print(f"workbench: error: {err}", file=sys.stderr)
        return 2
    except OSError as err:
        if args.debug or err.filename is None:
            _bug(err)
            return 1
        # the operating system's refusal of one file (missing, a directory, no permission)
        print(f"workbench: error: {err}", file=sys.stderr)
        return 2
    except Terminated:
        print("workbench: terminated", file=sys.stderr)
        return 143
    except KeyboardInterrupt:
        print("workbench: interrupted", file=sys.stderr)
        return 130
    except Exception as err:  # anything else is a bug of ours, never bad input
        _bug(err)
        return 1
    finally:
        progress.set_quiet(was_quiet)
        if previous is not None:
            import signal

            signal.signal(signal.SIGTERM, previous)


class Terminated(KeyboardInterrupt):
    """SIGTERM: unwinds like Ctrl-C (every ``finally`` and ``with`` ends what it started: the
    worker pools, the staged run directory), the exit status 143 (128 + 15)."""


def _terminated(signum: int, frame: object) -> None:
    raise Terminated


def _on_sigterm() -> Any:
    """SIGTERM raises `Terminated` in the main thread, unless someone chose another handler
    (a command installs its own: `record` and `lms stream` keep what arrived); returns the
    handler to put back, or None."""
    import signal
    import threading

    if threading.current_thread() is not threading.main_thread():
        return None
    previous = signal.getsignal(signal.SIGTERM)
    if previous not in (signal.SIG_DFL, None):
        return None
    signal.signal(signal.SIGTERM, _terminated)
    return previous


def _bug(err: BaseException) -> None:
    """A failure that is not a `WorkbenchError`: a bug, shown with its traceback."""
    import traceback

    traceback.print_exception(err)
    print(
        f"workbench: internal error ({type(err).__name__}); this is a bug: please report it with"
        f" {REPORT}",
        file=sys.stderr,
    )


if __name__ == "__main__":
    # `python -m workbench.app.cli`: run the imported module's main, so CommandError (raised by the
    # commands as workbench.app.commands.CommandError) is the class caught there, not a __main__ copy
    from workbench.app.cli import main as _main

    sys.exit(_main())
