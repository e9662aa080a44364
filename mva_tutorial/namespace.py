"""A package's namespace, filled on first use: every public name of the package's modules is
importable from the package (``from mva_tutorial.ops import lift, closure``), and a module is
imported only when one of its names is asked for, so ``import mva_tutorial.ops.grid`` does not
pull in trimesh or matplotlib.

Each subpackage's ``__init__`` lists its names (name -> the module that defines it) and hands
them to :func:`lazy_exports`; ``tests/test_namespace.py`` checks every listed name against the
module that defines it and every public name of the modules against the list.

>>> from mva_tutorial import ops
>>> ops.closure.__module__
'mva_tutorial.ops.symmetry'
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Mapping


def lazy_exports(package: str, names: Mapping[str, str]) -> tuple[Callable, Callable]:
    """``(__getattr__, __dir__)`` for the package ``package`` (its ``__name__``) that resolve
    each of ``names`` (name -> module, relative to the package) on first use and keep it."""
    def __getattr__(name: str):
        module = names.get(name)
        if module is None:
            raise AttributeError(f"module {package!r} has no attribute {name!r}")
        value = getattr(importlib.import_module(f"{package}.{module}"), name)
        setattr(sys.modules[package], name, value)  # the next lookup is a plain attribute
        return value

    def __dir__() -> list[str]:
        return sorted(set(vars(sys.modules[package])) | set(names))

    return __getattr__, __dir__
