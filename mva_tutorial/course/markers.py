"""The nbgrader markers of the master notebooks and the one parser of their regions.

An exercise's solution sits between ``### BEGIN SOLUTION`` and ``### END SOLUTION`` in a cell
with nbgrader metadata ``{"solution": true, "grade_id": ...}``; a check cell's hidden tests sit
between ``### BEGIN HIDDEN TESTS`` and ``### END HIDDEN TESTS``. :func:`strip_regions` removes
the regions of one kind (markers included) and puts a stub in their place;
:mod:`mva_tutorial.course.assignments` builds the student copies with it and
:mod:`mva_tutorial.course.grading` recognises the handed-out stubs with it.

>>> strip_solution("def f(x):\\n    ### BEGIN SOLUTION\\n    return x\\n    ### END SOLUTION")
('def f(x):\\n    # YOUR CODE HERE\\n    raise NotImplementedError()', 1)
>>> strip_hidden_tests("check(f)\\n### BEGIN HIDDEN TESTS\\ncheck(f, hidden=True)\\n"
...                    "### END HIDDEN TESTS")
('check(f)', 1)
"""

from __future__ import annotations

from collections.abc import Sequence

from ..paths import notebook_dir

__all__ = ["CODE_STUB", "MARKDOWN_STUB", "MASTER_DIR", "nbgrader_meta", "strip_hidden_tests",
           "strip_regions", "strip_solution"]

BEGIN, END = "### BEGIN SOLUTION", "### END SOLUTION"
BEGIN_HIDDEN, END_HIDDEN = "### BEGIN HIDDEN TESTS", "### END HIDDEN TESTS"
CODE_STUB = ("# YOUR CODE HERE", "raise NotImplementedError()")
MARKDOWN_STUB = ("YOUR ANSWER HERE",)
MASTER_DIR = notebook_dir()
"""The folder of the master notebooks (the ones with the solutions): the checkout's
``notebooks/``, or the wheel's bundled copy."""


def nbgrader_meta(cell) -> dict:
    """The cell's ``metadata["nbgrader"]`` dict (empty when absent or not a dict)."""
    meta = cell.get("metadata", {}).get("nbgrader", {})
    return meta if isinstance(meta, dict) else {}


def strip_regions(source: str, begin: str, end: str, stub: Sequence[str] = (),
                  where: str = "cell") -> tuple[str, int]:
    """Replace every ``begin`` ... ``end`` region of ``source`` (marker lines included) by the
    ``stub`` lines, indented like the ``begin`` line.

    A marker is a line that holds only it (surrounding blanks allowed). Returns ``(new source,
    number of regions)``. Unbalanced or nested markers raise ``ValueError`` naming ``where``.
    """
    out, inside, regions = [], False, 0
    for line in source.splitlines():
        marker = line.strip()
        if marker == begin:
            if inside:
                raise ValueError(f"{where}: nested '{begin}' (close the first region with "
                                 f"'{end}')")
            inside, regions = True, regions + 1
            indent = line[: len(line) - len(line.lstrip())]
            out += [indent + s for s in stub]
        elif marker == end:
            if not inside:
                raise ValueError(f"{where}: '{end}' without a '{begin}' before it")
            inside = False
        elif not inside:
            out.append(line)
    if inside:
        raise ValueError(f"{where}: '{begin}' is never closed by '{end}'")
    return "\n".join(out), regions


def strip_solution(source: str, cell_type: str = "code", where: str = "cell") -> tuple[str, int]:
    """Replace every ``### BEGIN SOLUTION`` ... ``### END SOLUTION`` region by the stub
    (:data:`CODE_STUB` in a code cell, :data:`MARKDOWN_STUB` in a markdown cell), indented
    like the ``BEGIN`` line as nbgrader's ``ClearSolutions`` does. Returns ``(new source,
    number of regions)``; see :func:`strip_regions`."""
    stub = CODE_STUB if cell_type == "code" else MARKDOWN_STUB
    return strip_regions(source, BEGIN, END, stub, where)


def strip_hidden_tests(source: str, where: str = "cell") -> tuple[str, int]:
    """Remove every ``### BEGIN HIDDEN TESTS`` ... ``### END HIDDEN TESTS`` region (markers
    included), as nbgrader's ``ClearHiddenTests`` does. Returns ``(new source, regions)``."""
    return strip_regions(source, BEGIN_HIDDEN, END_HIDDEN, (), where)
