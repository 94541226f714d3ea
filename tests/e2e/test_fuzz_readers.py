"""The reader fuzzer in the suite (issue 26, item 5): a few hundred mutations per format (fixed
seeds: truncations, byte flips, inflated header counts, TOML values of the wrong type) through the
reader each command calls; every outcome is a result or a `WorkbenchError` naming the file —
0 tracebacks, 0 hangs, 0 signals. `make faults` runs the same campaign with more cases."""

from __future__ import annotations

from pathlib import Path

import pytest

from experiments.fuzz import OUTCOMES, campaign, format_table, make_seeds, mutate

#: mutations per format (LAZ: each decode is a worker process, ~0.2 s)
CASES = 200
FEWER = {"laz": 60}
FORMATS = (
    "pcd", "ply", "las", "laz", "e57", "xyz", "npz", "map", "mcap", "bag", "3dtk", "carmen",
    "toml",
)  # fmt: skip


@pytest.mark.slow
@pytest.mark.parametrize("kind", FORMATS)
def test_every_mutated_input_is_a_result_or_an_error_naming_the_file(
    kind: str, tmp_path: Path
) -> None:
    (row,) = campaign(cases=FEWER.get(kind, CASES), seed=26, formats=[kind], work=tmp_path)
    table = format_table([row])
    assert row.cases == FEWER.get(kind, CASES), table
    bad = [ex for ex in row.examples if ex["outcome"] != "result"]
    assert row.traceback == row.hang == row.signal == row.unclear == 0, (table, bad[:3])
    assert row.result + row.clear == row.cases, table
    # the campaign exercises the reader: both outcomes occur (a fuzzer that only ever truncates
    # the magic number would pass vacuously); the MCAP reader skips damaged chunks and replays
    # the rest, so its mutations are results
    assert row.result > 0 and (row.clear > 0 or kind == "mcap"), table


def test_the_mutations_are_fixed_by_the_seed_and_cover_every_kind(tmp_path: Path) -> None:
    import numpy as np

    seeds = make_seeds(tmp_path)
    assert set(FORMATS) <= set(seeds)
    data = seeds["toml"][0].read_bytes()
    first = [mutate(data, np.random.default_rng(26)) for _ in range(1)]
    again = [mutate(data, np.random.default_rng(26)) for _ in range(1)]
    assert first == again
    gen = np.random.default_rng(1)
    kinds = {mutate(data, gen)[0].split("@")[0] for _ in range(200)}
    assert kinds == {"truncate", "flip", "number", "count", "value"}
    assert set(OUTCOMES) == {"result", "clear", "unclear", "traceback", "hang", "signal"}
