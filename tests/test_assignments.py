"""Course assignments: the masters mark their exercises for nbgrader, the student build strips
every solution, and student notebooks run under nbval stopping only at the exercises."""

import os
import re
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest

from mva_tutorial.course import assignments, checks, markers

ROOT = Path(__file__).resolve().parents[1]
MASTERS = sorted((ROOT / "notebooks").glob("[0-9][0-9]_*.ipynb"))
PENDING: set[str] = set()  # exercises whose notebook cell is still to come
CHECK_CALL = re.compile(r"checks\.check_(\w+)\((\w+)\)")

# nbgrader's cell metadata schema, version 3 (nbgrader/nbgraderformat/v3.json)
NBGRADER_KEYS = {"schema_version": int, "grade": bool, "locked": bool, "solution": bool,
                 "task": bool, "grade_id": str, "points": (int, float), "checksum": str,
                 "cell_type": str}


def validate_nbgrader(meta, where):
    unknown = set(meta) - set(NBGRADER_KEYS)
    assert not unknown, f"{where}: unknown nbgrader keys {unknown}"
    for key in ("schema_version", "grade", "locked", "solution"):
        assert key in meta, f"{where}: nbgrader metadata lacks {key!r}"
    for key, kind in NBGRADER_KEYS.items():
        if key in meta:
            assert isinstance(meta[key], kind), f"{where}: {key} has type {type(meta[key])}"
    assert meta["schema_version"] == 3
    if meta["grade"] or meta["solution"] or meta["locked"]:
        assert re.fullmatch(r"[a-zA-Z0-9_\-]+", meta.get("grade_id", "")), where
    if meta["grade"]:
        assert meta.get("points", -1) >= 0, f"{where}: a graded cell needs points"
    else:
        assert "points" not in meta, f"{where}: points only on graded cells"


def exercise_pairs(path):
    """``[(exercise id, solution cell, check cell, function name)]`` of a notebook."""
    nb = nbformat.read(path, as_version=4)
    pairs = []
    for i, cell in enumerate(nb.cells):
        meta = cell.metadata.get("nbgrader", {})
        if meta.get("solution") and cell.cell_type == "code":
            check = nb.cells[i + 1]
            m = CHECK_CALL.search(check.source)
            assert m, f"{path.name} cell {i + 1} should call checks.check_<id>(fn)"
            pairs.append((meta["grade_id"], cell, check, m.group(2)))
    return nb, pairs


def test_masters_mark_the_exercises_for_nbgrader():
    found, points, questions = {}, {}, {}
    for path in MASTERS:
        nb, pairs = exercise_pairs(path)
        ids = []
        for cell in nb.cells:
            where = f"{path.name}: {cell.source[:40]!r}"
            assert "raises-exception" not in cell.metadata.get("tags", []), where  # masters pass
            if "nbgrader" in cell.metadata:
                validate_nbgrader(cell.metadata["nbgrader"], where)
                ids.append(cell.metadata["nbgrader"]["grade_id"])
        assert len(ids) == len(set(ids)), f"{path.name}: duplicate grade ids {ids}"
        for cell in nb.cells:
            meta = cell.metadata.get("nbgrader", {})
            if meta.get("solution") and cell.cell_type == "markdown":  # a written question
                assert meta["grade"] and meta["points"] > 0 and not meta["locked"]
                assert cell.source.count(markers.BEGIN) == 1, meta["grade_id"]
                assert "**Rubric (" in cell.source and "**Model answer.**" in cell.source
                questions[meta["grade_id"]] = (path.name, meta["points"])
        assert pairs, f"{path.name} has no exercise"
        for ex, sol, check, _ in pairs:
            assert sol.source.count(markers.BEGIN) == 1 == sol.source.count(markers.END)
            hidden = check.source.split(markers.BEGIN_HIDDEN)
            assert len(hidden) == 2 and f"check_{ex}(" in hidden[0] and "hidden=True" in \
                hidden[1] and markers.END_HIDDEN in hidden[1], f"{ex}: visible + hidden"
            points[ex] = check.metadata["nbgrader"]["points"]
            assert sol.metadata["nbgrader"] == {"solution": True, "grade": False,
                                                "locked": False, "task": False,
                                                "grade_id": ex, "schema_version": 3}
            cm = check.metadata["nbgrader"]
            assert (cm["grade"], cm["locked"], cm["solution"], cm["grade_id"]) == \
                (True, True, False, f"check_{ex}") and cm["points"] > 0
            assert CHECK_CALL.search(check.source).group(1) == ex
            assert ex in checks.EXERCISES and path.name.startswith(checks.EXERCISES[ex][0]), ex
            found[ex] = path.name
    missing = set(checks.EXERCISES) - set(found)
    assert missing <= PENDING, f"exercises with a checker but no notebook cell: {missing}"
    assert len(checks.EXERCISES) >= 16 and len(found) >= 16 and len(questions) >= 6
    assert len(MASTERS) == 9 and {p.name[:2] for p in MASTERS} == {f"0{i}" for i in range(1, 10)}
    assert sum(points.values()) + sum(q[1] for q in questions.values()) == 100
    assert min(points.values()) < max(points.values()), "points weighted by difficulty"
    if missing:
        pytest.skip(f"not yet in their notebooks: {sorted(missing)}")


ALL_PAIRS = [(p.name, *pair) for p in MASTERS for pair in exercise_pairs(p)[1]]


@pytest.mark.parametrize("name, ex, sol, check, fn_name", ALL_PAIRS,
                         ids=[f"{p[0][:2]}-{p[1]}" for p in ALL_PAIRS])
def test_master_solutions_pass_and_student_stubs_fail(name, ex, sol, check, fn_name, capsys):
    namespace = {}
    exec(compile(sol.source, f"{name}:{ex}", "exec"), namespace)
    checks.EXERCISES[ex][1](namespace[fn_name])
    assert capsys.readouterr().out.startswith(f"check_{ex}: passed")
    checks.EXERCISES[ex][1](namespace[fn_name], hidden=True)
    assert capsys.readouterr().out.startswith(f"check_{ex}: passed")

    stub, regions = markers.strip_solution(sol.source)
    assert regions == 1
    namespace = {}
    exec(compile(stub, f"student {name}:{ex}", "exec"), namespace)
    with pytest.raises(checks.CheckFailed, match=f"{fn_name} is not implemented yet"):
        checks.EXERCISES[ex][1](namespace[fn_name])


def solution_lines(cell):
    lines, inside = [], False
    for line in cell.source.splitlines():
        if line.strip() in (markers.BEGIN, markers.END):
            inside = line.strip() == markers.BEGIN
        elif inside and line.strip():
            lines.append(line.strip())
    return lines


def test_student_build_strips_every_solution(tmp_path):
    before = {p: p.read_bytes() for p in MASTERS}
    infos = assignments.build(tmp_path)
    assert [i.name for i in infos] == [p.name for p in MASTERS]
    assert {p: p.read_bytes() for p in MASTERS} == before, "the masters must not change"
    for path, info in zip(MASTERS, infos):
        master, pairs = exercise_pairs(path)
        student = nbformat.read(tmp_path / path.name, as_version=4)
        assert info.exercises == [p[0] for p in pairs]
        assert info.checks == [f"check_{p[0]}" for p in pairs]
        assert info.hidden == len(pairs)
        assert len(student.cells) == len(master.cells)
        text = {line.strip() for c in student.cells for line in c.source.splitlines()}
        assert not any("HIDDEN TESTS" in t or "hidden=True" in t or "Rubric" in t
                       or "Model answer" in t for t in text), path.name
        for ex, sol, _, _ in pairs:
            leaked = [line for line in solution_lines(sol) if line in text]
            assert not leaked, f"{path.name} {ex}: solution text in the student notebook {leaked}"
        for m, s in zip(master.cells, student.cells):
            if s.cell_type == "code":
                assert s.outputs == [] and s.execution_count is None
            tags = s.metadata.get("tags", [])
            meta = m.metadata.get("nbgrader", {})
            if meta.get("solution") and m.cell_type == "markdown":
                assert s.source == "YOUR ANSWER HERE" and "raises-exception" not in tags
            elif meta.get("solution"):
                assert markers.BEGIN not in s.source and "raise NotImplementedError()" in \
                    s.source and "# YOUR CODE HERE" in s.source
                assert tags == ["raises-exception"]
            elif meta.get("grade"):
                assert tags == ["raises-exception"]
                assert s.source == markers.strip_hidden_tests(m.source)[0] != m.source
            else:
                assert "raises-exception" not in tags and s.source == m.source


def test_solution_regions_need_nbgrader_metadata_and_masters_are_never_overwritten(tmp_path):
    nb = nbformat.v4.new_notebook()
    nb.cells = [nbformat.v4.new_code_cell("def f():\n    ### BEGIN SOLUTION\n    return 1\n"
                                          "    ### END SOLUTION")]
    with pytest.raises(ValueError, match="no nbgrader metadata") as info:
        assignments.make_student_notebook(nb, "x.ipynb")
    assert "nbtools" not in str(info.value) and "Create Assignment toolbar" in str(info.value)
    nb.cells[0].metadata["nbgrader"] = {"solution": True, "grade": False, "locked": False,
                                        "grade_id": "f", "schema_version": 3}
    student, info = assignments.make_student_notebook(nb, "x.ipynb")
    assert info.exercises == ["f"] and "return 1" not in student.cells[0].source
    assert "return 1" in nb.cells[0].source  # the input is left alone
    with pytest.raises(ValueError, match="master notebooks"):
        assignments.build(ROOT / "notebooks")
    with pytest.raises(ValueError, match="no notebook matches '42'"):
        assignments.build(tmp_path, ["42"])
    assert not any(tmp_path.iterdir())  # nothing half-written


@pytest.mark.slow  # builds student notebooks in a subprocess, 7 s
def test_cli_builds_the_chosen_notebooks_with_a_summary(tmp_path):
    out = tmp_path / "student"
    res = subprocess.run([sys.executable, "-m", "mva_tutorial", "assignments", "build", "--out",
                          str(out), "--notebooks", "01,03"], capture_output=True, text=True,
                         timeout=120, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert sorted(p.name[:2] for p in out.iterdir()) == ["01", "03"]
    assert "01_symmetry_closures_and_losses.ipynb: 4 exercises (closure, cont_distance, " \
           "coord_loss, spurious_loss), 1 written (q_regression_mean)" in res.stdout
    assert "03_feature_splatting.ipynb: 2 exercises (cell_weights, lift)" in res.stdout
    assert "with 6 exercises and 1 written question to" in res.stdout
    bad = subprocess.run([sys.executable, "-m", "mva_tutorial", "assignments", "build", "--out",
                          str(out), "--notebooks", "99"], capture_output=True, text=True,
                         timeout=120, cwd=tmp_path)
    assert bad.returncode == 2 and "no notebook matches '99'" in bad.stderr


@pytest.mark.slow
def test_student_notebook_runs_under_nbval_stopping_only_at_the_exercises(tmp_path):
    """Notebook 03 (about 15 s; 01 takes minutes): every cell passes except the tagged
    exercise and check cells, which nbval lets raise."""
    assignments.build(tmp_path, ["03"])
    path = next(tmp_path.glob("03_*.ipynb"))
    res = subprocess.run([sys.executable, "-m", "pytest", "--nbval-lax", "--nbval-current-env",
                          "-p", "no:cacheprovider", "-q", "--rootdir", str(tmp_path), str(path)],
                         capture_output=True, text=True, timeout=300, cwd=tmp_path)
    assert res.returncode == 0, res.stdout[-3000:]
    n_code = sum(c.cell_type == "code" for c in nbformat.read(path, as_version=4).cells)
    assert f"{n_code} passed" in res.stdout


def test_student_files_are_readable_by_the_group(tmp_path):
    """Student copies get the umask's mode (0644 under umask 022), not mkstemp's 0600."""
    old = os.umask(0o022)
    try:
        assignments.build(tmp_path, ["01"])
    finally:
        os.umask(old)
    files = list(tmp_path.glob("*.ipynb"))
    assert files and all(p.stat().st_mode & 0o777 == 0o644 for p in files)


def _solution_lines(source: str) -> list[str]:
    """The lines of every solution region (markers excluded), stripped, long enough to be an
    answer rather than a common fragment."""
    out, inside = [], False
    for line in source.splitlines():
        s = line.strip()
        if s == "### BEGIN SOLUTION":
            inside = True
        elif s == "### END SOLUTION":
            inside = False
        elif inside and len(s) >= 25 and not s.startswith("#"):
            out.append(s)
    return out


def test_no_student_notebook_holds_a_line_of_any_masters_solution(tmp_path):
    """Every built notebook against every master's solution lines, not only the markers."""
    import nbformat

    masters = MASTERS
    answers = {}
    for path in masters:
        for cell in nbformat.read(path, as_version=4).cells:
            for line in _solution_lines(cell.source):
                answers.setdefault(line, path.name)
    assert len(answers) > 50
    assignments.build(tmp_path / "student")
    leaks = []
    for path in sorted((tmp_path / "student").glob("*.ipynb")):
        text = "\n".join(c.source for c in nbformat.read(path, as_version=4).cells)
        lines = {ln.strip() for ln in text.splitlines()}
        leaks += [(path.name, answers[a], a) for a in answers if a in lines]
    assert not leaks, leaks[:5]
