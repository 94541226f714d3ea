"""`workbench filter`: writes the log with keep, prints metrics, reads params and configs."""

from __future__ import annotations

import numpy as np
import pytest

from tests.workbench.filters.helpers import ground_block
from workbench.app.cli import main
from workbench.app.commands.filter import parse_param
from workbench.filters import get
from workbench.rangelog import load_range_log, save_range_log


@pytest.fixture
def log(tmp_path):
    return save_range_log(tmp_path / "in.npz", ground_block(20, 31, seed=7, spikes=0.05))


def test_filter_writes_keep_and_prints_metrics(log, tmp_path, capsys) -> None:
    out = tmp_path / "out.npz"
    argv = [
        "filter",
        "--method",
        "daf",
        "--param",
        "sigma=0.03",
        "--input",
        str(log),
        "--output",
        str(out),
    ]
    assert main(argv) == 0
    result = load_range_log(out)
    block = load_range_log(log)
    want = get("daf").batch(block, {"sigma": 0.03})
    np.testing.assert_array_equal(result.keep, want)
    np.testing.assert_array_equal(result.ranges, block.ranges)
    assert result.meta["filter"]["chain"][0]["method"] == "daf"
    assert result.meta["filter"]["chain"][0]["sigma"] == 0.03
    printed = capsys.readouterr().out
    assert "daf kept" in printed and "impulse" in printed and "F1" in printed
    # the streaming form gives the same file content
    out2 = tmp_path / "out2.npz"
    assert main([*argv[:-1], str(out2), "--stream"]) == 0
    np.testing.assert_array_equal(load_range_log(out2).keep, want)


def test_filter_with_a_chain_config_and_a_method_table(log, tmp_path, capsys) -> None:
    chain = tmp_path / "chain.toml"
    chain.write_text('[[filters]]\nmethod = "daf"\nsigma = 0.03\n[[filters]]\nmethod = "median"\n')
    out = tmp_path / "out.npz"
    assert main(["filter", "--config", str(chain), "--input", str(log), "--output", str(out)]) == 0
    block = load_range_log(log)
    want = get("daf").batch(block, {"sigma": 0.03}) & get("median").batch(block)
    np.testing.assert_array_equal(load_range_log(out).keep, want)
    tables = tmp_path / "params.toml"
    tables.write_text("[speckle]\nmax_range = 80.0\nfilter_window = 2\n[daf]\nsigma = 1.0\n")
    argv = [
        "filter",
        "-m",
        "speckle",
        "-c",
        str(tables),
        "-p",
        "filter_window=3",
        "-i",
        str(log),
        "-o",
        str(out),
        "--force",  # out.npz exists from the chain above
    ]
    assert main(argv) == 0
    want = get("speckle").batch(block, {"max_range": 80.0, "filter_window": 3})
    np.testing.assert_array_equal(load_range_log(out).keep, want)


def test_filter_errors(log, tmp_path, capsys) -> None:
    out = str(tmp_path / "o.npz")
    assert main(["filter", "-m", "daf", "-p", "sigma=-1", "-i", str(log), "-o", out]) == 2
    assert "--param: daf.sigma: out of range: got -1.0, must be >= 0.0" in capsys.readouterr().err
    assert main(["filter", "-m", "dafx", "-i", str(log), "-o", out]) == 2
    assert "unknown filter 'dafx'; known filters: daf, cas" in capsys.readouterr().err
    assert main(["filter", "-m", "daf", "-p", "sigma", "-i", str(log), "-o", out]) == 2
    assert "--param 'sigma': expected KEY=VALUE" in capsys.readouterr().err
    assert main(["filter", "-i", str(log), "-o", out]) == 2
    assert "give --method NAME or --config CHAIN.toml" in capsys.readouterr().err
    chain = tmp_path / "chain.toml"
    chain.write_text('[[filters]]\nmethod = "daf"\n')
    assert main(["filter", "-m", "daf", "-c", str(chain), "-i", str(log), "-o", out]) == 2
    assert "holds a [[filters]] chain: do not also give --method/--param" in capsys.readouterr().err


def test_parse_param_reads_toml_values() -> None:
    assert parse_param("sigma=0.03") == ("sigma", 0.03)
    assert parse_param("v_robot=pose") == ("v_robot", "pose")
    assert parse_param("remove_shadow_start_point=true") == ("remove_shadow_start_point", True)
    assert parse_param("sigma=configs/filters/sigma-lms291.toml") == (
        "sigma",
        "configs/filters/sigma-lms291.toml",
    )
    assert parse_param(" window = 3") == ("window", 3)
