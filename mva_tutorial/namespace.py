"""A package's namespace, filled on first use: every public name of the package's modules is
importable from the package (``from mva_tutorial.ops import lift, closure``), and a module is
imported only when one of its names is asked for, so ``import mva_tutorial.ops.grid`` does not
pull in trimesh or matplotlib.

A module's public names are its ``__all__``, the one list of them. Each subpackage's
``__init__`` names its modules and hands them to :func:`lazy_exports`, which reads their
``__all__`` from the source (no import) the first time a name is looked up.
``tests/test_namespace.py`` checks every name against the module that defines it.

>>> from mva_tutorial import ops
>>> ops.closure.__module__
'mva_tutorial.ops.symmetry'
"""

from __future__ import annotations

import ast
import importlib
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

__all__ = ["lazy_exports", "module_exports", "public_names"]


def public_names(source: str) -> list[str]:
    """The ``__all__`` of a module's ``source``, as a literal list (``[]`` without one).

    >>> public_names('__all__ = ["lift", "aggregate"]\\ndef lift(): ...')
    ['lift', 'aggregate']
    """
    for node in ast.parse(source).body:
        if isinstance(node, ast.Assign) and any(isinstance(t, ast.Name) and t.id == "__all__"
                                                for t in node.targets):
            return list(ast.literal_eval(node.value))
    return []


def module_exports(folder: str | Path, modules: Sequence[str]) -> dict[str, str]:
    """``{name: module}`` of every name in the ``__all__`` of each of ``modules`` (files
    ``<folder>/<module>.py``), except ``main`` and names that are a module's own name (the
    package attribute ``train`` is the module ``train``, not its function).
    ``ValueError`` when two modules list the same name: a name means one object."""
    names: dict[str, str] = {}
    for module in modules:
        source = (Path(folder) / f"{module}.py").read_text(encoding="utf-8")
        for name in public_names(source):
            if name == "main" or name in modules:
                continue
            if names.setdefault(name, module) != module:
                raise ValueError(f"{name!r} is in the __all__ of both {names[name]!r} and "
                                 f"{module!r} in {folder}: list it where it is defined")
    return names


def lazy_exports(package: str, modules: Sequence[str]) -> tuple[Callable, Callable]:
    """``(__getattr__, __dir__)`` for the package ``package`` (its ``__name__``) that resolve
    each public name of its ``modules`` (relative to the package) on first use and keep it."""
    table: dict[str, str] = {}

    def names() -> dict[str, str]:
        if not table:
            table.update(module_exports(sys.modules[package].__path__[0], modules))
        return table

    def __getattr__(name: str):
        module = names().get(name) if not name.startswith("__") else None
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{module}"), name)
        setattr(sys.modules[package], name, value)  # the next lookup is a plain attribute
        return value

    def __dir__() -> list[str]:
        return sorted(set(vars(sys.modules[package])) | set(names()))

    return __getattr__, __dir__
