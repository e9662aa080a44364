"""The guard of the checkers (mva_tutorial.course.checks.guard) and the comparison machinery
(mva_tutorial.course.checks.core), tested directly; tests/test_grading.py runs the guard through
every exercise's checker."""

import pytest
import torch

from mva_tutorial.course import checks
from mva_tutorial.course.checks import core, guard
from mva_tutorial.ops import splat, symmetry


def test_forbid_swaps_the_reference_everywhere_and_restores_it():
    original = symmetry.closure
    with guard.forbid("closure") as hits:
        assert symmetry.closure is not original and checks.symmetry.closure is not original
        with pytest.raises(guard.ReferenceUsed, match="use your own implementation"):
            symmetry.closure(torch.zeros(3), "rot2_z")
    assert hits == ["mva_tutorial.ops.symmetry.closure"]
    assert symmetry.closure is original and checks.symmetry.closure is original


def test_forbid_reaches_the_students_globals():
    original = splat.cell_weights
    glob = {"cell_weights": original}
    fn = eval("lambda p, r: cell_weights(p, r)", glob)
    with guard.forbid("cell_weights", fn):
        assert glob["cell_weights"] is not original
    assert glob["cell_weights"] is original


@pytest.mark.parametrize("check, reference", [(checks.check_closure, symmetry.closure),
                                              (checks.check_aggregate, splat.aggregate),
                                              (checks.check_cell_weights, splat.cell_weights)])
def test_the_reference_itself_handed_in_fails(check, reference):
    with pytest.raises(checks.CheckFailed, match="use your own implementation"):
        check(reference)


def test_call_turns_stubs_crashes_and_non_functions_into_check_failed():
    def stub(x):
        raise NotImplementedError()

    def crash(x):
        return 1 / 0

    with pytest.raises(checks.CheckFailed, match="not implemented yet"):
        guard.call("check_x", stub, (torch.zeros(2),), "case", ("x",))
    with pytest.raises(checks.CheckFailed, match="raised ZeroDivisionError on case 'c' "
                                                 r"\(x \(2,\) float32\)"):
        guard.call("check_x", crash, (torch.zeros(2),), "c", ("x",))
    with pytest.raises(checks.CheckFailed, match="expected your function"):
        guard.call("check_x", 3, (), "c", ())


def test_call_hands_the_student_copies_of_the_inputs():
    x = torch.zeros(3)
    guard.call("check_x", lambda t: t.add_(1), (x,), "c", ("t",))
    assert x.eq(0).all()


def test_compare_names_the_first_difference_and_the_matching_mistake():
    exp = torch.tensor([1.0, 2.0, 3.0])
    core.compare("check_x", "y", exp.clone(), exp, "c", "inputs")  # equal: no error
    hint = core.Mistake("halved", wrong=exp / 2)
    with pytest.raises(checks.CheckFailed) as info:
        core.compare("check_x", "y", exp / 2, exp, "c", "inputs", [hint])
    msg = str(info.value)
    assert "at index (0,): expected 1, got 0.5 (3 of 3 entries differ)" in msg
    assert "Likely mistake: halved" in msg
    with pytest.raises(checks.CheckFailed, match=r"expected shape \(3,\), got \(1, 3\)"):
        core.compare("check_x", "y", exp[None], exp, "c", "inputs")
    with pytest.raises(checks.CheckFailed, match="should be a tensor, got str"):
        core.compare("check_x", "y", "nope", exp, "c", "inputs")


def test_unpack_and_describe():
    assert core.unpack("check_x", (1, 2), 2, "a, b", "c") == (1, 2)
    with pytest.raises(checks.CheckFailed, match=r"should return 2 values \(a, b\), got a int"):
        core.unpack("check_x", 1, 2, "a, b", "c")
    assert core.describe((torch.zeros(2, 3, dtype=torch.float64), "rot4_z"), ("p", "s")) == \
        "p (2, 3) float64, s='rot4_z'"
