"""The house rules of the package's layout (docs/DESIGN.md section 4, docs/package.md), read
from its source: one folder a concern, the layers imported only downwards, no import circle,
no module importing a private name of another, none over 400 lines, no function over 60."""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "mva_tutorial"
MAX_TOP_LEVEL = 8  # modules directly in mva_tutorial/, outside the subpackages
MAX_LINES = 400  # the house style's small modules
MAX_FUNCTION_LINES = 60  # a function reads on one screen, docstring included

# The layers, lowest first: a module imports only from its own layer and the ones below it.
LAYERS = ("base", "ops", "data", "models", "viz", "training", "evaluation", "course", "publish",
          "command line")
BASE = {"mva_tutorial.paths", "mva_tutorial.version", "mva_tutorial.progress",
        "mva_tutorial.files", "mva_tutorial.namespace", "mva_tutorial.user_errors"}
COMMAND_LINE = {"mva_tutorial", "mva_tutorial.__main__"}  # and every package's cli / __main__


def _module_name(path: Path) -> str:
    parts = list(path.relative_to(ROOT.parent).with_suffix("").parts)
    return ".".join(parts[:-1] if parts[-1] == "__init__" else parts)


MODULES = {_module_name(p): p for p in sorted(ROOT.rglob("*.py"))}


def _absolute(module: str | None, level: int, current: str, is_package: bool) -> str:
    if level == 0:
        return module or ""
    base = current.split(".")
    if not is_package:
        base = base[:-1]
    if level > 1:
        base = base[: len(base) - (level - 1)]
    return ".".join(base + ([module] if module else []))


def _imports(name: str) -> tuple[set[str], list[str]]:
    """(the package modules ``name`` imports, its private names imported from other modules)."""
    path = MODULES[name]
    tree = ast.parse(path.read_text(encoding="utf-8"))
    deps: set[str] = set()
    private: list[str] = []
    aliases: dict[str, str] = {}  # local name -> package module it is bound to
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            target = _absolute(node.module, node.level, name, path.name == "__init__.py")
            if not target.startswith("mva_tutorial"):
                continue
            for alias in node.names:
                full = f"{target}.{alias.name}"
                if full in MODULES:
                    deps.add(full)
                    aliases[alias.asname or alias.name] = full
                else:
                    deps.add(target)
                    if alias.name.startswith("_") and not alias.name.startswith("__"):
                        private.append(f"{target}.{alias.name}")
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name in MODULES:
                    deps.add(alias.name)
                    if alias.asname:
                        aliases[alias.asname] = alias.name
    for node in ast.walk(tree):  # module._name through an alias of a package module
        if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                and node.value.id in aliases and node.attr.startswith("_")
                and not node.attr.startswith("__")):
            private.append(f"{aliases[node.value.id]}.{node.attr}")
    deps.discard(name)
    return {d for d in deps if d in MODULES}, private


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """Strongly connected components with more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on_stack: set[str] = set()
    found: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                found.append(sorted(component))

    for v in graph:
        if v not in index:
            visit(v)
    return found


def test_the_walk_sees_the_package():
    assert {"mva_tutorial.ops.splat", "mva_tutorial.data.dataset",
            "mva_tutorial.course.checks.guard"} <= set(MODULES)
    deps, _ = _imports("mva_tutorial.ops.splat")
    assert "mva_tutorial.ops.symmetry" in deps and "mva_tutorial.ops.splat_kernels" in deps


def test_the_cycle_finder_finds_a_cycle():
    assert _cycles({"a": {"b"}, "b": {"c"}, "c": {"a"}, "d": {"a"}}) == [["a", "b", "c"]]
    assert _cycles({"a": {"b"}, "b": set()}) == []


def test_no_import_circle():
    graph = {name: _imports(name)[0] for name in MODULES}
    assert _cycles(graph) == []


def test_no_module_imports_a_private_name_of_another():
    offenders = {name: p for name in MODULES if (p := _imports(name)[1])}
    assert offenders == {}



def test_no_module_over_400_lines():
    sizes = {name: len(p.read_text(encoding="utf-8").splitlines()) for name, p in MODULES.items()}
    assert {n: s for n, s in sizes.items() if s > MAX_LINES} == {}


def long_functions(source: str, limit: int = MAX_FUNCTION_LINES) -> dict[str, int]:
    """``{name: lines}`` of the functions and methods of ``source`` over ``limit`` lines (from
    the ``def`` to the last line, docstring included; nested functions counted in theirs)."""
    return {n.name: n.end_lineno - n.lineno + 1 for n in ast.walk(ast.parse(source))
            if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef))
            and n.end_lineno - n.lineno + 1 > limit}


def test_the_length_check_sees_a_long_function():
    body = "".join(f"    x{i} = {i}\n" for i in range(60))
    assert long_functions(f"def short():\n    return 1\n\ndef long():\n{body}") == {"long": 61}


def test_no_function_over_60_lines():
    found = {f"{name}.{fn}": n for name, p in MODULES.items()
             for fn, n in long_functions(p.read_text(encoding="utf-8")).items()}
    assert found == {}, f"split these functions (each at most {MAX_FUNCTION_LINES} lines)"


def layer(name: str) -> str:
    """The layer of module ``name`` (dotted): the base modules, the command line (the package's
    namespace, ``__main__`` and every ``cli``), else its subpackage."""
    if name in BASE:
        return "base"
    if name in COMMAND_LINE or name.rsplit(".", 1)[-1] in ("cli", "__main__"):
        return "command line"
    sub = name.split(".")[1]
    if sub not in LAYERS:
        raise AssertionError(f"{name} is in no layer: put it in a subpackage of {LAYERS[1:-1]}")
    return sub


def test_the_layer_of_a_module():
    assert layer("mva_tutorial.ops.splat") == "ops"
    assert layer("mva_tutorial.data.cli") == "command line"
    assert layer("mva_tutorial.files") == "base"
    with pytest.raises(AssertionError, match="in no layer"):
        layer("mva_tutorial.somewhere_new")


def upward_imports(graph: dict[str, set[str]]) -> list[str]:
    """Every import of ``graph`` (module -> the package modules it imports) that goes up the
    layers."""
    rank = {name: i for i, name in enumerate(LAYERS)}
    return sorted(f"{name} ({layer(name)}) imports {dep} ({layer(dep)})"
                  for name, deps in graph.items() for dep in deps
                  if rank[layer(dep)] > rank[layer(name)])


def test_every_import_goes_down_the_layers():
    assert upward_imports({name: _imports(name)[0] for name in MODULES}) == []


def test_the_layering_check_sees_an_upward_import():
    graph = {"mva_tutorial.models.methods": {"mva_tutorial.training.run_config",
                                             "mva_tutorial.ops.symmetry"},
             "mva_tutorial.data.cli": {"mva_tutorial.training.run_config"},  # the command line
             "mva_tutorial.ops.grid": {"mva_tutorial.files"}}  # the base
    assert upward_imports(graph) == ["mva_tutorial.models.methods (models) imports "
                                     "mva_tutorial.training.run_config (training)"]


def test_at_most_eight_modules_outside_the_subpackages():
    top = sorted(p.name for p in ROOT.glob("*.py"))
    assert len(top) <= MAX_TOP_LEVEL, top
    assert {Path(n).stem for n in top} - {"__init__", "__main__"} == {
        n.split(".")[1] for n in BASE}
