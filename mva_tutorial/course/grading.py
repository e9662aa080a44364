"""Grade students' notebooks exercise by exercise: the student's code in an isolated child, the
master's check in the grader.

``python -m mva_tutorial assignments grade SUBMISSIONS_DIR --out grades.csv [--timeout 60]
[--written scores.csv] [--secret FILE] [--jobs N] [--resume] [--isolation auto]``

``SUBMISSIONS_DIR`` holds one folder per student with that student's notebooks under their
original file names. For every exercise of the master notebooks (a solution cell, ``grade_id``
``<exercise>``, and its check cell ``check_<exercise>``), the student's exercise cells of that
notebook run in order in a child process (:mod:`.grading_sandbox`, :mod:`.grading_child`) and
the **master's** check cell, hidden tests included, runs here, calling the student's functions
through the child (:mod:`.grading_exercise`). The exercise scores its points when the check
passes and 0 otherwise, with the checker's message. A cell identical to the handed-out stub
scores 0 without running; a symbolic link, a notebook over :data:`MAX_NOTEBOOK_BYTES` or a
file that is not a notebook scores 0 before any code runs.

Written questions (markdown cells with nbgrader ``solution`` and ``grade``) are graded by hand
with the rubrics of docs/course.md: an empty answer scores 0, any other gets no points until
the instructor's scores are given with ``--written`` (a CSV ``student,grade_id,points``).

``grades.csv`` has the columns ``student,grade_id,points,max_points,message``, one row per
student and graded cell; ``points`` is empty for a written answer still to grade. It is
checked before grading, rewritten after each student (``resume=True`` keeps the finished ones)
and its cells are escaped against spreadsheet formulas (:func:`escape_cell`).
"""

from __future__ import annotations

import ast
import csv
import io
import multiprocessing
import os
import shutil
import tempfile
from concurrent.futures import ProcessPoolExecutor, as_completed
from dataclasses import dataclass
from pathlib import Path

import nbformat

from ..files import atomic_write_text
from .grading_exercise import Outcome, free_names, grade_exercise
from .grading_sandbox import isolation as isolation_mode
from .grading_sandbox import stage_package
from .markers import MARKDOWN_STUB, MASTER_DIR, nbgrader_meta, strip_solution

__all__ = ["check_out", "COLUMNS", "course_items", "escape_cell", "find_cell", "grade",
           "grade_student", "Item", "MAX_NOTEBOOK_BYTES", "read_submission", "run_exercise",
           "totals", "write_rows"]

COLUMNS = ("student", "grade_id", "points", "max_points", "message")
MAX_NOTEBOOK_BYTES = 20 * 2**20  # a submitted notebook larger than this is refused


@dataclass(frozen=True)
class Item:
    """One graded cell of the course."""

    notebook: str  # file name of the master notebook
    grade_id: str  # of the student's cell: the exercise id, or the written question's id
    points: float
    kind: str  # "code" or "written"
    check: str = ""  # the master's check cell (hidden tests included), for code
    stub: str = ""  # what the student copy holds in place of the solution


def course_items(source: str | Path = MASTER_DIR) -> list[Item]:
    """The graded cells of the master notebooks in ``source``, in notebook order."""
    items = []
    for path in sorted(Path(source).glob("[0-9][0-9]_*.ipynb")):
        cells = nbformat.read(path, as_version=4).cells
        for i, cell in enumerate(cells):
            meta = nbgrader_meta(cell)
            if not meta.get("solution"):
                continue
            gid = str(meta["grade_id"])
            stub = strip_solution(cell.source, cell.cell_type)[0]
            if cell.cell_type == "markdown":
                items.append(Item(path.name, gid, float(meta.get("points", 0)), "written",
                                  stub=stub))
                continue
            check = next((c for c in cells[i + 1:] if nbgrader_meta(c).get("grade_id") ==
                          f"check_{gid}"), None)
            if check is None:
                raise ValueError(f"{path.name}: exercise {gid!r} has no check cell "
                                 f"'check_{gid}'")
            items.append(Item(path.name, gid, float(nbgrader_meta(check).get("points", 0)), "code",
                              check=check.source, stub=stub))
    return items


def _norm(text: str) -> str:
    return "\n".join(line.rstrip() for line in text.strip().splitlines())


def _written_scores(path: str | Path | None) -> dict[tuple[str, str], float]:
    if path is None:
        return {}
    with open(path, newline="") as f:
        return {(r["student"], r["grade_id"]): float(r["points"]) for r in csv.DictReader(f)}


def _defines(cell) -> set[str]:
    try:
        tree = ast.parse(cell.source)
    except SyntaxError:
        return set()
    return {n.name for n in tree.body if isinstance(n, (ast.FunctionDef, ast.ClassDef))}


def find_cell(cells: list, item: Item, names: list[str]) -> tuple[int | None, str]:
    """The index of the student's cell for ``item`` and a warning ('' when none).

    A ``grade_id`` found several times (a cell duplicated in Jupyter) is graded on the last
    copy that is not the handed-out stub; an exercise whose cell lost its nbgrader metadata
    is found by the function its check takes (``names``)."""
    hits = [i for i, c in enumerate(cells) if nbgrader_meta(c).get("grade_id") == item.grade_id]
    if len(hits) > 1:
        worked = [i for i in hits if _norm(cells[i].source) != _norm(item.stub)] or hits
        return worked[-1], (f"grade_id {item.grade_id!r} is in {len(hits)} cells; graded cell "
                            f"{worked[-1] + 1}, the last that is not the stub")
    if hits:
        return hits[0], ""
    if item.kind == "code":
        for i, c in enumerate(cells):
            if c.cell_type == "code" and not nbgrader_meta(c) and _defines(c) & set(names):
                return i, (f"no cell has grade_id {item.grade_id!r} (its metadata was lost); "
                           f"graded cell {i + 1}, which defines "
                           f"{', '.join(sorted(_defines(c) & set(names)))}")
    return None, ""


def read_submission(path: Path) -> list | str:
    """The cells of a student's notebook, or the reason it is refused (a message)."""
    name = path.name
    if path.is_symlink():
        return f"{name} is a symbolic link: hand in the notebook file itself"
    if not path.exists():
        return f"{name} is not in the submission"
    if not path.is_file():
        return f"{name} is not a file"
    size = path.stat().st_size
    if size > MAX_NOTEBOOK_BYTES:
        return (f"{name} is {size / 2**20:.0f} MB, over the limit of "
                f"{MAX_NOTEBOOK_BYTES / 2**20:.0f} MB: clear its outputs and hand it in again")
    try:
        nb = nbformat.read(path, as_version=4)
        nbformat.validate(nb)
    except Exception as exc:  # noqa: BLE001  (any unreadable file)
        return f"{name} is not a notebook nbformat can read: {str(exc)[:200]}"
    return nb.cells


def grade_student(folder: Path, items: list[Item], timeout: float = 60.0,
                  written: dict | None = None, mode: str = "limits",
                  stage: dict | None = None, hide: list | None = None) -> list[dict]:
    """The rows of one student (``folder`` holds their notebooks); ``stage`` maps exercise ids
    to the staged packages (:func:`.grading_sandbox.stage_package`), made here if absent."""
    written, stage, hide = written or {}, stage if stage is not None else {}, hide or []
    rows, notebooks = [], {}
    refused = f"the submission folder {folder.name} is a symbolic link" \
        if folder.is_symlink() else ""
    for item in items:
        row = {"student": folder.name, "grade_id": item.grade_id, "points": 0.0,
               "max_points": item.points, "message": refused}
        rows.append(row)
        if refused:
            continue
        if item.notebook not in notebooks:
            notebooks[item.notebook] = read_submission(folder / item.notebook)
        cells = notebooks[item.notebook]
        if isinstance(cells, str):
            row["message"] = cells
            continue
        names = free_names(item.check) if item.kind == "code" else []
        index, warning = find_cell(cells, item, names)
        if index is None:
            row["message"] = f"no cell with grade_id {item.grade_id!r} in {item.notebook}"
            continue
        cell = cells[index]
        if item.kind == "written":
            answer = _norm(cell.source)
            if not answer or answer in (_norm(item.stub), _norm("\n".join(MARKDOWN_STUB))):
                row["message"] = "no answer"
            elif (folder.name, item.grade_id) in written:
                row["points"] = min(item.points, written[(folder.name, item.grade_id)])
                row["message"] = "graded by hand"
            else:
                row["points"] = ""
                row["message"] = "written answer: grade it by hand with the rubric"
            continue
        if _norm(cell.source) == _norm(item.stub):
            row["message"] = "not attempted (the cell is the handed-out stub)"
            continue
        earlier = [find_cell(cells, it, free_names(it.check))[0] for it in items
                   if it.notebook == item.notebook and it.kind == "code"]
        order = sorted({i for i in earlier if i is not None and i < index}) + [index]
        if item.grade_id not in stage:
            stage[item.grade_id] = _stage(item.grade_id)
        try:
            outcome = grade_exercise([cells[i].source for i in order], item.check,
                                     item.grade_id, timeout, mode, stage[item.grade_id], hide)
        except Exception as exc:  # noqa: BLE001  (one submission never stops the class)
            outcome = Outcome(False, f"the grader could not grade this exercise "
                                     f"({type(exc).__name__}: {str(exc)[:200]}); grade it by hand")
        row["points"] = item.points if outcome.passed else 0.0
        row["message"] = "; ".join([outcome.message, *filter(None, [warning]),
                                    *outcome.warnings])
    return rows


def run_exercise(cells: list[str] | str, check: str, exercise: str, timeout: float = 60.0,
                 isolation: str = "auto") -> Outcome:
    """Grade one exercise from source: ``cells`` (the student's exercise cells in order, the
    graded one last) in a child, the ``check`` cell here (:func:`.grading_exercise.
    grade_exercise`); for trying the grader on one answer."""
    cells = [cells] if isinstance(cells, str) else list(cells)
    package = _stage(exercise)
    try:
        return grade_exercise(cells, check, exercise, timeout, isolation_mode(isolation),
                              package, [])
    finally:
        shutil.rmtree(package, ignore_errors=True)


def _stage(exercise: str) -> Path:
    from .checks import FORBIDDEN

    root = Path(tempfile.mkdtemp(prefix=f"mva-stage-{exercise}-"))
    os.chmod(root, 0o755)
    return stage_package(root, list(FORBIDDEN.get(exercise, ())))


def escape_cell(value: object) -> object:
    """A CSV cell a spreadsheet shows as text: a leading ``= + - @``, tab or CR gets a ``'``.

    >>> escape_cell("=HYPERLINK(1)"), escape_cell("alice"), escape_cell(3.0)
    ("'=HYPERLINK(1)", 'alice', 3.0)
    """
    if isinstance(value, str) and value[:1] in ("=", "+", "-", "@", "\t", "\r"):
        return "'" + value
    return value


def write_rows(out: Path, rows: list[dict]) -> None:
    """Write ``rows`` to the CSV ``out`` at once (a temporary file, then a rename)."""
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow({"student": escape_cell(r["student"]), "grade_id": r["grade_id"],
                         "points": r["points"] if r["points"] == "" else f"{r['points']:g}",
                         "max_points": f"{r['max_points']:g}",
                         "message": escape_cell(str(r["message"]))})
    atomic_write_text(out, buf.getvalue())


def check_out(out: Path) -> None:
    """Refuse an ``--out`` that cannot be written, before any grading."""
    if out.is_dir():
        raise ValueError(f"--out {out} is a folder; give the path of the CSV to write")
    parent = out.parent if str(out.parent) else Path(".")
    if not parent.is_dir():
        raise ValueError(f"--out {out}: the folder {parent} does not exist; create it first")
    try:
        with tempfile.NamedTemporaryFile(dir=parent, prefix=".mva-grade-check-"):
            pass
    except OSError as exc:
        raise ValueError(f"--out {out}: cannot write in {parent} ({exc.strerror}); choose a "
                         "writable folder") from None


def _resumed(out: Path, items: list[Item]) -> dict[str, list[dict]]:
    """Rows of ``out`` per student whose every item is there (a killed run's finished work)."""
    if not out.is_file():
        return {}
    with open(out, newline="") as f:
        reader = csv.DictReader(f)
        if tuple(reader.fieldnames or ()) != COLUMNS:
            return {}
        done: dict[str, list[dict]] = {}
        for r in reader:
            done.setdefault(r["student"], []).append(
                {**r, "points": "" if r["points"] == "" else float(r["points"]),
                 "max_points": float(r["max_points"])})
    want = {it.grade_id for it in items}
    return {s: rs for s, rs in done.items() if {r["grade_id"] for r in rs} == want}


def grade(submissions: str | Path, out: str | Path, source: str | Path = MASTER_DIR,
          timeout: float = 60.0, written: str | Path | None = None, jobs: int = 1,
          isolation: str = "auto", secret: bytes | None = None, resume: bool = False,
          progress=None, hide: tuple = ()) -> list[dict]:
    """Grade every student folder of ``submissions`` into the CSV ``out``; return the rows.

    ``out`` is checked before grading and rewritten after each student (``resume=True`` keeps
    the students a killed run finished). ``jobs`` students are graded at once. The children
    see neither ``submissions``, ``source``, ``out`` nor the paths of ``hide``.
    """
    from .checks.core import set_hidden_secret

    submissions, out = Path(submissions), Path(out)
    if not submissions.is_dir():
        raise ValueError(f"{submissions} is not a folder of student folders")
    check_out(out)
    students = sorted(p for p in submissions.iterdir()
                      if (p.is_dir() or p.is_symlink()) and not p.name.startswith("."))
    if not students:
        raise ValueError(f"{submissions} holds no student folder")
    items = course_items(source)
    scores = _written_scores(written)
    mode = isolation_mode(isolation)
    hide = [submissions.resolve(), Path(source).resolve(), out.resolve(),
            *(Path(p).resolve() for p in hide)]  # the secret's file, for one
    done = _resumed(out, items) if resume else {}
    set_hidden_secret(secret)
    stage: dict[str, Path] = {}
    for it in items:
        if it.kind == "code":
            stage[it.grade_id] = _stage(it.grade_id)
    results: dict[str, list[dict]] = {s.name: done[s.name] for s in students if s.name in done}

    def finished(name: str, rows: list[dict]) -> None:
        results[name] = rows
        write_rows(out, [r for s in students if s.name in results for r in results[s.name]])
        if progress is not None:
            progress(name, rows, len(results), len(students))

    todo = [s for s in students if s.name not in results]
    args = (items, timeout, scores, mode, stage, hide)
    try:
        if jobs <= 1 or len(todo) <= 1:
            for folder in todo:
                finished(folder.name, grade_student(folder, *args))
        else:  # processes, not threads: a checker's stdout and the guard are per process
            ctx = multiprocessing.get_context("spawn")
            with ProcessPoolExecutor(max_workers=int(jobs), mp_context=ctx,
                                     initializer=set_hidden_secret, initargs=(secret,)) as pool:
                futures = {pool.submit(grade_student, folder, *args): folder for folder in todo}
                for future in as_completed(futures):
                    finished(futures[future].name, future.result())
    finally:
        set_hidden_secret(None)
        for path in stage.values():
            shutil.rmtree(path, ignore_errors=True)
    rows = [r for s in students for r in results[s.name]]
    write_rows(out, rows)
    return rows


def totals(rows: list[dict]) -> dict[str, tuple[float, float, int]]:
    """Student -> (points, max points, written answers still to grade)."""
    out: dict[str, list] = {}
    for r in rows:
        t = out.setdefault(r["student"], [0.0, 0.0, 0])
        t[1] += r["max_points"]
        if r["points"] == "":
            t[2] += 1
        else:
            t[0] += r["points"]
    return {k: (v[0], v[1], v[2]) for k, v in out.items()}


