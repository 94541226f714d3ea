"""Run one call in a fresh worker process with a time limit: for library code that may hang or
crash the interpreter (Open3D's Poisson and ball pivoting on bad input), so the command stops
with a clear error instead of hanging or dying with a segfault.

The worker is *spawned* (a new interpreter, no fork of a process holding OpenMP threads); the
arguments and the result travel through a pipe (pickled: plain data and numpy arrays). Standard
library only.
"""

from __future__ import annotations

import multiprocessing
import signal
import traceback
from collections.abc import Callable
from typing import Any

from workbench.errors import WorkbenchError

__all__ = ["WorkerCrashed", "WorkerError", "WorkerTimeout", "run_in_worker"]


class WorkerError(WorkbenchError, RuntimeError):
    """The worker did not return a result."""


class WorkerTimeout(WorkerError, TimeoutError):
    """The worker ran past its time limit and was stopped."""


class WorkerCrashed(WorkerError):
    """The worker died (a signal such as SIGSEGV, or an exit without a result)."""


def _main(conn: Any, fn: Callable[..., Any], kwargs: dict[str, Any]) -> None:
    try:
        result = fn(**kwargs)
    except BaseException as err:  # sent back and raised again in the caller
        try:
            conn.send(("error", err, traceback.format_exc()))
        except Exception:  # an exception that cannot be pickled
            conn.send(("error", RuntimeError(f"{type(err).__name__}: {err}"), ""))
    else:
        conn.send(("ok", result, ""))
    finally:
        conn.close()


_PRELOADED: set[str] = set()


def _preload(ctx: Any, modules: tuple[str, ...]) -> None:
    """Ask the forkserver to import `modules` (effective when it has not started yet)."""
    if not set(modules) <= _PRELOADED:
        _PRELOADED.update(modules)
        ctx.set_forkserver_preload(sorted(_PRELOADED))


def _signal_name(code: int | None) -> str:
    if code is None or code >= 0:
        return f"exit status {code}"
    try:
        return signal.Signals(-code).name
    except ValueError:
        return f"signal {-code}"


def run_in_worker(
    fn: Callable[..., Any],
    kwargs: dict[str, Any],
    *,
    timeout: float | None,
    what: str,
    context: str = "spawn",
    preload: tuple[str, ...] = (),
) -> Any:
    """``fn(**kwargs)`` in a spawned process; its result, or its exception raised again here.

    `timeout` in seconds (None or <= 0: no limit, still isolated). Raises `WorkerTimeout` when
    the limit passes (the worker is killed) and `WorkerCrashed` when the worker dies; `what`
    names the work in their messages. `fn` must be importable (a module-level function).
    `context` "forkserver" forks each worker from one clean server process (no threads of
    ours), which imports `preload` once: ~20 ms a call instead of an interpreter's start.
    """
    ctx = multiprocessing.get_context(context)
    if context == "forkserver" and preload:
        _preload(ctx, preload)
    receive, send = ctx.Pipe(duplex=False)
    proc = ctx.Process(target=_main, args=(send, fn, kwargs), daemon=True)
    proc.start()
    send.close()
    limit = timeout if timeout is not None and timeout > 0 else None
    try:
        if not receive.poll(limit):
            msg = f"{what}: no result within the time limit of {timeout:g} s (stopped)"
            raise WorkerTimeout(msg)
        try:
            status, payload, _ = receive.recv()
        except EOFError:
            proc.join(5)
            msg = (
                f"{what}: the worker process died ({_signal_name(proc.exitcode)}) without a result"
            )
            raise WorkerCrashed(msg) from None
    finally:
        receive.close()
        if proc.is_alive():
            proc.kill()
        proc.join(5)
    if status == "error":
        raise payload
    return payload
