"""The registry, parameter validation, chains from dicts and TOML, and the import rule."""

from __future__ import annotations

import subprocess
import sys
import tomllib

import numpy as np
import pytest

import workbench.filters
from tests.workbench.filters.helpers import ground_block
from workbench.filters import (
    FilterChain,
    apply_chain,
    build_chain,
    get,
    names,
    params_to_dict,
)
from workbench.filters.chainfiles import default_motion_chain, load_chain, load_sigma_table
from workbench.resources import CONFIG_DIR
from workbench.scan import ScanBlock
from workbench.schema import ConfigError


def test_registry_names_follow_design() -> None:
    assert names() == [
        "daf",
        "cas",
        "median",
        "temporal-median",
        "shadow",
        "speckle",
        "sor",
        "ror",
        "none",
    ]
    for name in names():
        spec = get(name)
        assert spec.name == name and spec.summary and spec.latency
        assert spec.params() == spec.make_params({})
    with pytest.raises(ValueError, match=r"unknown filter 'dafx'; known filters: daf, cas"):
        get("dafx")


def test_none_keeps_every_reading_with_a_range() -> None:
    block = ground_block(3, 5)
    block.ranges[1, 2] = np.nan
    np.testing.assert_array_equal(get("none").batch(block), np.isfinite(block.ranges))


def test_chain_is_the_and_of_its_members(mount) -> None:
    block = ground_block(20, 31, seed=4, spikes=0.1)
    chain = [{"method": "daf", "sigma": 0.02}, {"method": "speckle", "max_range": 80.0}]
    want = get("daf").batch(block, {"sigma": 0.02}) & get("speckle").batch(
        block, {"max_range": 80.0}
    )
    np.testing.assert_array_equal(apply_chain(block, chain, mount=mount), want)
    np.testing.assert_array_equal(apply_chain(block, chain[::-1], mount=mount), want)
    built = build_chain(chain, mount=mount)
    assert built.names == ["daf", "speckle"]
    assert built.describe()[0] == {"method": "daf", **params_to_dict(get("daf").params(sigma=0.02))}


def test_chain_streams_with_the_largest_delay_and_equals_batch(mount) -> None:
    block = ground_block(20, 31, seed=5, spikes=0.1)
    chain = [
        {"method": "daf"},
        {"method": "temporal-median", "number_of_observations": 3},
        {"method": "sor", "window": 6, "margin": 2},
    ]
    want = apply_chain(block, chain, mount=mount)
    stream = build_chain(chain, mount=mount)
    assert stream.latency_scans == 7
    assert build_chain([{"method": "daf"}, {"method": "cas"}]).latency_scans is None
    outs = []
    for i, scan in enumerate(block):
        out = stream.push(scan)
        if i < 7:  # sor: its first window of 6 scans needs 2 scans after it
            assert out is None
        outs.append(out)
    outs.append(stream.flush())
    got = ScanBlock.concat([o for o in outs if o is not None])
    np.testing.assert_array_equal(got.keep, want)
    np.testing.assert_array_equal(got.ranges, block.ranges)
    assert stream.flush() is None


@pytest.mark.parametrize("method", ["daf", "none"])
def test_a_one_filter_chain_passes_its_filter_output_on(method: str, mount) -> None:
    """The direct path of a one-filter chain (`emits_input_scans`) gives what the chain's own
    bookkeeping gives (a chain of the filter and `none`), the pushed block's keep ANDed in."""
    block = ground_block(15, 21, seed=6, spikes=0.1)
    prior = np.random.default_rng(0).random(block.ranges.shape) < 0.9
    block = block.replace(keep=prior)
    one = build_chain([{"method": method}], mount=mount)
    two = build_chain([{"method": method}, {"method": "none"}], mount=mount)
    assert one._direct is not None and two._direct is None
    for pieces in (list(block), [block.scans(slice(0, 4)), block.scans(slice(4, None))]):
        got = [one.push(p) for p in pieces] + [one.flush()]
        want = [two.push(p) for p in pieces] + [two.flush()]
        assert [g is None for g in got] == [w is None for w in want]
        got = ScanBlock.concat([g for g in got if g is not None])
        want = ScanBlock.concat([w for w in want if w is not None])
        np.testing.assert_array_equal(got.keep, want.keep)
        np.testing.assert_array_equal(got.t, block.t)
        np.testing.assert_array_equal(got.ranges, block.ranges)
        np.testing.assert_array_equal(got.keep, apply_chain(block, [{"method": method}]) & prior)


def test_chain_errors_name_the_entry_and_key() -> None:
    with pytest.raises(
        ConfigError, match=r"filter chain: filters\[1\].method: unknown filter 'mean'"
    ):
        build_chain([{"method": "daf"}, {"method": "mean"}])
    with pytest.raises(ConfigError, match=r"filters\[0\].method: missing key \(required\)"):
        build_chain([{"sigma": 0.01}])
    with pytest.raises(
        ConfigError, match=r"filters\[0\].window: out of range: got 0, must be >= 1"
    ):
        build_chain([{"method": "shadow", "window": 0}])
    with pytest.raises(ValueError, match="a filter chain needs at least one filter"):
        FilterChain([])


def test_load_chain_from_toml(tmp_path) -> None:
    (tmp_path / "s.toml").write_text("[sigma]\nedges = [0.0, 100.0]\nsigma = [0.02]\n")
    path = tmp_path / "chain.toml"
    path.write_text(
        'description = "x"\n[[filters]]\nmethod = "daf"\nsigma = "s.toml"\n'
        '[[filters]]\nmethod = "median"\nk = 2.0\n'
    )
    chain = load_chain(path)
    assert [c["method"] for c in chain] == ["daf", "median"]
    # the file's table, as plain data (a chain stays JSON-ready)
    assert chain[0]["sigma"] == {"edges": [0.0, 100.0], "sigma": [0.02]}
    built = build_chain(chain)
    assert built.members[0][1].sigma.sigma == (0.02,)
    path.write_text('[[filters]]\nmethod = "daf"\nsigmaa = 1\n')
    with pytest.raises(ConfigError, match=r"chain.toml: filters\[0\].sigmaa: unknown key"):
        load_chain(path)
    path.write_text("[daf]\nsigma = 0.01\n")
    with pytest.raises(ConfigError, match=r"chain.toml: filters: missing array of tables"):
        load_chain(path)


def test_shipped_filter_configs_load() -> None:
    folder = CONFIG_DIR / "filters"
    chains = sorted(p for p in folder.glob("*.toml") if "filters" in tomllib.loads(p.read_text()))
    assert len(chains) >= 5
    for path in chains:
        build_chain(load_chain(path))
    assert load_sigma_table(folder / "sigma-lms291.toml").n_bands == 4
    tables = tomllib.loads((folder / "params.toml").read_text())
    assert sorted(tables) == sorted(names())
    for name, values in tables.items():
        assert get(name).make_params(values) == get(name).params(), name


def test_importing_the_filters_does_not_import_open3d() -> None:
    code = "import sys, workbench.filters; print('open3d' in sys.modules)"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False"


def test_the_filters_read_no_files() -> None:
    # importing them imports neither the file loaders nor tomllib's users at the root
    code = (
        "import sys, workbench.filters; "
        "print('workbench.filters.chainfiles' in sys.modules, 'workbench.app.commands' in sys.modules)"
    )
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True)
    assert out.stdout.strip() == "False False"
    path = str(CONFIG_DIR / "filters" / "sigma-lms291.toml")
    with pytest.raises(ConfigError, match=r"daf.sigma: sigma = '.*sigma-lms291.toml' names a file"):
        get("daf").make_params({"sigma": path}, source="f.toml", prefix="daf")
    with pytest.raises(ValueError, match="the filters read no files: load it with"):
        get("median").params(sigma=path)


def test_the_chain_files_are_read_by_chainfiles_alone() -> None:
    assert not hasattr(workbench.filters, "load_chain")
    assert default_motion_chain()[0]["method"] == "daf"
