"""The nbgrader markers' one parser: solution regions become the stub (indented like the
marker), hidden-test regions disappear, unbalanced markers name the cell."""

import nbformat
import pytest

from mva_tutorial.course import assignments, grading, markers


def test_stub_keeps_the_indentation_and_markdown_gets_a_text_stub():
    src = "def f(x):\n    y = 1\n    ### BEGIN SOLUTION\n    return x + y\n    ### END SOLUTION\n"
    out, n = markers.strip_solution(src)
    assert n == 1
    assert out == "def f(x):\n    y = 1\n    # YOUR CODE HERE\n    raise NotImplementedError()"
    md, n = markers.strip_solution("Why?\n### BEGIN SOLUTION\nBecause.\n### END SOLUTION",
                                   "markdown")
    assert (md, n) == ("Why?\nYOUR ANSWER HERE", 1)


def test_hidden_tests_are_removed_with_their_markers_and_regions_are_counted():
    src = ("check(f)\n### BEGIN HIDDEN TESTS\ncheck(f, hidden=True)\n### END HIDDEN TESTS\n"
           "x = 1\n  ### BEGIN HIDDEN TESTS\n  y = 2\n  ### END HIDDEN TESTS")
    assert markers.strip_hidden_tests(src) == ("check(f)\nx = 1", 2)
    assert markers.strip_hidden_tests("no regions") == ("no regions", 0)


def test_strip_regions_takes_any_markers_and_stub():
    out, n = markers.strip_regions("a\n  <<\n  b\n  >>\nc", "<<", ">>", ("...",))
    assert (out, n) == ("a\n  ...\nc", 1)


@pytest.mark.parametrize("begin, end", [(markers.BEGIN, markers.END),
                                        (markers.BEGIN_HIDDEN, markers.END_HIDDEN)])
@pytest.mark.parametrize("shape, message", [("{b}\nx = 1\n", "never closed"),
                                            ("x = 1\n{e}\n", "without a"),
                                            ("{b}\n{b}\n{e}\n", "nested")])
def test_unbalanced_markers_are_refused_naming_the_cell(begin, end, shape, message):
    src = shape.format(b=begin, e=end)
    with pytest.raises(ValueError, match=message) as info:
        markers.strip_regions(src, begin, end, where="nb.ipynb, cell 3")
    assert str(info.value).startswith("nb.ipynb, cell 3: ")


def test_nbgrader_meta_is_a_dict_or_empty():
    cell = nbformat.v4.new_code_cell("x = 1")
    assert markers.nbgrader_meta(cell) == {}
    cell.metadata["nbgrader"] = "not a dict"
    assert markers.nbgrader_meta(cell) == {}
    cell.metadata["nbgrader"] = {"solution": True, "grade_id": "f"}
    assert markers.nbgrader_meta(cell) == {"solution": True, "grade_id": "f"}


def test_assignments_and_grading_use_the_same_markers():
    assert assignments.strip_solution is markers.strip_solution
    assert assignments.strip_hidden_tests is markers.strip_hidden_tests
    assert assignments.MASTER_DIR == grading.MASTER_DIR == markers.MASTER_DIR
