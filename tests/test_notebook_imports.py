"""Every name the notebooks take from the package resolves, without running them: the imports
(``from mva_tutorial.x import a``) and the attributes read through a module imported under a
name (``from mva_tutorial.evaluation import evaluate as ev`` ... ``ev.subset_indices``). The fast
loop's guard for the import paths the notebooks use; nbval runs the notebooks themselves."""

from __future__ import annotations

import ast
import importlib
import importlib.util
import json
from pathlib import Path

import pytest

NOTEBOOKS = sorted((Path(__file__).resolve().parents[1] / "notebooks").glob("*.ipynb"))


def _code(path: Path) -> str:
    cells = json.loads(path.read_text(encoding="utf-8"))["cells"]
    lines = []
    for cell in cells:
        if cell["cell_type"] == "code":
            src = "".join(cell["source"])
            lines.append("\n".join(ln for ln in src.splitlines()
                                   if not ln.lstrip().startswith(("%", "!"))))
    return "\n".join(lines)


def _is_module(name: str) -> bool:
    try:
        return importlib.util.find_spec(name) is not None
    except ModuleNotFoundError:
        return False


def package_names(source: str) -> set[tuple[str, str]]:
    """``(module, attribute)`` pairs of ``mva_tutorial`` that ``source`` uses."""
    tree = ast.parse(source)
    used: set[tuple[str, str]] = set()
    modules: dict[str, str] = {}  # local name -> mva_tutorial module
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom) and (node.module or "").startswith("mva_tutorial"):
            for alias in node.names:
                used.add((node.module, alias.name))
                full = f"{node.module}.{alias.name}"
                if _is_module(full):  # a submodule imported by name: its attributes count
                    modules[alias.asname or alias.name] = full
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if alias.name.startswith("mva_tutorial"):
                    modules[alias.asname or alias.name.split(".")[0]] = (
                        alias.name if alias.asname else "mva_tutorial")
    for node in ast.walk(tree):
        if (isinstance(node, ast.Attribute) and isinstance(node.value, ast.Name)
                and node.value.id in modules):
            used.add((modules[node.value.id], node.attr))
    return used


def test_the_reader_finds_imports_and_attributes():
    src = ("from mva_tutorial.evaluation import evaluate as ev\n"
           "from mva_tutorial.ops.splat import lift\n"
           "import mva_tutorial\nx = ev.subset_indices\nmva_tutorial.load_pretrained('ours')")
    assert package_names(src) == {("mva_tutorial.evaluation", "evaluate"),
                                  ("mva_tutorial.ops.splat", "lift"),
                                  ("mva_tutorial.evaluation.evaluate", "subset_indices"),
                                  ("mva_tutorial", "load_pretrained")}


@pytest.mark.parametrize("path", NOTEBOOKS, ids=lambda p: p.stem[:2])
def test_every_package_name_a_notebook_uses_resolves(path):
    missing = []
    for module, attr in sorted(package_names(_code(path))):
        try:
            obj = importlib.import_module(module)
        except ModuleNotFoundError:
            missing.append(module)
            continue
        if not hasattr(obj, attr):
            try:  # a submodule not imported by its package
                importlib.import_module(f"{module}.{attr}")
            except ModuleNotFoundError:
                missing.append(f"{module}.{attr}")
    assert missing == [], f"{path.name} uses names the package does not have"
