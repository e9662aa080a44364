"""Grade students' notebooks exercise by exercise, without running whole notebooks.

``python -m mva_tutorial.assignments grade SUBMISSIONS_DIR --out grades.csv [--timeout 60]
[--written scores.csv]``

``SUBMISSIONS_DIR`` holds one folder per student with that student's notebooks under their
original file names. For every exercise of the master notebooks (a solution cell, ``grade_id``
``<exercise>``, and its check cell ``check_<exercise>``), the student's cell of that
``grade_id`` runs in a fresh Python subprocess with a time limit, followed by the **master's**
check cell, hidden tests included (what a student edits in their own check cell does not
count). The exercise scores its points when the check passes and 0 otherwise, with the
checker's message. A cell identical to the handed-out stub scores 0 without running.

Written questions (markdown cells with nbgrader ``solution`` and ``grade``) are graded by hand
with the rubrics of docs/course.md: an empty answer scores 0, any other gets no points until
the instructor's scores are given with ``--written`` (a CSV ``student,grade_id,points``).

``grades.csv`` has the columns ``student,grade_id,points,max_points,message``, one row per
student and graded cell; ``points`` is empty for a written answer still to grade.
"""

from __future__ import annotations

import csv
import io
import json
import subprocess
import sys
import tempfile
from dataclasses import dataclass
from pathlib import Path

import nbformat

from ._validate import atomic_write_text
from .markers import MARKDOWN_STUB, MASTER_DIR, nbgrader_meta, strip_solution

COLUMNS = ("student", "grade_id", "points", "max_points", "message")
RESULT = "@@mva-grade@@ "  # the line of the subprocess's stdout that carries its result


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


def run_exercise(solution: str, check: str, timeout: float = 60.0) -> tuple[bool, str]:
    """Run ``solution`` then ``check`` in a fresh Python with a time limit: (passed, message)."""
    job = json.dumps({"solution": solution, "check": check})
    with tempfile.TemporaryDirectory() as tmp:
        try:
            res = subprocess.run([sys.executable, "-m", "mva_tutorial.grading"], input=job,
                                 capture_output=True, text=True, timeout=timeout, cwd=tmp)
        except subprocess.TimeoutExpired:
            return False, f"time limit of {timeout:g} s exceeded"
    lines = [ln for ln in res.stdout.splitlines() if ln.startswith(RESULT)]
    if not lines:
        tail = (res.stderr.strip().splitlines() or ["no output"])[-1]
        return False, f"the exercise's process ended without a result (exit {res.returncode}): " \
                      f"{tail[:300]}"
    out = json.loads(lines[-1][len(RESULT):])
    return bool(out["passed"]), str(out["message"])


def _snapshot() -> dict:
    return {(name, key): id(value) for name, mod in list(sys.modules.items())
            if mod is not None and (name == "mva_tutorial" or name.startswith("mva_tutorial."))
            for key, value in list(vars(mod).items())}


def _child() -> int:
    """The subprocess: the student's cell, then the master's check cell."""
    import contextlib

    import torch

    from . import checks  # noqa: F401  (imported before the student's code runs)

    torch.set_num_threads(1)
    job = json.loads(sys.stdin.read())
    before = _snapshot()
    ns: dict = {"__name__": "__main__"}
    passed, message = False, ""
    captured = io.StringIO()
    try:
        with contextlib.redirect_stdout(captured):
            exec(compile(job["solution"], "<exercise cell>", "exec"), ns)
        changed = sorted(f"{m}.{k}" for (m, k), v in _snapshot().items()
                         if (m, k) in before and before[(m, k)] != v)
        if changed:
            message = f"the exercise cell changes the package ({', '.join(changed[:3])})"
        else:
            with contextlib.redirect_stdout(captured):
                exec(compile(job["check"], "<check cell>", "exec"), ns)
            passed = True
            message = (captured.getvalue().strip().splitlines() or ["passed"])[-1]
    except BaseException as exc:  # noqa: BLE001  (a student's cell may raise anything)
        text = str(exc).strip() or type(exc).__name__
        message = text if isinstance(exc, AssertionError) else f"{type(exc).__name__}: {text}"
    print(RESULT + json.dumps({"passed": passed, "message": message[:2000]}), flush=True)
    return 0


def _written_scores(path: str | Path | None) -> dict[tuple[str, str], float]:
    if path is None:
        return {}
    with open(path, newline="") as f:
        return {(r["student"], r["grade_id"]): float(r["points"]) for r in csv.DictReader(f)}


def grade_student(folder: Path, items: list[Item], timeout: float = 60.0,
                  written: dict | None = None) -> list[dict]:
    """The rows of one student (``folder`` holds their notebooks)."""
    written = written or {}
    rows, notebooks = [], {}
    for item in items:
        row = {"student": folder.name, "grade_id": item.grade_id, "points": 0.0,
               "max_points": item.points, "message": ""}
        rows.append(row)
        path = folder / item.notebook
        if item.notebook not in notebooks:
            try:
                notebooks[item.notebook] = nbformat.read(path, as_version=4).cells
            except FileNotFoundError:
                notebooks[item.notebook] = f"{item.notebook} is not in the submission"
            except Exception as exc:  # noqa: BLE001  (any unreadable file)
                notebooks[item.notebook] = f"{item.notebook} cannot be read: {exc}"
        cells = notebooks[item.notebook]
        if isinstance(cells, str):
            row["message"] = cells
            continue
        cell = next((c for c in cells if nbgrader_meta(c).get("grade_id") == item.grade_id), None)
        if cell is None:
            row["message"] = f"no cell with grade_id {item.grade_id!r} in {item.notebook}"
            continue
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
        passed, message = run_exercise(cell.source, item.check, timeout)
        row["points"] = item.points if passed else 0.0
        row["message"] = message
    return rows


def grade(submissions: str | Path, out: str | Path, source: str | Path = MASTER_DIR,
          timeout: float = 60.0, written: str | Path | None = None) -> list[dict]:
    """Grade every student folder of ``submissions``; write and return the rows of ``out``."""
    submissions = Path(submissions)
    if not submissions.is_dir():
        raise ValueError(f"{submissions} is not a folder of student folders")
    students = sorted(p for p in submissions.iterdir() if p.is_dir()
                      and not p.name.startswith("."))
    if not students:
        raise ValueError(f"{submissions} holds no student folder")
    items = course_items(source)
    scores = _written_scores(written)
    rows = [r for s in students for r in grade_student(s, items, timeout, scores)]
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow({**r, "points": r["points"] if r["points"] == "" else f"{r['points']:g}",
                         "max_points": f"{r['max_points']:g}"})
    atomic_write_text(Path(out), buf.getvalue())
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


if __name__ == "__main__":
    sys.exit(_child())
