"""The README and the manual keep working: the README's Python example runs, its links and its
picture exist, it stays a five-minute read, and the MkDocs site (docs/, mkdocs.yml) builds with
``--strict``, where a broken link or an unresolved API reference fails the build."""

from __future__ import annotations

import importlib
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
README = ROOT / "README.md"
ENV = {**os.environ, "PYTHONPATH": str(ROOT), "NO_MKDOCS_2_WARNING": "1"}


def _python_blocks(text: str) -> list[str]:
    return re.findall(r"^```python\n(.*?)^```$", text, flags=re.M | re.S)


#: dotted names in backticks that are not Python objects (with where they are defined)
NOT_PYTHON = {"workbench.clock"}  # an MCAP metadata record: drivers.recording.schema.CLOCK_METADATA
DOTTED = re.compile(r"`((?:workbench|drivers|experiments)(?:\.[A-Za-z_][A-Za-z0-9_]*)+)")


def _resolves(name: str) -> bool:
    """`name` is a module, or an attribute path from the longest importable module prefix."""
    parts = name.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ModuleNotFoundError:
            continue
        for attr in parts[i:]:
            if hasattr(obj, attr):
                obj = getattr(obj, attr)
                continue
            try:  # a submodule the package does not import itself
                obj = importlib.import_module(f"{obj.__name__}.{attr}")
            except (ModuleNotFoundError, AttributeError):
                return False
        return True
    return False


def _docstring_tables() -> list[tuple[str, str]]:
    """(API page, first border line) of every public module whose docstring holds a table."""
    import ast

    found = []
    for path in sorted([*ROOT.glob("workbench/**/*.py"), *ROOT.glob("drivers/**/*.py")]):
        rel = path.relative_to(ROOT)
        if any(part.startswith("_") and part != "__init__.py" for part in rel.parts):
            continue
        doc = ast.get_docstring(ast.parse(path.read_text())) or ""
        borders = [line for line in doc.splitlines() if re.fullmatch(r"=+(?: +=+)+", line)]
        if len(borders) < 2:
            continue
        package = rel.parts[:2]
        if package[0] == "workbench":
            page = "core" if package[1].endswith(".py") else package[1]
        else:
            page = "drivers" if package[1].endswith(".py") else f"drivers-{package[1]}"
        found.append((page, borders[0]))
    return found


def _mkdocs_build(config: Path, site: Path) -> subprocess.CompletedProcess[str]:
    cmd = [sys.executable, "-m", "mkdocs", "build", "--strict", "-f", str(config), "-d", str(site)]
    return subprocess.run(cmd, cwd=config.parent, env=ENV, capture_output=True, text=True)


def test_readme_is_short() -> None:
    assert len(README.read_text().splitlines()) <= 250


def test_readme_links_and_picture_exist() -> None:
    text = README.read_text()
    targets = re.findall(r"\]\(([^)#\s]+)(?:#[^)]*)?\)", text)
    local = [t for t in targets if "://" not in t]
    assert "docs/img/yard-survey.png" in local
    missing = [t for t in local if not (ROOT / t).exists()]
    assert not missing, f"README.md links to files that do not exist: {missing}"
    png = (ROOT / "docs/img/yard-survey.png").read_bytes()
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    assert len(png) < 200_000  # committed small


def test_every_name_the_docs_cite_exists() -> None:
    # a module renamed or a function moved must take the manual along (no shims to hide it)
    pages = [README, *sorted((ROOT / "docs").rglob("*.md"))]
    cited = {(m.group(1), p.name) for p in pages for m in DOTTED.finditer(p.read_text())}
    assert len(cited) > 100
    missing = sorted(
        (name, page) for name, page in cited if name not in NOT_PYTHON and not _resolves(name)
    )
    assert not missing, f"names in the docs that do not exist: {missing}"


#: repository paths the docs cite that are not in a checkout (with why)
NOT_IN_CHECKOUT = {"workbench/configs"}  # where configs/ goes in a wheel (setup.py)
CITED_PATH = re.compile(
    r"(?<![\w./-])((?:workbench|drivers|experiments|tests|configs|docs)/[\w./-]*\w)(?![\w*<])"
)


def test_every_file_the_docs_cite_exists() -> None:
    # a module, test or config renamed must take the manual along
    pages = [README, *sorted((ROOT / "docs").rglob("*.md"))]
    cited = {(m.group(1), p.name) for p in pages for m in CITED_PATH.finditer(p.read_text())}
    assert len(cited) > 100
    missing = sorted(
        (path, page)
        for path, page in cited
        if path not in NOT_IN_CHECKOUT and not (ROOT / path).exists()
    )
    assert not missing, f"files the docs cite that do not exist: {missing}"


def test_the_name_check_finds_a_missing_name() -> None:
    assert _resolves("workbench.maps.heightmap.cell_index")
    assert _resolves("drivers.sim.beam.BeamModel")
    assert not _resolves("workbench.maps.heightmap.no_such_function")
    assert not _resolves("workbench.no_such_module")


@pytest.mark.slow
def test_readme_python_example_runs() -> None:
    blocks = _python_blocks(README.read_text())
    assert len(blocks) == 1, "the README has one Python example"
    example = blocks[0]
    assert len(example.strip().splitlines()) <= 6
    done = subprocess.run(
        [sys.executable, "-c", example], cwd=ROOT, env=ENV, capture_output=True, text=True
    )
    assert done.returncode == 0, done.stderr[-3000:]
    first, *rest = done.stdout.splitlines()
    # the README says what it prints (the maps are bit-identical run to run)
    assert f"It prints `{first}`" in README.read_text()
    n_obstacles = int(re.fullmatch(r"\(\d+, \d+\) cells, (\d+) obstacles", first).group(1))
    assert len(rest) == n_obstacles
    # the 3 s drive between the yard's side walls sees both walls as the edge of the map
    assert sum(line.startswith("boundary ") for line in rest) >= 2


@pytest.mark.slow
def test_the_manual_builds_strict(tmp_path: Path) -> None:
    done = _mkdocs_build(ROOT / "mkdocs.yml", tmp_path / "site")
    assert done.returncode == 0, done.stderr[-5000:]
    # the API pages are generated from the docstrings, modules of each package included
    maps = (tmp_path / "site/api/maps/index.html").read_text()
    assert 'id="workbench.maps.heightmap.cell_index"' in maps
    # docs/hooks.py: a docstring's reStructuredText table stays a table (preformatted)
    tables = _docstring_tables()
    assert tables, "no public module docstring with a reStructuredText table left to check"
    for page, border in tables:
        html = (tmp_path / f"site/api/{page}/index.html").read_text()
        assert f"<code>{border}" in html or f"\n{border}\n" in html, (page, border)
    core = (tmp_path / "site/api/core/index.html").read_text()
    assert 'id="workbench.geometry.scan_to_robot"' in core
    assert 'id="workbench.maps' not in core  # the subpackages have their own pages
    assert (tmp_path / "site/img/yard-survey.png").exists()


def _tiny_site(tmp_path: Path, page: str) -> Path:
    """A one-page copy of our configuration (same validation, same handler options)."""
    config = (ROOT / "mkdocs.yml").read_text()
    config = config.split("\nnav:\n")[0].replace("paths: [.]", f"paths: [{ROOT}]")
    config = config.replace("- docs/hooks.py", f"- {ROOT}/docs/hooks.py")
    (tmp_path / "docs").mkdir()
    (tmp_path / "docs/index.md").write_text(page)
    (tmp_path / "mkdocs.yml").write_text(config)
    return tmp_path / "mkdocs.yml"


@pytest.mark.parametrize(
    ("page", "complaint"),
    [
        ("# A\n\nSee [the maps](maps.md).\n", "maps.md"),
        ("# A\n\nSee [the top](#no-such-heading).\n", "no-such-heading"),
        ("# A\n\n::: workbench.no_such_module\n", "no_such_module"),
        ("# A\n\nSee [the scan][workbench.scan.NoSuchClass].\n", "NoSuchClass"),
    ],
    ids=["missing-page", "missing-anchor", "missing-module", "missing-reference"],
)
def test_the_strict_build_fails_on_a_broken_link(tmp_path: Path, page: str, complaint: str) -> None:
    done = _mkdocs_build(_tiny_site(tmp_path, page), tmp_path / "site")
    assert done.returncode != 0
    assert complaint in done.stderr


def _load(name: str):
    import importlib.util

    spec = importlib.util.spec_from_file_location(f"docs_{name}", ROOT / f"docs/{name}.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


def _snippets():
    return _load("snippets")


def test_rst_tables_are_fenced_and_prose_is_not() -> None:
    fence = _load("hooks").fence_rst_tables
    table = ["==  ==", "x   y", "==  ==", "1   2", "==  =="]
    assert fence(["a", *table, "", "b"]) == ["a", "", "```text", *table, "```", "", "", "b"]
    assert fence(["a", *table]) == ["a", "", "```text", *table, "```", ""]
    headerless = ["==  ==", "x   y", "1   2", "==  =="]
    assert fence([*headerless, ""]) == ["", "```text", *headerless, "```", "", ""]
    # a lone rule (a setext heading) or a table never closed is left to Markdown
    assert fence(["Title", "=====", "text"]) == ["Title", "=====", "text"]
    assert fence(["==  ==", "x   y", "==  ==", "z"]) == ["==  ==", "x   y", "==  ==", "z"]


def test_the_bench_snippet_names_its_day_commit_and_machine() -> None:
    row = {
        "name": "daf batch",
        "value": 2.5e6,
        "unit": "readings/s",
        "x_sensor": 184.7,
        "x_sor": 6.41,
        "repeats": 5,
        "note": "a | note",
    }
    document = {
        "date": "2026-12-25T10:00:00+00:00",
        "seconds": 12.5,
        "quick": True,
        "git": {"commit": "0123456789abcdef", "dirty": True},
        "machine": {"cpu": "AMD EPYC", "cores": 2, "load_average": [1.0, 2.0, 3.0]},
        "reference": {"note": "Open3D SOR on 1,000 points"},
        "rows": [row],
    }
    text = _snippets().bench_snippet(document)
    first = text.splitlines()[0]
    assert first.startswith("Measured 2026-12-25T10:00:00+00:00 at commit `0123456 (dirty tree)`")
    assert "`--quick` smoke run" in first
    assert "AMD EPYC (2 cores, load average 1.0 / 2.0 / 3.0 at the start)" in first
    assert "| daf batch" in text and "2.5 M" in text and "185×" in text and "a / note" in text
    assert text.rstrip().endswith("The Open3D SOR reference: Open3D SOR on 1,000 points.")


def test_the_paper_snippet_keeps_the_table_and_drops_the_title(tmp_path: Path) -> None:
    table = "| quantity | paper | ours | n |\n|---|---|---|---|\n| eq. (10) | 8 cm | 8.00 cm | exact |\n"
    (tmp_path / "paper.md").write_text("# The paper's results\n\n`python -m …` (3 s).\n\n" + table)
    (tmp_path / "paper.json").write_text('{"quick": false, "seeds": [0, 1], "seconds": 3.2}')
    (tmp_path / "manifest.json").write_text('{"started": 1798156800.0}')
    text = _snippets().paper_snippet(tmp_path)
    head, rest = text.split("\n\n", 1)
    assert head.startswith("Measured 2026-12-25T00:00:00+00:00 at commit `")
    assert "seeds 0, 1, in 3 s" in head
    assert rest == table
    assert "# The paper" not in text
