"""The staged package and the isolation choice of the grader's children."""

import os
import subprocess
import sys

import pytest

from mva_tutorial.course import grading_sandbox as sandbox
from mva_tutorial.course.grading_child import REFERENCE_MARK


def _run_in(pkg, code):
    env = {**os.environ, "PYTHONPATH": str(pkg)}
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          env=env, cwd=pkg, timeout=120)


def test_the_staged_packages_answers_raise_and_the_rest_works(tmp_path):
    pkg = sandbox.stage_package(tmp_path, ["mva_tutorial.ops.symmetry:closure",
                                           "mva_tutorial.models.dnp:DepthPoseModel.lift_from"])
    res = _run_in(pkg, "import mva_tutorial, torch\n"
                       "from mva_tutorial.ops import symmetry\n"
                       "from mva_tutorial.models.dnp import DepthPoseModel\n"
                       "print(mva_tutorial.__file__)\n"
                       "print(symmetry.TYPES)\n"
                       "try:\n    symmetry.closure(torch.zeros(1, 3), 'identity')\n"
                       "except RuntimeError as e:\n    print(e)\n"
                       "import inspect\nprint('return' in inspect.getsource(symmetry.closure))\n")
    assert res.returncode == 0, res.stderr
    first, types, error, has_return = res.stdout.strip().splitlines()
    assert first.startswith(str(tmp_path)) and "identity" in types
    assert error.startswith(REFERENCE_MARK) and "symmetry.closure" in error
    assert has_return == "False"


def test_an_unknown_function_to_stage_is_an_error(tmp_path):
    with pytest.raises(ValueError, match="no such function"):
        sandbox.stage_package(tmp_path, ["mva_tutorial.ops.symmetry:no_such_thing"])


def test_isolation_choices():
    assert sandbox.isolation("limits") == "limits"
    assert sandbox.isolation("auto") in ("namespaces", "limits")
    with pytest.raises(ValueError, match="auto, namespaces or limits"):
        sandbox.isolation("docker")
    assert sandbox.isolation_warning("namespaces") == ""
    assert "not isolated" in sandbox.isolation_warning("limits")


def test_private_ancestors_are_folders_others_cannot_enter():
    for anc, needed in sandbox.private_ancestors():
        assert needed.startswith(anc + "/") and not os.stat(anc).st_mode & 0o001
