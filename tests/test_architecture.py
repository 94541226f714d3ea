"""The import contract of DESIGN.md §1, read from the source (an AST walk, no import).

Every module of `workbench`, `drivers` and `experiments` belongs to one layer, by its dotted
prefix:

* **core** — the maths and the data model (`scan`, `geometry`, `rangelog`, `schema`, `errors`,
  `cloud`, `metrics`, `mount`, `filters`, `maps`, `survey`, and the stdlib leaves `messages`,
  `switches`, `atomic`, `resources`, `npzfile`): imports only the core, and no open3d/trimesh/matplotlib/
  serial at module level;
* **outputs** — `io`, `viz`, `report`: the core and each other, never drivers or the app;
* **study** — `study` (the comparison grid): outputs, and the drivers whose drives it simulates;
* **drivers** — from `workbench`, the core only; the only package that imports `serial`;
* **app** — `workbench.app`, the composition root: may import everything; nothing outside it
  (but `experiments`) imports it;
* **experiments** — runnable studies on top of everything.

An import counts wherever it stands (module level or inside a function); an
``importlib.import_module("a.b")`` counts as an import of ``a.b``, an f-string
``f"a.b.{name}"`` as one of every module under ``a.b``. No import cycle between files, whatever
the layer.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("workbench", "drivers", "experiments")
CORE = ("workbench.scan", "workbench.geometry", "workbench.rangelog", "workbench.schema")
CORE += ("workbench.errors", "workbench.cloud", "workbench.metrics", "workbench.mount")
CORE += ("workbench.filters", "workbench.maps", "workbench.survey")
CORE += ("workbench.messages", "workbench.switches", "workbench.atomic", "workbench.resources")
CORE += ("workbench.npzfile",)
LAYERS: dict[str, tuple[str, ...]] = {
    "face": (),  # `workbench` itself (its __init__): the few names a user needs
    "core": CORE,
    "outputs": ("workbench.io", "workbench.viz", "workbench.report"),
    "study": ("workbench.study",),
    "drivers": ("drivers",),
    "app": ("workbench.app",),
    "experiments": ("experiments",),
}
#: what each layer may import from the project (the face imports the core only)
MAY_IMPORT: dict[str, set[str]] = {
    "face": {"core"},
    "core": {"face", "core"},
    "outputs": {"face", "core", "outputs"},
    "study": {"face", "core", "outputs", "drivers", "study"},  # simulated drives of a study
    "drivers": {"face", "core", "drivers"},
    "app": set(LAYERS),
    "experiments": set(LAYERS),
}
HEAVY = ("open3d", "trimesh", "matplotlib", "serial")
STUDY = ("workbench.study",)

#: arrows that stay by design: the Open3D baselines (SOR, ROR, DESIGN §4) reach Open3D through the
#: one adapter, imported inside the one function that runs them (`_cloud.open3d_kept`), never at
#: module level
ALLOWED: set[tuple[str, str, str]] = {
    ("layer", "workbench/filters/_cloud.py", "workbench.io.o3d"),
}

#: today's wrong arrows as (rule, file, imported module); delete an entry when its fix lands: the
#: test fails on a violation not listed here AND on an entry that is no longer a violation
KNOWN_VIOLATIONS: set[tuple[str, str, str]] = set()


def _under(name: str, prefixes: tuple[str, ...]) -> bool:
    return any(name == p or name.startswith(p + ".") for p in prefixes)


def layer_of(name: str) -> str | None:
    """The layer of module `name`, or None (a module of no layer breaks the contract)."""
    if name == "workbench":
        return "face"
    found = [layer for layer, prefixes in LAYERS.items() if _under(name, prefixes)]
    return found[0] if len(found) == 1 else None


def module_name(path: Path, root: Path = ROOT) -> str:
    parts = list(path.relative_to(root).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


def _import_module_target(call: ast.Call) -> tuple[str, bool] | None:
    """The module an ``importlib.import_module(...)`` / ``__import__(...)`` call names: (name,
    exact) for a string constant, (prefix, False) for an f-string that starts with one."""
    func = call.func
    called = func.attr if isinstance(func, ast.Attribute) else getattr(func, "id", None)
    if called not in ("import_module", "__import__") or not call.args:
        return None
    arg = call.args[0]
    if isinstance(arg, ast.Constant) and isinstance(arg.value, str):
        return arg.value, True
    if isinstance(arg, ast.JoinedStr) and arg.values and isinstance(arg.values[0], ast.Constant):
        prefix = str(arg.values[0].value).rstrip(".")
        return (prefix, False) if prefix else None
    return None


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
            elif isinstance(child, ast.Call) and (target := _import_module_target(child)):
                mod, exact = target
                if exact:
                    found.append((child.lineno, mod, top))
                else:
                    under = sorted(k for k in known if k.startswith(mod + "."))
                    found.extend((child.lineno, k, top) for k in under or [mod])
            typing_only = isinstance(child, ast.If) and "TYPE_CHECKING" in ast.unparse(child.test)
            function = isinstance(child, ast.FunctionDef | ast.AsyncFunctionDef | ast.Lambda)
            visit(child, top and not (function or typing_only))

    visit(ast.parse(source), True)
    return found


def check(name: str, found: list[tuple[int, str, bool]]) -> dict[str, list[tuple[int, str]]]:
    """The rule each import breaks (rule -> [(line, imported module)]); cycles are separate."""
    broken: dict[str, list[tuple[int, str]]] = {}
    mine = layer_of(name)
    for line, mod, top in found:
        rules = []
        project = _under(mod, ("workbench", "drivers", "experiments"))
        theirs = layer_of(mod) if project else None
        if mine is None:
            rules.append("no-layer")
        elif project and theirs is not None and theirs not in MAY_IMPORT[mine]:
            rules.append("app" if theirs == "app" else "layer")
        if mine == "core" and top and _under(mod, HEAVY):
            rules.append("core-heavy")
        if mine != "drivers" and _under(mod, ("serial",)):
            rules.append("serial")
        if mine in ("core", "drivers") and _under(mod, STUDY):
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
        if layer_of(name) is None:
            violations.add(("no-layer", rel, name))
        found = imports(path.read_text(), name, path.name == "__init__.py", known)
        for rule, hits in check(name, found).items():
            for line, mod in hits:
                violations.add((rule, rel, mod))
                LINES[(rule, rel, mod)] = line
        graph[name] = {m for _, m, _ in found if m in known and m != name}
    files_of = {module_name(p, root): p.relative_to(root).as_posix() for p in files}
    for a, b in cycles(graph):
        violations.add(("cycle", files_of[a], b))
    return violations


LINES: dict[tuple[str, str, str], int] = {}
#: no-layer: every module belongs to a layer; layer: an arrow its layer may not draw; app:
#: nothing outside the app imports it; core-heavy: no open3d/trimesh/matplotlib/serial at module
#: level in core; serial: only drivers import it; study: no study in core or drivers; cycle: no
#: import cycle between files
RULES = ("no-layer", "layer", "app", "core-heavy", "serial", "study", "cycle")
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


def test_every_module_of_the_tree_has_a_layer() -> None:
    files = [p for pkg in PACKAGES for p in (ROOT / pkg).rglob("*.py")]
    assert len(files) > 200
    assert [module_name(p) for p in files if layer_of(module_name(p)) is None] == []


@pytest.mark.parametrize(
    ("name", "source", "rule"),
    [
        ("workbench.filters.daf", "from workbench.app.config import X", "app"),
        ("workbench.io.ply", "def f():\n    from workbench.app import rig", "app"),
        ("drivers.sim.rays", "def f():\n    from workbench.app import config", "app"),
        ("workbench.maps.tiles", "import drivers.sim.scene", "layer"),
        ("workbench.filters.daf", "from ..io import save", "layer"),
        ("workbench.viz.plots", "import drivers.lms2xx", "layer"),
        ("drivers.recording", "from workbench.io import load_range_log", "layer"),
        ("workbench.maps.pipeline", "importlib.import_module('workbench.io.las')", "layer"),
        ("workbench.maps.pipeline", "import_module(f'workbench.io.{n}')", "layer"),
        ("workbench.metrics", "import open3d as o3d", "core-heavy"),
        ("workbench.scan", "if True:\n    from matplotlib import pyplot", "core-heavy"),
        ("workbench.io.ply", "import serial.tools", "serial"),
        ("drivers.acquire", "from workbench.study import grid", "study"),
        ("workbench.rangelog", "def f():\n    import workbench.study.compare", "study"),
        ("workbench.helpers", "import numpy", "no-layer"),
    ],
)
def test_each_rule_can_fail(name: str, source: str, rule: str) -> None:
    known = {"workbench.io", "workbench.io.las", "workbench.app.config", "workbench.study.grid"}
    found = imports(source, name, False, known)
    assert rule in check(name, found), (name, source, check(name, found))


@pytest.mark.parametrize(
    ("name", "source"),
    [
        ("workbench.filters.sor", "def f():\n    import open3d"),  # lazily: allowed
        ("workbench.metrics", "from workbench.scan import Label"),
        ("drivers.recording", "from workbench.rangelog import load_range_log"),
        ("drivers.recording", "from workbench.messages import Encoded"),
        ("workbench.app.commands.demo", "from workbench.study import compare; import drivers"),
        ("experiments.paper", "from workbench.app.root import build_map"),
        ("drivers.lms2xx.client", "import serial"),
        ("workbench.scan", "from typing import TYPE_CHECKING\nif TYPE_CHECKING:\n  import open3d"),
    ],
)
def test_right_arrows_pass(name: str, source: str) -> None:
    assert check(name, imports(source, name, False, {"workbench.study.compare"})) == {}


def test_a_cycle_is_found_inside_functions_too() -> None:
    a = imports("def f():\n    import workbench.maps.b", "workbench.maps.a", False, set())
    b = imports("from workbench.maps import a", "workbench.maps.b", False, {"workbench.maps.a"})
    graph = {"workbench.maps.a": {m for _, m, _ in a}, "workbench.maps.b": {m for _, m, _ in b}}
    assert cycles(graph) == {
        ("workbench.maps.a", "workbench.maps.b"),
        ("workbench.maps.b", "workbench.maps.a"),
    }


def test_a_cycle_is_found() -> None:
    graph = {"drivers.a": {"drivers.b"}, "drivers.b": {"drivers.c"}, "drivers.c": {"drivers.a"}}
    graph["drivers.d"] = {"drivers.a"}
    assert cycles(graph) == {("drivers.a", "drivers.b"), ("drivers.b", "drivers.c")} | {
        ("drivers.c", "drivers.a")
    }
