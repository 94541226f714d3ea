"""Tests that fail when they should: the doctests of every module run here (so `make test` runs
them), and no test skips on an import of our own modules or of a hard dependency (a broken import
must fail the suite, not hide in the skip list)."""

from __future__ import annotations

import ast
import doctest
import importlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
#: test extras a contributor may lack: a test may skip on these, on nothing else
OPTIONAL = {"pypcd4"}


def _module(path: Path) -> str:
    parts = list(path.relative_to(ROOT).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


WITH_EXAMPLES = sorted(
    _module(p)
    for pkg in ("workbench", "drivers")
    for p in (ROOT / pkg).rglob("*.py")
    if ">>> " in p.read_text()
)


def test_the_modules_with_examples_are_found() -> None:
    assert {"workbench.filters.daf", "drivers.lms2xx.protocol", "workbench.metrics"} <= set(
        WITH_EXAMPLES
    )


@pytest.mark.parametrize("name", WITH_EXAMPLES)
def test_doctests(name: str) -> None:
    module = importlib.import_module(name)
    tests = doctest.DocTestFinder().find(module)
    examples = [ex for t in tests for ex in t.examples]
    assert examples, f"{name}: '>>> ' in the source but no example found"
    flags = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE
    runner = doctest.DocTestRunner(optionflags=flags)
    for test in tests:
        runner.run(test)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, f"{name}: {result.failed} of {result.attempted} examples failed"
    skipped = sum(bool(ex.options.get(doctest.SKIP)) for ex in examples)
    assert result.attempted + skipped == len(examples)  # every example ran or is marked SKIP


def _skipped_imports(source: str) -> list[tuple[int, str]]:
    out = []
    for node in ast.walk(ast.parse(source)):
        if (
            isinstance(node, ast.Call)
            and isinstance(node.func, ast.Attribute)
            and node.func.attr == "importorskip"
            and node.args
            and isinstance(node.args[0], ast.Constant)
        ):
            out.append((node.lineno, str(node.args[0].value)))
    return out


def test_no_importorskip_of_our_modules_or_hard_dependencies() -> None:
    wrong = [
        f"{p.relative_to(ROOT)}:{line} importorskip({name!r})"
        for p in sorted((ROOT / "tests").rglob("*.py"))
        for line, name in _skipped_imports(p.read_text())
        if name.split(".")[0] not in OPTIONAL
    ]
    assert not wrong, "import these directly (a broken import must fail):\n" + "\n".join(wrong)


def test_the_importorskip_check_can_fail() -> None:
    source = 'import pytest\no3d = pytest.importorskip("open3d")\npytest.importorskip("pypcd4")\n'
    assert _skipped_imports(source) == [(2, "open3d"), (3, "pypcd4")]
