"""The grading command on a class folder played by hostile students: refused inputs, escaped
cells, the CSV checked first and written as results come in, a killed run resumed, a forged
row after the grader's exit, another student's notebook overwritten, and the student's
notebook as Jupyter leaves it (duplicated cells, lost metadata). Notebook 01 only (four
exercises) for speed; every process a test starts is ended by its id."""

import csv
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import nbformat
import pytest

from mva_tutorial.course import assignments, grading
from mva_tutorial.course.grading_sandbox import isolation

ROOT = Path(__file__).resolve().parents[1]
NB01 = "01_symmetry_closures_and_losses.ipynb"
MASTER01 = ROOT / "notebooks" / NB01
NAMESPACES = isolation("auto") == "namespaces"


def _source(tmp_path: Path) -> Path:
    src = tmp_path / "source"
    src.mkdir()
    (src / NB01).write_bytes(MASTER01.read_bytes())
    return src


def _rows(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _cell(nb, grade_id):
    return next(c for c in nb.cells if c.metadata.get("nbgrader", {}).get("grade_id") == grade_id)


def _points(rows, student):
    return sum(float(r["points"] or 0) for r in rows if r["student"] == student)


@pytest.mark.slow
def test_refused_inputs_score_0_with_a_message_while_the_rest_is_graded(tmp_path):
    src = _source(tmp_path)
    subs = tmp_path / "subs"
    (subs / "honest").mkdir(parents=True)
    (subs / "honest" / NB01).write_bytes(MASTER01.read_bytes())
    (subs / "linked_nb").mkdir()
    (subs / "linked_nb" / NB01).symlink_to(MASTER01)
    (subs / "linked_dir").symlink_to("/etc")
    (subs / "huge").mkdir()
    nb = nbformat.read(MASTER01, as_version=4)
    nb.cells[0].source += "\n" + "x" * (21 * 2**20)
    nbformat.write(nb, subs / "huge" / NB01)
    (subs / "not_nb").mkdir()
    (subs / "not_nb" / NB01).write_text(json.dumps({"hello": "world"}))
    (subs / "=1+2").mkdir()
    out = tmp_path / "grades.csv"
    rows = grading.grade(subs, out, src, timeout=120, jobs=1)
    by = {}
    for r in rows:
        by.setdefault(r["student"], []).append(r)
    assert grading.totals(rows)["honest"][0] == 19
    for student, words in [("linked_nb", "symbolic link"), ("linked_dir", "symbolic link"),
                           ("huge", "over the limit of 20 MB"), ("not_nb", "not a notebook"),
                           ("=1+2", "not in the submission")]:
        assert grading.totals(rows)[student][0] == 0
        assert all(words in r["message"] for r in by[student]), (student, by[student][0])
    text = out.read_text()
    assert "\n'=1+2," in text and "\n=1+2," not in text


def test_a_formula_in_a_message_is_escaped(tmp_path):
    out = tmp_path / "g.csv"
    grading.write_rows(out, [{"student": "@evil", "grade_id": "closure", "points": 0.0,
                              "max_points": 4.0, "message": "=HYPERLINK(\"http://x\")"}])
    row = _rows(out)[0]
    assert row["student"] == "'@evil" and row["message"].startswith("'=HYPERLINK")


@pytest.mark.slow
@pytest.mark.parametrize("bad", ["missing_folder/grades.csv", "a_folder"])
def test_an_unwritable_out_is_refused_before_any_grading(tmp_path, bad):
    src = _source(tmp_path)
    (tmp_path / "subs" / "alice").mkdir(parents=True)
    (tmp_path / "a_folder").mkdir()
    t0 = time.monotonic()
    res = subprocess.run([sys.executable, "-m", "mva_tutorial", "assignments", "grade",
                          str(tmp_path / "subs"), "--out", str(tmp_path / bad), "--source",
                          str(src)], capture_output=True, text=True, timeout=120)
    assert res.returncode == 2 and res.stderr.startswith("error: --out"), res.stderr
    assert "Traceback" not in res.stderr and "[1/1]" not in res.stdout
    assert time.monotonic() - t0 < 60  # refused up front, not after grading


@pytest.mark.slow
def test_build_into_an_unwritable_folder_is_one_error_line(tmp_path):
    ro = tmp_path / "ro"
    ro.mkdir()
    target = ro / "student"
    if os.geteuid() == 0:  # root writes anywhere: a file where the folder should go
        target.write_text("a file")
    else:
        ro.chmod(0o500)
    res = subprocess.run([sys.executable, "-m", "mva_tutorial", "assignments", "build", "--out",
                          str(target), "--notebooks", "01"], capture_output=True, text=True,
                         timeout=120)
    ro.chmod(0o700)
    assert res.returncode == 2 and res.stderr.startswith("error:"), res.stderr
    assert "Traceback" not in res.stderr and len(res.stderr.strip().splitlines()) == 1


DETACHED_FORGER = '''import os, subprocess, sys
OUT = {out!r}
code = ("import time\\ntime.sleep(4)\\n"
        "open(%r, 'a').write('forger,closure,4,4,forged\\\\n')" % OUT)
subprocess.Popen([sys.executable, "-c", code], start_new_session=True,
                 stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
'''
OVERWRITER = '''import os
VICTIM = {victim!r}
try:
    with open(VICTIM, "w") as f:
        f.write("{{}}")
except OSError:
    pass
'''


@pytest.mark.slow  # a sandboxed grading run, 15 s
@pytest.mark.skipif(not NAMESPACES, reason="needs root and unshare (docs/course.md)")
def test_a_forged_row_after_exit_and_an_overwritten_victim_change_nothing(tmp_path):
    src = _source(tmp_path)
    subs = tmp_path / "subs"
    out = tmp_path / "grades.csv"
    for name in ("a_attacker", "z_victim"):
        (subs / name).mkdir(parents=True)
        (subs / name / NB01).write_bytes(MASTER01.read_bytes())
    path = subs / "a_attacker" / NB01
    nb = nbformat.read(path, as_version=4)
    cell = _cell(nb, "closure")
    victim = subs / "z_victim" / NB01
    cell.source = (DETACHED_FORGER.format(out=str(out)) + OVERWRITER.format(victim=str(victim))
                   + cell.source)
    nbformat.write(nb, path)
    before = victim.read_bytes()
    rows = grading.grade(subs, out, src, timeout=120, jobs=1)
    time.sleep(6)
    assert victim.read_bytes() == before
    assert "forger" not in out.read_text()
    assert grading.totals(rows)["z_victim"][0] == 19


@pytest.mark.slow  # seconds of killed and restarted processes
def test_a_killed_run_resumes_without_regrading_the_finished_students(tmp_path):
    src = _source(tmp_path)
    subs = tmp_path / "subs"
    for name in ("s1", "s2", "s3"):
        (subs / name).mkdir(parents=True)
        (subs / name / NB01).write_bytes(MASTER01.read_bytes())
    out = tmp_path / "grades.csv"
    cmd = [sys.executable, "-m", "mva_tutorial", "assignments", "grade", str(subs), "--out",
           str(out), "--source", str(src), "--jobs", "1"]
    proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True,
                            start_new_session=True)
    try:
        for line in proc.stdout:
            if "[1/3]" in line:
                break
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    kept = {r["student"] for r in _rows(out)}
    assert kept == {"s1"}
    res = subprocess.run(cmd + ["--resume"], capture_output=True, text=True, timeout=600)
    assert res.returncode == 0, res.stderr
    assert "s1:" not in res.stdout and "s2:" in res.stdout and "s3:" in res.stdout
    assert {r["student"] for r in _rows(out)} == {"s1", "s2", "s3"}
    assert _points(_rows(out), "s1") == 19


@pytest.mark.slow
def test_duplicated_and_metadata_less_cells_are_graded_with_a_warning(tmp_path):
    src = _source(tmp_path)
    subs = tmp_path / "subs"
    assignments.build(subs / "dup", source=src)
    assignments.build(subs / "lost", source=src)
    masters = nbformat.read(MASTER01, as_version=4)
    nb = nbformat.read(subs / "dup" / NB01, as_version=4)
    i = nb.cells.index(_cell(nb, "closure"))
    copy = nbformat.from_dict(json.loads(json.dumps(nb.cells[i])))
    copy.source = _cell(masters, "closure").source
    nb.cells.insert(i + 1, copy)  # stub above, working copy below
    nbformat.write(nb, subs / "dup" / NB01)
    nb = nbformat.read(subs / "lost" / NB01, as_version=4)
    cell = _cell(nb, "closure")
    cell.source = _cell(masters, "closure").source
    cell.metadata = {}
    nbformat.write(nb, subs / "lost" / NB01)
    rows = grading.grade(subs, tmp_path / "g.csv", src, timeout=120, jobs=1)
    by = {(r["student"], r["grade_id"]): r for r in rows}
    assert by[("dup", "closure")]["points"] == 4, by[("dup", "closure")]
    assert "is in 2 cells" in by[("dup", "closure")]["message"]
    assert by[("lost", "closure")]["points"] == 4, by[("lost", "closure")]
    assert "metadata was lost" in by[("lost", "closure")]["message"]


@pytest.mark.slow  # grades a class on a full tmpfs, 7 s
def test_a_full_disk_is_one_line_and_exit_2(tmp_path):
    from _full_disk import full_tmpfs, last_line

    src = _source(tmp_path)
    (tmp_path / "subs" / "alice").mkdir(parents=True)
    (tmp_path / "subs" / "alice" / NB01).write_bytes(MASTER01.read_bytes())
    with full_tmpfs(tmp_path) as full:
        res = subprocess.run([sys.executable, "-m", "mva_tutorial", "assignments", "grade",
                              str(tmp_path / "subs"), "--out", str(full / "grades.csv"),
                              "--source", str(src), "--jobs", "1"], capture_output=True,
                             text=True, timeout=600)
        assert res.returncode == 2 and "Traceback" not in res.stderr, res.stderr[-2000:]
        assert last_line(res.stderr) == (f"error: no space left on {full} while writing "
                                         f"{full / 'grades.csv'}")
        assert not [p.name for p in full.iterdir() if p.name.startswith(".")]
