"""The import contract of DESIGN.md §1, read from the source (an AST walk, no import).

Core (scan model, geometry, range-log interchange, schema, filters, maps, metrics) imports no
drivers, no outputs, no files and no composition root, and no open3d/trimesh/matplotlib/serial at
module level; drivers import only the core from workbench; only drivers import `serial`; nothing
in core or drivers imports a study; no import cycle among the modules of drivers.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("workbench", "drivers")
CORE = ("workbench.scan", "workbench.geometry", "workbench.rangelog", "workbench.schema")
CORE += ("workbench.atomic", "workbench.resources", "workbench.messages")  # stdlib-only leaves
CORE += ("workbench.switches",)  # stdlib-only: which path, kernels or numpy
CORE += ("workbench.filters", "workbench.maps", "workbench.metrics")
CORE += ("workbench.heightmap", "workbench.terrain")  # old maps modules
CORE += ("workbench.maplayers", "workbench.cloud")
OUTSIDE_CORE = ("drivers", "workbench.io", "workbench.viz", "workbench.report", "workbench.cli")
OUTSIDE_CORE += ("workbench.commands", "workbench.config", "workbench.pipeline")
STUDY = ("workbench.study", "workbench.compare", "workbench.grid")
HEAVY = ("open3d", "trimesh", "matplotlib", "serial")

#: arrows that stay by design: the Open3D baselines (SOR, ROR, DESIGN §4) reach Open3D through the
#: one adapter, imported inside the one function that runs them (`_cloud.open3d_kept`), never at
#: module level
ALLOWED: set[tuple[str, str, str]] = {
    ("core", "workbench/filters/_cloud.py", "workbench.io.o3d"),
}

#: today's wrong arrows as (rule, file, imported module); delete an entry when its fix lands: the
#: test fails on a violation not listed here AND on an entry that is no longer a violation
KNOWN_VIOLATIONS: set[tuple[str, str, str]] = set()


def _under(name: str, prefixes: tuple[str, ...]) -> bool:
    return any(name == p or name.startswith(p + ".") for p in prefixes)


def module_name(path: Path, root: Path = ROOT) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def imports(source: str, name: str, is_package: bool, known: set[str]) -> list[tuple]:
    """(line, imported module, at module level) of every import in `source` (module `name`);
    ``from a import b`` is the module a.b when that module is in `known`, else a."""
    found: list[tuple[int, str, bool]] = []

    def visit(node: ast.AST, top: bool) -> None:
        for child in ast.iter_child_nodes(node):
            if isinstance(child, ast.Import):
                found.extend((child.lineno, a.name, top) for a in child.names)
            elif isinstance(child, ast.ImportFrom):
                base = child.module or ""
                if child.level:
                    pkg = name.split(".") if is_package else name.split(".")[:-1]
                    pkg = pkg[: len(pkg) - child.level + 1]
                    base = ".".join([*pkg, base] if base else pkg)
                for a in child.names:
                    sub = f"{base}.{a.name}"
                    found.append((child.lineno, sub if sub in known else base, top))
            typing_only = isinstance(child, ast.If) and "TYPE_CHECKING" in ast.unparse(child.test)
            function = isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda)
            visit(child, top and not (function or typing_only))

    visit(ast.parse(source), True)
    return found


def check(name: str, found: list[tuple[int, str, bool]]) -> dict[str, list[tuple[int, str]]]:
    """The rule each import breaks (rule -> [(line, imported module)]); cycles are separate."""
    broken: dict[str, list[tuple[int, str]]] = {}
    core, driver = _under(name, CORE), _under(name, ("drivers",))
    for line, mod, top in found:
        rules = []
        if core and _under(mod, OUTSIDE_CORE):
            rules.append("core")
        if core and top and _under(mod, HEAVY):
            rules.append("core-heavy")
        if driver and _under(mod, ("workbench",)) and mod != "workbench":
            if not _under(mod, CORE):
                rules.append("drivers")
        if not driver and _under(mod, ("serial",)):
            rules.append("serial")
        if (core or driver) and _under(mod, STUDY):
            rules.append("study")
        for rule in rules:
            broken.setdefault(rule, []).append((line, mod))
    return broken


def cycles(graph: dict[str, set[str]]) -> set[tuple[str, str]]:
    """The edges (a, b) of `graph` that lie on a cycle (both ends in one strongly connected
    component of more than one module, or a self-loop)."""

    def reach(start: str) -> set[str]:
        seen, todo = set(), [start]
        while todo:
            for nxt in graph.get(todo.pop(), ()):
                if nxt not in seen:
                    seen.add(nxt)
                    todo.append(nxt)
        return seen

    reachable = {m: reach(m) for m in graph}
    return {(a, b) for a in graph for b in graph[a] if a in reachable.get(b, ())}


def scan(root: Path = ROOT) -> set[tuple[str, str, str]]:
    """Every (rule, file, imported module) broken in the tree, with the line in `LINES`."""
    files = sorted(p for pkg in PACKAGES for p in (root / pkg).rglob("*.py"))
    known = {module_name(p, root) for p in files}
    violations: set[tuple[str, str, str]] = set()
    graph: dict[str, set[str]] = {}
    for path in files:
        name, rel = module_name(path, root), path.relative_to(root).as_posix()
        found = imports(path.read_text(), name, path.name == "__init__.py", known)
        for rule, hits in check(name, found).items():
            for line, mod in hits:
                violations.add((rule, rel, mod))
                LINES[(rule, rel, mod)] = line
        if name.startswith("drivers"):
            graph[name] = {m for _, m, _ in found if m in known and m.startswith("drivers")}
    files_of = {module_name(p, root): p.relative_to(root).as_posix() for p in files}
    for a, b in cycles(graph):
        violations.add(("cycle", files_of[a], b))
    return violations


LINES: dict[tuple[str, str, str], int] = {}
#: core: no drivers, outputs, config or root; core-heavy: no open3d/trimesh/matplotlib/serial at
#: module level in core; drivers: from workbench only core; serial: only drivers import it;
#: study: no study in core or drivers; cycle: no import cycle among the modules of drivers
RULES = ("core", "core-heavy", "drivers", "serial", "study", "cycle")
FOUND = scan()


@pytest.mark.parametrize("rule", RULES)
def test_import_contract(rule: str) -> None:
    found = {v for v in FOUND if v[0] == rule} - ALLOWED
    known = {v for v in KNOWN_VIOLATIONS if v[0] == rule}
    new = [f"{f}:{LINES.get((r, f, m), '?')} imports {m}" for r, f, m in sorted(found - known)]
    assert not new, f"{rule}: wrong arrows:\n  " + "\n  ".join(new)
    fixed = sorted(known - found)
    assert not fixed, f"{rule}: fixed, delete from KNOWN_VIOLATIONS: {fixed}"


def test_every_allowed_arrow_still_exists() -> None:
    """ALLOWED stays exact: an entry whose import moved or went is deleted, not kept as cover."""
    assert sorted(ALLOWED - FOUND) == []


@pytest.mark.parametrize(
    ("name", "source", "rule"),
    [
        ("workbench.filters.daf", "from workbench.config import X", RULES[0]),
        ("workbench.maps.tiles", "import drivers.sim.scene", RULES[0]),
        ("workbench.filters.daf", "from ..io import save", RULES[0]),
        ("workbench.metrics", "import open3d as o3d", RULES[1]),
        ("workbench.scan", "if True:\n    from matplotlib import pyplot", RULES[1]),
        ("drivers.recording", "from workbench.io import load_range_log", RULES[2]),
        ("drivers.sim.lidar", "def f():\n    from workbench import config", RULES[2]),
        ("workbench.io.ply", "import serial.tools", RULES[3]),
        ("drivers.acquire", "from workbench.study import grid", RULES[4]),
        ("workbench.rangelog", "def f():\n    import workbench.compare", RULES[4]),
    ],
)
def test_each_rule_can_fail(name: str, source: str, rule: str) -> None:
    known = {"workbench.io", "workbench.config", "workbench.study.grid"}
    found = imports(source, name, False, known)
    assert rule in check(name, found), (name, source, check(name, found))


@pytest.mark.parametrize(
    ("name", "source"),
    [
        ("workbench.filters.sor", "def f():\n    import open3d"),  # lazily: allowed
        ("workbench.metrics", "from workbench.scan import Label"),
        ("drivers.recording", "from workbench.rangelog import load_range_log"),
        ("drivers.recording", "from workbench.messages import Encoded"),
        ("workbench.commands.demo", "from workbench.study import compare; import drivers"),
        ("drivers.lms2xx.client", "import serial"),
        ("workbench.scan", "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n  import open3d"),
    ],
)
def test_right_arrows_pass(name: str, source: str) -> None:
    assert check(name, imports(source, name, False, {"workbench.study.compare"})) == {}


def test_a_cycle_in_drivers_is_found() -> None:
    graph = {"drivers.a": {"drivers.b"}, "drivers.b": {"drivers.c"}, "drivers.c": {"drivers.a"}}
    graph["drivers.d"] = {"drivers.a"}
    assert cycles(graph) == {("drivers.a", "drivers.b"), ("drivers.b", "drivers.c")} | {
        ("drivers.c", "drivers.a")
    }
