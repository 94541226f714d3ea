"""The grid runner: the same results in cell order on every scheduler, stable seeds, failures."""

from __future__ import annotations

import subprocess
import sys
import time

import numpy as np
import pytest

from workbench.study.grid import CellFailure, GridError, cell_seed, run_grid, with_seeds


def noisy_mean(cell: dict) -> dict:
    """A cell's result depends only on the cell (its seed); later cells finish first."""
    time.sleep(0.02 * (3 - cell["i"] % 4))
    rng = np.random.default_rng(cell["seed"])
    samples = rng.normal(cell["mu"], 1.0, 2000)
    return {"i": cell["i"], "mean": float(samples.mean()), "head": samples[:3]}


def fails_on_three(cell: dict) -> int:
    if cell["i"] == 3:
        msg = f"bad cell {cell['i']}"
        raise ValueError(msg)
    return cell["i"] * 10


class Unpicklable(ValueError):
    """Like workbench.app.config.ConfigError: a constructor that pickle cannot call back."""

    def __init__(self, source: str, key: str, message: str) -> None:
        super().__init__(f"{source}: {key}: {message}")


def raises_unpicklable(cell: dict) -> None:
    raise Unpicklable("grid.toml", f"cells[{cell['i']}]", "bad value")


CELLS = with_seeds([{"i": i, "mu": float(i)} for i in range(8)], base_seed=42)


def _same(a: list[dict], b: list[dict]) -> None:
    assert [r["i"] for r in a] == [r["i"] for r in b] == list(range(8))
    for ra, rb in zip(a, b, strict=True):
        assert ra["mean"] == rb["mean"]
        np.testing.assert_array_equal(ra["head"], rb["head"])


def test_process_pool_equals_serial_in_cell_order() -> None:
    serial = run_grid(CELLS, noisy_mean, scheduler="serial")
    _same(serial, run_grid(CELLS, noisy_mean, workers=2))
    assert abs(serial[5]["mean"] - 5.0) < 0.1


def test_dask_local_cluster_equals_local_run() -> None:
    from dask.distributed import LocalCluster

    local = run_grid(CELLS, noisy_mean, scheduler="serial")
    with LocalCluster(
        n_workers=2, processes=True, threads_per_worker=1, dashboard_address=None
    ) as cluster:
        remote = run_grid(CELLS, noisy_mean, scheduler=cluster.scheduler_address)
        _same(local, remote)
        with pytest.raises(
            GridError, match=r"grid cell 3 .*failed on tcp://.*ValueError: bad cell 3"
        ):
            run_grid(CELLS, fails_on_three, scheduler=cluster.scheduler_address)


def test_cell_seed_is_stable_across_processes_and_key_order() -> None:
    cell = {"filter": "daf", "delta": 0.03, "scene": "yard"}
    assert cell_seed(cell) == cell_seed(dict(reversed(list(cell.items()))))
    assert cell_seed(cell) != cell_seed({**cell, "delta": 0.04})
    assert cell_seed(cell, 1) != cell_seed(cell, 2)
    assert 0 <= cell_seed(cell) < 2**63
    code = (
        "from workbench.study.grid import cell_seed;"
        "print(cell_seed({'filter': 'daf', 'delta': 0.03, 'scene': 'yard'}))"
    )
    other = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert int(other.stdout) == cell_seed(cell)


def test_with_seeds_keeps_given_seeds() -> None:
    cells = with_seeds([{"a": 1, "seed": 7}, {"a": 2}])
    assert cells[0]["seed"] == 7
    assert cells[1]["seed"] == cell_seed({"a": 2})


@pytest.mark.parametrize("scheduler", ["serial", "processes"])
def test_failures_raise_or_are_recorded(scheduler: str) -> None:
    cells = [{"i": i} for i in range(5)]
    with pytest.raises(GridError, match=r'grid cell 3 \{"i": 3\} failed: ValueError: bad cell 3'):
        run_grid(cells, fails_on_three, scheduler=scheduler)
    out = run_grid(cells, fails_on_three, scheduler=scheduler, on_error="record")
    assert out[:3] == [0, 10, 20] and out[4] == 40
    assert isinstance(out[3], CellFailure)
    assert out[3].index == 3 and out[3].error == "ValueError: bad cell 3"
    assert "Traceback" in out[3].traceback


def test_argument_errors() -> None:
    assert run_grid([], noisy_mean) == []
    with pytest.raises(ValueError, match="on_error must be 'raise' or 'record', got 'skip'"):
        run_grid(CELLS, noisy_mean, on_error="skip")
    with pytest.raises(ValueError, match="workers must be >= 1, got 0"):
        run_grid(CELLS, noisy_mean, workers=0)
    with pytest.raises(ValueError, match="scheduler must be None, 'processes', 'serial' or a Dask"):
        run_grid(CELLS, noisy_mean, scheduler=" ")


def test_an_unpicklable_worker_error_is_reported_not_a_broken_pool() -> None:
    with pytest.raises(GridError, match=r"failed: Unpicklable: grid.toml: cells\[0\]: bad value"):
        run_grid([{"i": 0}], raises_unpicklable, workers=1)
    out = run_grid([{"i": 0}, {"i": 1}], raises_unpicklable, workers=2, on_error="record")
    assert [f.error for f in out] == [
        "Unpicklable: grid.toml: cells[0]: bad value",
        "Unpicklable: grid.toml: cells[1]: bad value",
    ]
