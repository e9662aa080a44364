"""The packages' namespaces (mva_tutorial.namespace): every name of a package is the object
its module defines, every public name a module lists in ``__all__`` is in its package's
namespace, a name listed by two modules is refused, and importing a package imports none of
its heavy modules."""

from __future__ import annotations

import ast
import importlib
import pkgutil
import subprocess
import sys
from pathlib import Path

import pytest

from mva_tutorial.namespace import lazy_exports, module_exports, public_names

PACKAGES = ("ops", "data", "models", "viz", "training", "evaluation", "course")
ROOT = Path(__file__).resolve().parents[1] / "mva_tutorial"


def _defined_all(path: Path) -> list[str]:
    """The names of ``__all__`` that the module at ``path`` defines itself."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    defined = set()
    names: list[str] = []
    for node in tree.body:
        if isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            defined.add(node.name)
        elif isinstance(node, ast.Assign):
            for t in node.targets:
                if isinstance(t, ast.Name):
                    defined.add(t.id)
                    if t.id == "__all__":
                        names = list(ast.literal_eval(node.value))
        elif isinstance(node, ast.AnnAssign) and isinstance(node.target, ast.Name):
            defined.add(node.target.id)
    return [n for n in names if n in defined]


@pytest.mark.parametrize("package", PACKAGES)
def test_every_listed_name_is_its_modules_own(package):
    pkg = importlib.import_module(f"mva_tutorial.{package}")
    names = module_exports(pkg.__path__[0], pkg._MODULES)
    assert names, package
    for name, module in names.items():
        mod = importlib.import_module(f"mva_tutorial.{package}.{module}")
        assert getattr(pkg, name) is getattr(mod, name), (package, name)


@pytest.mark.parametrize("package", PACKAGES)
def test_every_public_name_of_a_module_is_in_its_package(package):
    pkg = importlib.import_module(f"mva_tutorial.{package}")
    subs = {m.name for m in pkgutil.iter_modules(pkg.__path__)}
    missing = []
    for path in sorted((ROOT / package).glob("*.py")):
        if path.stem.startswith("_") or path.stem in ("cli", "grading_child", "grading_wire",
                                                     "grading_sandbox", "allocator"):
            continue
        for name in _defined_all(path):
            if name != "main" and name not in subs and not hasattr(pkg, name):
                missing.append(f"{path.stem}.{name}")
    assert missing == []


def test_an_unknown_name_is_an_attribute_error():
    from mva_tutorial import ops

    with pytest.raises(AttributeError, match="'mva_tutorial.ops' has no attribute 'nope'"):
        ops.nope  # noqa: B018
    getattr_, dir_ = lazy_exports("mva_tutorial.ops", ("grid",))
    with pytest.raises(AttributeError):
        getattr_("lift")  # not a name of grid
    assert "sample_volume" in dir_()


def test_a_name_in_two_modules_lists_is_refused(tmp_path):
    (tmp_path / "a.py").write_text('__all__ = ["f", "main"]\n')
    (tmp_path / "b.py").write_text('__all__ = ["f"]\n')
    (tmp_path / "c.py").write_text('__all__ = ["c", "g"]\n')  # its own name: the module
    assert module_exports(tmp_path, ("a", "c")) == {"f": "a", "g": "c"}
    with pytest.raises(ValueError, match="'f' is in the __all__ of both 'a' and 'b'"):
        module_exports(tmp_path, ("a", "b"))
    assert public_names("x = 1") == []


def test_importing_the_ops_namespace_loads_no_heavy_module():
    code = ("import sys; import mva_tutorial.ops, mva_tutorial.training, mva_tutorial.course; "
            "print(' '.join(m for m in ('trimesh', 'matplotlib', 'pyrender', 'ipywidgets') "
            "if m in sys.modules))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True, timeout=120).stdout.strip()
    assert out == ""
