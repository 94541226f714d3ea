"""Run an experiment grid — one function over many parameter cells — locally or on a cluster.

`run_grid(cells, fn)` returns `fn(cell)` for every cell, in cell order, whatever ran where:
in this process, on a local process pool (default) or on a Dask `distributed` cluster given its
scheduler address. Randomness must come from the cell (`with_seeds` derives a stable seed per
cell), so a re-run — or a run on another scheduler — gives the same numbers.
"""

from __future__ import annotations

import hashlib
import json
import logging
import traceback
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

from workbench.errors import InputError, WorkbenchError

__all__ = ["CellError", "CellFailure", "GridError", "cell_seed", "run_grid", "with_seeds"]

log = logging.getLogger(__name__)

#: scheduler names that are not addresses
LOCAL_SCHEDULERS = ("serial", "processes")


class GridError(WorkbenchError, RuntimeError):
    """A cell of the grid failed; the message names its index and its parameters."""


@dataclass(frozen=True)
class CellFailure:
    """Stands in for the result of a cell that raised (with ``on_error="record"``)."""

    index: int
    cell: dict[str, Any]
    error: str
    traceback: str


def cell_seed(cell: dict[str, Any], base_seed: int = 0) -> int:
    """A seed in [0, 2**63) that depends only on the cell's parameters and `base_seed`.

    The cell is serialised as canonical JSON (sorted keys), so the seed is the same in every
    process, on every machine and in every Python session (unlike `hash()`).
    """
    text = json.dumps(cell, sort_keys=True, default=str, separators=(",", ":"))
    digest = hashlib.sha256(f"{base_seed}:{text}".encode()).digest()
    return int.from_bytes(digest[:8], "little") >> 1


def with_seeds(
    cells: Sequence[dict[str, Any]], base_seed: int = 0, key: str = "seed"
) -> list[dict]:
    """Copies of `cells`, each with `cell[key] = cell_seed(cell, base_seed)` where it has none."""
    out = []
    for cell in cells:
        cell = dict(cell)
        if key not in cell:
            cell[key] = cell_seed(cell, base_seed)
        out.append(cell)
    return out


class CellError(WorkbenchError):
    """A cell's exception as it crosses a process boundary: its type and message as text and
    its traceback (some exceptions cannot be pickled back; this always can)."""

    def __init__(self, message: str, remote_traceback: str = "") -> None:
        super().__init__(message, remote_traceback)
        self.message = message
        self.remote_traceback = remote_traceback

    def __str__(self) -> str:
        return self.message


def _call(fn: Callable[[dict], Any], index: int, cell: dict, record: bool) -> Any:
    try:
        return fn(cell)
    except Exception as err:
        if not record:
            raise
        return CellFailure(index, cell, f"{type(err).__name__}: {err}", traceback.format_exc())


def _call_remote(fn: Callable[[dict], Any], index: int, cell: dict, record: bool) -> Any:
    """`_call` in a worker process: a failure comes back as a picklable `CellError`."""
    try:
        return _call(fn, index, cell, record)
    except Exception as err:
        raise CellError(f"{type(err).__name__}: {err}", traceback.format_exc()) from None


def _describe(err: BaseException) -> str:
    return str(err) if isinstance(err, CellError) else f"{type(err).__name__}: {err}"


def run_grid(
    cells: Sequence[dict[str, Any]],
    fn: Callable[[dict[str, Any]], Any],
    *,
    scheduler: str | None = None,
    workers: int = 2,
    on_error: str = "raise",
    progress: bool = False,
) -> list[Any]:
    """`[fn(cell) for cell in cells]`, computed in parallel, results in cell order.

    Parameters
    ----------
    cells : list of dict — the grid's parameter cells (JSON-like values); each must carry what
        `fn` needs, including its seed (see `with_seeds`).
    fn : callable(cell) -> result — a module-level function (it is pickled by reference and
        imported in the workers: on a cluster the workbench must be installed on every worker).
    scheduler : {None, 'processes', 'serial'} or a Dask scheduler address such as
        ``'tcp://10.0.0.5:8786'``. None and 'processes' use a local process pool of `workers`
        processes; 'serial' runs in this process (debugging, reference runs); an address
        connects a `dask.distributed.Client` and runs one task per cell on its workers.
    workers : int — processes of the local pool (ignored for 'serial' and a cluster).
    on_error : {'raise', 'record'} — re-raise the first failure as GridError, or put a
        `CellFailure` in the failed cell's place and go on.
    progress : bool — show a tqdm bar on stderr.

    Returns
    -------
    list — ``result[i]`` is ``fn(cells[i])``.
    """
    cells = [dict(c) for c in cells]
    if on_error not in ("raise", "record"):
        msg = f"run_grid: on_error must be 'raise' or 'record', got {on_error!r}"
        raise InputError(msg)
    if workers < 1:
        msg = f"run_grid: workers must be >= 1, got {workers}"
        raise InputError(msg)
    if not cells:
        return []
    record = on_error == "record"
    if scheduler == "serial":
        results = []
        for i, cell in enumerate(_bar(cells, progress)):
            results.append(_checked(_run_one(fn, i, cell, record), i, cell))
        return results
    if scheduler in (None, "processes"):
        return _run_pool(cells, fn, workers, record, progress)
    if not isinstance(scheduler, str) or not scheduler.strip():
        msg = f"run_grid: scheduler must be None, 'processes', 'serial' or a Dask scheduler address, got {scheduler!r}"
        raise InputError(msg)
    return _run_dask(cells, fn, scheduler, record, progress)


def _run_one(fn: Callable, index: int, cell: dict, record: bool) -> Any:
    try:
        return _call(fn, index, cell, record)
    except Exception as err:
        msg = f"grid cell {index} {json.dumps(cell, sort_keys=True, default=str)} failed: {type(err).__name__}: {err}"
        raise GridError(msg) from err


def _checked(result: Any, index: int, cell: dict) -> Any:
    if isinstance(result, CellFailure):
        log.warning("grid cell %d failed: %s", index, result.error)
    return result


def _bar(items: Sequence, progress: bool, total: int | None = None) -> Any:
    if not progress:
        return items
    from workbench.io.progress import bar

    return bar(items, total=total, desc="grid", unit="cell", leave=False)


def _run_pool(cells: list[dict], fn: Callable, workers: int, record: bool, progress: bool) -> list:
    import multiprocessing
    from concurrent.futures import ProcessPoolExecutor, as_completed

    # forkserver: children do not inherit this process's threads (Open3D, Dask) or locks
    ctx = multiprocessing.get_context("forkserver")
    results: list[Any] = [None] * len(cells)
    with ProcessPoolExecutor(max_workers=min(workers, len(cells)), mp_context=ctx) as pool:
        futures = {
            pool.submit(_call_remote, fn, i, cell, record): i for i, cell in enumerate(cells)
        }
        try:
            for future in _bar(as_completed(futures), progress, total=len(futures)):
                i = futures[future]
                try:
                    results[i] = _checked(future.result(), i, cells[i])
                except Exception as err:
                    msg = (
                        f"grid cell {i} {json.dumps(cells[i], sort_keys=True, default=str)} "
                        f"failed: {_describe(err)}"
                    )
                    raise GridError(msg) from err
        except BaseException:
            for future in futures:
                future.cancel()
            _end_workers(pool)  # Ctrl-C, SIGTERM, a failed cell: nothing of ours keeps running
            raise
    return results


def _end_workers(pool: Any) -> None:
    """Terminate the pool's worker processes (the running cells with them) and the forkserver
    that made them: an interrupted grid leaves no process behind."""
    import multiprocessing.forkserver

    for proc in list(getattr(pool, "_processes", {}).values()):  # the executor's own record
        proc.terminate()
    pool.shutdown(wait=True, cancel_futures=True)
    server = getattr(multiprocessing.forkserver, "_forkserver", None)
    stop = getattr(server, "_stop", None)
    if stop is not None:
        stop()


def _run_dask(cells: list[dict], fn: Callable, address: str, record: bool, progress: bool) -> list:
    try:
        from dask.distributed import Client, as_completed
    except ImportError as err:  # pragma: no cover - dask[distributed] is a dependency
        msg = (
            "run_grid: a scheduler address needs dask.distributed (pip install 'dask[distributed]')"
        )
        raise GridError(msg) from err
    try:
        client = Client(address, timeout="20s")
    except (OSError, TimeoutError) as err:
        msg = f"run_grid: cannot reach the Dask scheduler at {address!r}: {err}"
        raise GridError(msg) from err
    import uuid

    token = uuid.uuid4().hex[:12]  # task keys only; results depend on the cells alone
    results: list[Any] = [None] * len(cells)
    try:
        futures = [
            client.submit(_call_remote, fn, i, cell, record, key=f"grid-{token}-{i}", pure=False)
            for i, cell in enumerate(cells)
        ]
        index = {f.key: i for i, f in enumerate(futures)}
        for future in _bar(as_completed(futures), progress, total=len(futures)):
            i = index[future.key]
            try:
                results[i] = _checked(future.result(), i, cells[i])
            except Exception as err:
                msg = (
                    f"grid cell {i} {json.dumps(cells[i], sort_keys=True, default=str)} "
                    f"failed on {address}: {_describe(err)}"
                )
                if "deserializ" in str(err) or isinstance(err, ModuleNotFoundError):
                    msg += (
                        f" (the scheduler and every worker must import {fn.__module__!r}: run them "
                        "from the same checkout and environment, e.g. with PYTHONPATH=.)"
                    )
                raise GridError(msg) from err
    finally:
        client.close()
    return results
