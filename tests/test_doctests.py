"""The runnable examples in the package's docstrings (``>>>``) run and print what they say."""

import doctest
import importlib
import pkgutil

import pytest

import mva_tutorial


def _modules_with_examples() -> list[str]:
    names = []
    for info in pkgutil.walk_packages(mva_tutorial.__path__, "mva_tutorial."):
        if info.name.endswith("__main__"):
            continue
        spec = importlib.util.find_spec(info.name)
        if spec and spec.origin and ">>> " in open(spec.origin, encoding="utf-8").read():
            names.append(info.name)
    return names


MODULES = _modules_with_examples()


def test_some_modules_have_examples():
    geometry = {"mva_tutorial." + m for m in ("ops.camera", "ops.grid", "ops.pixels", "ops.splat",
                                             "ops.symmetry", "ops.voxels", "models.unet2d")}
    assert geometry | {"mva_tutorial.evaluation.paper_numbers"} <= set(MODULES)


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name):
    result = doctest.testmod(importlib.import_module(name), optionflags=doctest.ELLIPSIS)
    assert result.attempted > 0 and result.failed == 0, result
