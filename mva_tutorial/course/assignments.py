"""Student versions of the notebooks: exercises with gaps, for a course.

``python -m mva_tutorial assignments build --out DIR [--notebooks 01,03]``

The master notebooks in ``notebooks/`` mark each exercise the way nbgrader does: the body of
the student's function sits between ``### BEGIN SOLUTION`` and ``### END SOLUTION`` in a cell
with nbgrader metadata ``{"solution": true, "grade_id": <exercise>, ...}``, and the next cell,
``{"grade": true, "locked": true, ...}``, runs ``checks.check_<exercise>(fn)``
(:mod:`mva_tutorial.course.checks`). For the student version every solution region becomes::

    # YOUR CODE HERE
    raise NotImplementedError()

(indented like the region; markdown regions, the written questions, become
``YOUR ANSWER HERE``), every ``### BEGIN HIDDEN TESTS`` ... ``### END HIDDEN TESTS`` region
of a check cell is removed, every output is cleared, and the exercise and check cells get
the tag ``raises-exception``: nbval then accepts the ``NotImplementedError`` of an unfilled
exercise, so a student notebook still runs from top to bottom (``pytest --nbval-lax
<notebook>``) and stops only at its exercise cells. Notebooks without exercises are copied
with their outputs cleared. The markers and their parser are in :mod:`mva_tutorial.course.markers`.

This is a small nbformat-only stand-in for ``nbgrader generate_assignment``, which reads the
same markers and metadata (so instructors who use nbgrader can use it instead; see
docs/course.md). Nothing here needs nbgrader.

``python -m mva_tutorial assignments grade SUBMISSIONS_DIR --out grades.csv`` grades the
students' exercises, their code isolated from the grader (:mod:`mva_tutorial.course.grading`).
"""

from __future__ import annotations

import argparse
import copy
import importlib.util
import os
import sys
from dataclasses import dataclass, field
from pathlib import Path

import nbformat

from ..files import atomic_write_text
from ..progress import add_quiet_argument
from .markers import (
    BEGIN,
    END,
    MASTER_DIR,
    nbgrader_meta,
    strip_hidden_tests,
    strip_solution,
)

__all__ = ["build", "main", "make_student_notebook", "StudentNotebook", "TAG"]

TAG = "raises-exception"


@dataclass
class StudentNotebook:
    """What :func:`make_student_notebook` did to one notebook."""

    name: str
    exercises: list[str] = field(default_factory=list)  # grade_ids of the solution cells
    checks: list[str] = field(default_factory=list)  # grade_ids of the check cells
    questions: list[str] = field(default_factory=list)  # grade_ids of the written answers
    hidden: int = 0  # hidden-test regions removed


def _where(name: str, index: int) -> str:
    return f"{name}, cell {index}"


def _is_check_cell(cell) -> bool:
    meta = nbgrader_meta(cell)
    return cell.cell_type == "code" and (bool(meta.get("grade")) and not meta.get("solution")
                                         or "checks.check_" in cell.source)


def _tag(cell) -> None:
    tags = cell.metadata.setdefault("tags", [])
    if TAG not in tags:
        tags.append(TAG)


def make_student_notebook(nb: nbformat.NotebookNode, name: str = "notebook"
                          ) -> tuple[nbformat.NotebookNode, StudentNotebook]:
    """The student version of a master notebook (a new object; ``nb`` is not changed).

    Raises ``ValueError`` for unbalanced markers, or for a solution region in a cell without
    nbgrader solution metadata (``nbgrader generate_assignment`` would reject it too).
    """
    nb = copy.deepcopy(nb)
    info = StudentNotebook(name)
    for i, cell in enumerate(nb.cells):
        if cell.cell_type == "code":
            cell.outputs, cell.execution_count = [], None
        src, regions = strip_solution(cell.source, cell.cell_type, _where(name, i))
        meta = nbgrader_meta(cell)
        if regions:
            if not meta.get("solution"):
                raise ValueError(
                    f"{_where(name, i)} has a solution region but no nbgrader metadata "
                    '{"solution": true, "grade_id": ...}; add it to the cell (the metadata of '
                    "the other exercise cells shows the form) or mark the cell in nbgrader's "
                    "Create Assignment toolbar")
            cell.source = src
            if cell.cell_type == "code":
                info.exercises.append(str(meta.get("grade_id", f"cell{i}")))
                _tag(cell)
            else:
                info.questions.append(str(meta.get("grade_id", f"cell{i}")))
        elif meta.get("solution") and cell.cell_type == "code":
            raise ValueError(f"{_where(name, i)} is an nbgrader solution cell without a "
                             f"'{BEGIN}' ... '{END}' region: the students would see the answer")
        if cell.cell_type == "code":
            src, hidden = strip_hidden_tests(cell.source, _where(name, i))
            if hidden:
                cell.source, info.hidden = src, info.hidden + hidden
        if _is_check_cell(cell):
            _tag(cell)
            info.checks.append(str(meta.get("grade_id", f"cell{i}")))
    return nb, info


def _write_atomic(nb: nbformat.NotebookNode, path: Path) -> None:
    atomic_write_text(path, nbformat.writes(nb) + "\n")  # the umask's mode, not 0600


def _select(source: Path, notebooks: list[str] | None) -> list[Path]:
    paths = sorted(source.glob("[0-9][0-9]_*.ipynb"))
    if not paths:
        raise ValueError(f"no notebooks NN_*.ipynb in {source}")
    if notebooks is None:
        return paths
    chosen = []
    for key in notebooks:
        hits = [p for p in paths if p.name.startswith(key) or p.stem == key]
        if not hits:
            raise ValueError(f"no notebook matches {key!r} in {source}; have "
                             f"{', '.join(p.name[:2] for p in paths)}")
        chosen += [p for p in hits if p not in chosen]
    return chosen


def build(out: str | Path, notebooks: list[str] | None = None,
          source: str | Path = MASTER_DIR) -> list[StudentNotebook]:
    """Write the student version of each master notebook into ``out``.

    Args:
        out: the folder to write into (created if needed); never the master folder.
        notebooks: prefixes such as ``["01", "03"]`` (default: every ``NN_*.ipynb``).
        source: the folder of master notebooks (default: the repository's ``notebooks/``).

    Returns:
        One :class:`StudentNotebook` per notebook written, in order.
    """
    source, out = Path(source).resolve(), Path(out).resolve()
    if out == source:
        raise ValueError(f"--out {out} is the folder of the master notebooks; choose another "
                         "folder (the masters would be overwritten by the student versions)")
    paths = _select(source, notebooks)
    results = []
    for p in paths:  # convert everything first: nothing is written if one notebook is bad
        nb, info = make_student_notebook(nbformat.read(p, as_version=4), p.name)
        results.append((nb, info))
    out.mkdir(parents=True, exist_ok=True)
    for nb, info in results:
        _write_atomic(nb, out / info.name)
    return [info for _, info in results]


def _nbgrader_note() -> str:
    return ("nbgrader is installed: to manage the course with it, copy the master notebooks to "
            "<course>/source/<assignment>/ and run `nbgrader generate_assignment <assignment>` "
            "(it reads the same ### BEGIN/END SOLUTION markers and cell metadata), then "
            "`nbgrader autograde` on the submissions; the check cells are its graded tests.")


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="python -m mva_tutorial assignments",
                                     description=__doc__.split("\n\n")[0])
    sub = parser.add_subparsers(dest="command", required=True)
    b = sub.add_parser("build", help="write the student notebooks")
    b.add_argument("--out", default="notebooks_student", help="folder to write into")
    b.add_argument("--notebooks", default=None,
                   help="comma-separated notebook numbers, e.g. 01,03 (default: all)")
    b.add_argument("--source", default=str(MASTER_DIR), help="folder of the master notebooks")
    g = sub.add_parser("grade", help="grade the students' exercises into a CSV")
    add_quiet_argument(g)
    g.add_argument("submissions", help="folder with one folder of notebooks per student")
    g.add_argument("--out", default="grades.csv", help="the CSV to write")
    g.add_argument("--timeout", type=float, default=60.0,
                   help="seconds each exercise may run (default 60)")
    g.add_argument("--written", default=None,
                   help="CSV student,grade_id,points of the hand-graded written answers")
    g.add_argument("--source", default=str(MASTER_DIR), help="folder of the master notebooks")
    g.add_argument("--jobs", type=int, default=max(1, (os.cpu_count() or 1)),
                   help="students graded at once (default: the number of cores)")
    g.add_argument("--isolation", default="auto", choices=("auto", "namespaces", "limits"),
                   help="how the students' code is isolated (docs/course.md; default auto)")
    g.add_argument("--secret", default=None,
                   help="file holding the instructor's secret for the hidden cases (default: "
                        "the environment variable MVA_GRADER_SECRET, else none)")
    g.add_argument("--resume", action="store_true",
                   help="keep the students --out already holds in full (a killed run)")
    args = parser.parse_args(argv)
    if args.command == "grade":
        return _grade_main(args)
    keys = None if args.notebooks is None else [k.strip() for k in args.notebooks.split(",")
                                                if k.strip()]
    try:
        infos = build(args.out, keys, args.source)
    except OSError as exc:
        print(f"error: cannot write the student notebooks to {args.out}: "
              f"{exc.strerror or exc}; choose a folder you can write", file=sys.stderr)
        return 2
    except ValueError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    for info in infos:
        what = (f"{len(info.exercises)} exercise{'s' if len(info.exercises) != 1 else ''} "
                f"({', '.join(info.exercises)})" if info.exercises else "no exercises")
        if info.questions:
            what += f", {len(info.questions)} written ({', '.join(info.questions)})"
        print(f"  {info.name}: {what}")
    total = sum(len(i.exercises) for i in infos)
    questions = sum(len(i.questions) for i in infos)
    print(f"wrote {len(infos)} student notebook{'s' if len(infos) != 1 else ''} with {total} "
          f"exercise{'s' if total != 1 else ''} and {questions} "
          f"written question{'s' if questions != 1 else ''} to {out}/")
    print("students check each exercise with the cell after it (mva_tutorial.course.checks); "
          f"`pytest --nbval-lax --nbval-current-env {out}` runs the notebooks, stopping only "
          "at unfilled exercises")
    if importlib.util.find_spec("nbgrader") is not None:
        print(_nbgrader_note())
    return 0


def _secret(path: str | None) -> bytes | None:
    if path is not None:
        try:
            return Path(path).read_bytes().strip()
        except OSError as exc:
            raise ValueError(f"--secret {path}: {exc.strerror or exc}") from None
    value = os.environ.get("MVA_GRADER_SECRET")
    return value.encode() if value else None


def _grade_main(args) -> int:
    from .grading import grade, totals
    from .grading_sandbox import isolation, isolation_warning

    def progress(student, rows, done, total):
        (points, most, pending), = totals(rows).values()
        more = f", {pending} written answers to grade by hand" if pending else ""
        print(f"  [{done}/{total}] {student}: {points:g} / {most:g}{more}", flush=True)

    try:
        mode = isolation(args.isolation)
        warning = isolation_warning(mode)
        if warning:
            print(warning, file=sys.stderr)
        rows = grade(args.submissions, args.out, args.source, args.timeout, args.written,
                     jobs=args.jobs, isolation=mode, secret=_secret(args.secret),
                     resume=args.resume, progress=progress,
                     hide=(args.secret,) if args.secret else ())
    except (ValueError, OSError) as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    print(f"wrote {len(rows)} rows to {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
