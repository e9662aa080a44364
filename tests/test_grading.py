"""The grading command and the guard: masters score full marks, unfilled copies 0, a wrong
implementation part of the points with the checker's message, and wrappers around the
package's references 0 ("use your own implementation")."""

import csv
import shutil
import subprocess
import sys
from pathlib import Path

import nbformat
import pytest
import torch
import torch.nn.functional as F

from mva_tutorial.course import assignments, capstone, checks, grading
from mva_tutorial.models import renderer
from mva_tutorial.models.dnp import DepthPoseModel, DnPConfig
from mva_tutorial.models.heads import OccupancyHead
from mva_tutorial.ops import camera, splat, symmetry

ROOT = Path(__file__).resolve().parents[1]
MASTERS = ROOT / "notebooks"


def _head(volume, w1, b1, w2, b2):
    head = OccupancyHead(w1.shape[1], w1.shape[0]).to(volume.dtype)
    with torch.no_grad():
        head.net[0].weight.copy_(w1), head.net[0].bias.copy_(b1)
        head.net[2].weight.copy_(w2), head.net[2].bias.copy_(b2)
    return head(volume)


def _dnp(feats, depth, c2w, mask, K, r):
    model = DepthPoseModel(DnPConfig.tiny(resolution=r)).to(feats.dtype)
    out = model.lift_from(feats, depth, c2w, mask, K)
    return out["V_bar"], out["W_bar"]


def _softmax_composite(f, s, d):
    w = torch.softmax(s[:, 0], dim=1)
    return (f * w[:, None]).sum(2), w, (w * d[None, :, None, None]).sum(1, keepdim=True)


WRAPPERS = {
    "closure": lambda p, s, n=16: symmetry.closure(p, s, n),
    "cont_distance": lambda p, t: symmetry.min_closure_distance(p, t, "rot_cont_z"),
    "coord_loss": lambda c, p, t, m: symmetry.coord_loss(c, p, t, m),
    "spurious_loss": lambda c, p, f, m, n=16: symmetry.spurious_loss(c, p, f, m, n=n),
    "project_points": lambda p, K, T: camera.project(p, K[:, None], T[:, None]),
    "nocs_from_depth": lambda d, K, T, m: (camera.unproject_depth(d, K, T) + 0.5) * m[..., None],
    "cell_weights": lambda p, r: splat.cell_weights(p, r),
    "lift": lambda c, p, f, m, r, n, t: splat.lift(c, p, f, m, r, n_cont=n, types=t),
    "aggregate": lambda v, w: splat.aggregate(v, w),
    "occupancy_head": _head,
    "occupancy_loss": lambda x, t: F.binary_cross_entropy_with_logits(x, t[:, None].to(x.dtype)),
    "ray_points": lambda K, T, g, d, s: renderer.ray_points(K, T, g, d, s),
    "composite": lambda f, s, d: renderer.composite(f, s, d),
    "dnp_lift": _dnp,
    "joint_loss": lambda out, views, batch, w: capstone.joint_objective(out, views, batch, w),
}


@pytest.mark.parametrize("exercise", sorted(WRAPPERS))
def test_a_wrapper_around_the_reference_fails_its_check(exercise):
    with pytest.raises(checks.CheckFailed, match="use your own implementation"):
        checks.EXERCISES[exercise][1](WRAPPERS[exercise])


def test_the_package_has_no_reference_of_the_threshold_exercise_to_wrap():
    """threshold_iou's package counterparts, metrics.choose_threshold (a model and a data set)
    and metrics.best_threshold (one split's probabilities), have other signatures, so no
    wrapper of the exercise's exists; they are forbidden all the same, with metrics.iou, which
    the exercise's text asks the student to write."""
    assert checks.FORBIDDEN["threshold_iou"] == ("mva_tutorial.ops.metrics:choose_threshold",
                                                 "mva_tutorial.ops.metrics:best_threshold",
                                                 "mva_tutorial.ops.metrics:iou")
    assert set(WRAPPERS) | {"threshold_iou"} == set(checks.EXERCISES)


def test_softmax_is_forbidden_in_compositing_and_caught_errors_still_fail():
    with pytest.raises(checks.CheckFailed, match="torch.softmax.*use your own implementation"):
        checks.check_composite(_softmax_composite)

    def sly(p, s, n=16):  # swallows the guard's error and answers something
        try:
            return symmetry.closure(p, s, n)
        except Exception:
            return p[..., None, :]

    with pytest.raises(checks.CheckFailed, match="use your own implementation"):
        checks.check_closure(sly)
    # the guard is lifted afterwards: the references work again
    assert symmetry.closure(torch.zeros(3), "rot2_z").shape == (2, 3)
    assert torch.softmax(torch.zeros(2), 0).sum() == 1


def _read(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _edit_cell(path, grade_id, source):
    nb = nbformat.read(path, as_version=4)
    cell = next(c for c in nb.cells if c.metadata.get("nbgrader", {}).get("grade_id") == grade_id)
    cell.source = source
    nbformat.write(nb, path)


WRONG_AGGREGATE = '''import torch


def my_aggregate(v_k, w_k):
    return v_k.mean(1), w_k.sum(1)  # divides by the number of views
'''
WRAPPED_WEIGHTS = '''from mva_tutorial.ops.splat import cell_weights


def my_cell_weights(points, R):
    return cell_weights(points, R)
'''


@pytest.mark.slow  # grades four whole notebooks
def test_grade_gives_masters_full_marks_unfilled_copies_0_and_a_wrong_one_part(tmp_path):
    """Notebooks 03 and 04 (three exercises, one written question) for speed; the full course
    is graded by the slow test below."""
    source = tmp_path / "source"
    source.mkdir()
    for name in ("03_feature_splatting.ipynb", "04_multiview_aggregation.ipynb"):
        shutil.copy(MASTERS / name, source / name)
    subs = tmp_path / "submissions"
    shutil.copytree(source, subs / "master")
    assignments.build(subs / "unfilled", source=source)
    shutil.copytree(source, subs / "wrong")
    _edit_cell(subs / "wrong" / "04_multiview_aggregation.ipynb", "aggregate", WRONG_AGGREGATE)
    _edit_cell(subs / "wrong" / "03_feature_splatting.ipynb", "cell_weights", WRAPPED_WEIGHTS)
    written = tmp_path / "written.csv"
    written.write_text("student,grade_id,points\nmaster,q_order_independence,3\n")
    out = tmp_path / "grades.csv"
    res = subprocess.run([sys.executable, "-m", "mva_tutorial", "assignments", "grade", str(subs),
                          "--out", str(out), "--source", str(source), "--written", str(written)],
                         capture_output=True, text=True, timeout=600, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    rows = _read(out)
    assert list(rows[0]) == ["student", "grade_id", "points", "max_points", "message"]
    by = {(r["student"], r["grade_id"]): r for r in rows}
    ids = ["cell_weights", "lift", "aggregate", "q_order_independence"]
    assert sorted(by) == sorted((s, i) for s in ("master", "unfilled", "wrong") for i in ids)
    total = {s: sum(float(by[(s, i)]["points"] or 0) for i in ids) for s in ("master",
                                                                              "unfilled", "wrong")}
    most = sum(float(by[("master", i)]["max_points"]) for i in ids)
    assert total["master"] == most and total["unfilled"] == 0
    assert 0 < total["wrong"] < most
    assert by[("wrong", "lift")]["points"] == by[("wrong", "lift")]["max_points"]
    assert by[("wrong", "aggregate")]["points"] == "0"
    assert "divide by the summed weights W, not by the number of views K" in \
        by[("wrong", "aggregate")]["message"]
    assert by[("wrong", "cell_weights")]["points"] == "0"
    assert "use your own implementation" in by[("wrong", "cell_weights")]["message"]
    assert "not attempted" in by[("unfilled", "lift")]["message"]
    assert by[("unfilled", "q_order_independence")]["message"] == "no answer"
    assert by[("wrong", "q_order_independence")]["points"] == ""  # still to grade by hand
    assert "master: 19 / 19" in res.stdout and "unfilled: 0 / 19" in res.stdout


@pytest.mark.slow
def test_each_exercise_runs_under_a_time_limit():
    res = grading.run_exercise("while True:\n    pass\n", "", "closure", timeout=3)
    assert not res.passed and res.message == "time limit of 3 s exceeded"


def test_an_exercise_cell_that_changes_the_checker_changes_only_its_own_process():
    src = ("from mva_tutorial.course import checks\n"
           "checks.check_closure = lambda fn, hidden=False: None\n"
           "def my_closure(p, s, n=16):\n    return p\n")
    check = "from mva_tutorial.course import checks\n\nchecks.check_closure(my_closure)\n"
    res = grading.run_exercise(src, check, "closure", timeout=120)
    assert not res.passed and "check_closure: wrong closure" in res.message, res.message


def test_course_items_weigh_the_course_to_100():
    items = grading.course_items()
    assert sum(i.points for i in items) == 100
    assert sum(i.kind == "code" for i in items) >= 16 and sum(i.kind == "written"
                                                              for i in items) >= 6
    assert all(i.check and "hidden=True" in i.check for i in items if i.kind == "code")


@pytest.mark.slow
def test_grade_gives_the_masters_100(tmp_path):
    """The whole course (16 exercises, a subprocess each: minutes on a slow machine), with
    the written answers given full marks by hand."""
    subs = tmp_path / "subs"
    shutil.copytree(MASTERS, subs / "master", ignore=shutil.ignore_patterns(".*"))
    items = grading.course_items()
    written = tmp_path / "written.csv"
    written.write_text("student,grade_id,points\n" + "".join(
        f"master,{i.grade_id},{i.points:g}\n" for i in items if i.kind == "written"))
    rows = grading.grade(subs, tmp_path / "grades.csv", written=written, timeout=300)
    bad = [r for r in rows if r["points"] != r["max_points"]]
    assert not bad, bad
    assert grading.totals(rows)["master"] == (100.0, 100.0, 0)


