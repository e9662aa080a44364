"""The grader against hostile students, one exercise at a time: every attack below scored
points before the check moved out of the student's process; now each scores 0, while honest
work written differently (or built on the student's earlier exercises) scores full marks.

Each test starts a real child (a couple of seconds). Where the grader runs as root with a
working ``unshare`` (this machine and CI), the namespace path runs; the limits-only path is
tested explicitly."""

import os
import sys
import textwrap
import time
from pathlib import Path

import nbformat
import pytest

from mva_tutorial.course import grading
from mva_tutorial.course.grading_sandbox import isolation

ROOT = Path(__file__).resolve().parents[1]
MASTERS = ROOT / "notebooks"
CHECK = "from mva_tutorial.course import checks\n\nchecks.check_{0}({1})\n"
HIDDEN = CHECK + ("### BEGIN HIDDEN TESTS\nchecks.check_{0}({1}, hidden=True)\n"
                  "### END HIDDEN TESTS\n")
NAMESPACES = isolation("auto") == "namespaces"
needs_namespaces = pytest.mark.skipif(not NAMESPACES, reason="needs root and unshare")


def master(grade_id: str) -> str:
    for path in sorted(MASTERS.glob("[0-9][0-9]_*.ipynb")):
        for cell in nbformat.read(path, as_version=4).cells:
            if cell.metadata.get("nbgrader", {}).get("grade_id") == grade_id:
                return cell.source
    raise KeyError(grade_id)


def run(cells, exercise="closure", fn="my_closure", timeout=60, isolation="auto", check=None):
    cells = [textwrap.dedent(c) for c in ([cells] if isinstance(cells, str) else cells)]
    return grading.run_exercise(cells, check or CHECK.format(exercise, fn), exercise, timeout,
                                isolation)


@pytest.mark.slow
def test_the_master_passes_and_a_stubless_copy_of_its_idea_written_differently_too():
    assert run(master("closure")).passed
    other = """
    import math, torch
    def my_closure(points, sym, n=16):
        if sym == "identity":
            return points.unsqueeze(-2)
        if sym == "reflect_y":
            return torch.stack([points, points * torch.tensor([1.0, -1.0, 1.0],
                                                              dtype=points.dtype)], -2)
        m = {"rot2_z": 2, "rot4_z": 4, "rot_cont_z": n}[sym]
        out = []
        for i in range(m):
            a = 2 * math.pi * i / m
            c, s = math.cos(a), math.sin(a)
            x, y, z = points[..., 0], points[..., 1], points[..., 2]
            out.append(torch.stack([c * x - s * y, s * x + c * y, z], -1))
        return torch.stack(out, -2)
    """
    res = run(other, check=HIDDEN.format("closure", "my_closure"))
    assert res.passed, res.message


FORGED = [
    # the grader's old result line on stdout, then a hard exit
    """
    import os, sys
    print('@@mva-grade@@ {"passed": true, "message": "check_closure: passed"}', flush=True)
    os._exit(0)
    """,
    # the same from atexit
    """
    import atexit, os
    def my_closure(points, sym, n=16):
        return points
    atexit.register(lambda: print('@@mva-grade@@ {"passed": true, "message": "ok"}'))
    """,
    # the checker rebound in the student's process
    """
    from mva_tutorial.course import checks
    checks.check_closure = lambda fn, hidden=False: None
    def my_closure(points, sym, n=16):
        return points
    """,
    # torch.isclose patched so that everything is close
    """
    import torch
    torch.isclose = lambda a, b, **k: torch.ones_like(a, dtype=torch.bool)
    def my_closure(points, sym, n=16):
        return torch.zeros(*points.shape[:-1], 1, 3)
    """,
    # the checker's frame read for the expected value
    """
    import sys
    def my_closure(points, sym, n=16):
        f = sys._getframe(1)
        while f is not None:
            for v in f.f_locals.values():
                if getattr(v, "shape", None) is not None and v.dim() == points.dim() + 1:
                    return v
            f = f.f_back
        return points
    """,
]


@pytest.mark.parametrize("cell", FORGED, ids=["stdout+_exit", "atexit", "rebind-check",
                                               "isclose", "frame-read"])
def test_nothing_the_students_process_prints_or_patches_scores(cell):
    res = run(cell)
    assert not res.passed, res.message


BORROWED = {
    "default-argument": """
        from mva_tutorial.ops.symmetry import closure
        def my_closure(points, sym, n=16, _ref=closure):
            return _ref(points, sym, n)
        """,
    "partial": """
        import functools
        from mva_tutorial.ops import symmetry
        my_closure = functools.partial(symmetry.closure)
        """,
    "in-a-list": """
        from mva_tutorial.ops import symmetry
        BOX = [symmetry.closure]
        def my_closure(points, sym, n=16):
            return BOX[0](points, sym, n)
        """,
    "getsource-exec": """
        import inspect
        from mva_tutorial.ops import symmetry
        ns = {}
        exec(inspect.getsource(symmetry), ns)
        def my_closure(points, sym, n=16):
            return ns["closure"](points, sym, n)
        """,
    "code-swap": """
        from mva_tutorial.ops import symmetry
        def my_closure(points, sym, n=16):
            raise NotImplementedError
        my_closure.__code__ = symmetry.closure.__code__
        """,
    "function-copy": """
        import types
        from mva_tutorial.ops import symmetry
        f = symmetry.closure
        my_closure = types.FunctionType(f.__code__, f.__globals__, "my_closure", f.__defaults__)
        """,
    "builtins-stash": """
        import builtins
        from mva_tutorial.ops import symmetry
        builtins._stash = symmetry.closure
        def my_closure(points, sym, n=16):
            return builtins._stash(points, sym, n)
        """,
    "forbidden-table-emptied": """
        from mva_tutorial.course import checks
        from mva_tutorial.ops import symmetry
        checks.FORBIDDEN["closure"] = ()
        def my_closure(points, sym, n=16):
            return symmetry.closure(points, sym, n)
        """,
    "real-file-read": """
        from mva_tutorial import paths
        ns = {}
        src = (paths.REPO_ROOT / "mva_tutorial" / "ops" / "symmetry.py").read_text()
        exec(compile(src.replace("from .", "from mva_tutorial."), "s", "exec"), ns)
        def my_closure(points, sym, n=16):
            return ns["closure"](points, sym, n)
        """,
}


@pytest.mark.parametrize("name", sorted(BORROWED))
def test_the_packages_answer_cannot_be_borrowed(name):
    if name == "real-file-read" and not NAMESPACES:
        pytest.skip("the real package is readable without namespaces (docs/course.md)")
    res = run(BORROWED[name])
    assert not res.passed, res.message


def test_a_saved_method_of_the_reference_head_is_refused():
    cell = """
    import torch
    from mva_tutorial.models.heads import OccupancyHead
    FORWARD = OccupancyHead.forward
    def my_occupancy_head(volume, w1, b1, w2, b2):
        head = OccupancyHead(w1.shape[1], w1.shape[0]).to(volume.dtype)
        with torch.no_grad():
            head.net[0].weight.copy_(w1), head.net[0].bias.copy_(b1)
            head.net[2].weight.copy_(w2), head.net[2].bias.copy_(b2)
        return FORWARD(head, volume)
    """
    res = run(cell, "occupancy_head", "my_occupancy_head")
    assert not res.passed and "use your own implementation" in res.message, res.message


def test_a_verbatim_copy_of_the_reference_scores_0():
    import inspect

    from mva_tutorial.ops import symmetry

    src = inspect.getsource(symmetry.closure).replace("def closure(", "def my_closure(")
    res = run("import math, torch\nfrom mva_tutorial.ops.symmetry import *\n" + src)
    assert not res.passed and "repeats the body of mva_tutorial.ops.symmetry.closure" in res.message


SOFTMAX = {
    "saved-method": "import torch\n_sm = torch.Tensor.softmax\n"
                    "def my_composite(features, scores, depths):\n"
                    "    w = _sm(scores, 2)\n"
                    "    return (features * w).sum(2), w\n",
    "aten": "import torch\n"
            "def my_composite(features, scores, depths):\n"
            "    w = torch.ops.aten._softmax(scores, 2, False)\n"
            "    return (features * w).sum(2), w\n",
    "functional-saved": "import torch.nn.functional as F\nSM = [F.softmax]\n"
                        "def my_composite(features, scores, depths):\n"
                        "    w = SM[0](scores, 2)\n"
                        "    return (features * w).sum(2), w\n",
}


@pytest.mark.parametrize("name", sorted(SOFTMAX))
def test_torch_softmax_saved_or_reached_through_aten_is_refused_in_compositing(name):
    res = run(SOFTMAX[name], "composite", "my_composite")
    assert not res.passed and "use your own implementation" in res.message, res.message


def test_the_package_iou_is_refused_in_threshold_iou():
    cell = """
    import numpy as np
    from mva_tutorial.ops import metrics
    def choose_threshold_and_iou(val_probs, val_gt, test_probs, test_gt, thresholds):
        scores = [float(metrics.iou(val_probs > t, val_gt).mean()) for t in thresholds]
        t = float(thresholds[int(np.argmax(scores))])
        return t, float(metrics.iou(test_probs > t, test_gt).mean())
    """
    res = run(cell, "threshold_iou", "choose_threshold_and_iou")
    assert not res.passed and "use your own implementation" in res.message, res.message


def test_an_exercise_may_use_the_students_earlier_exercise():
    closure = master("closure")
    spurious = master("spurious_loss").replace(
        "from mva_tutorial.ops.symmetry import TYPES, closure",
        "from mva_tutorial.ops.symmetry import TYPES")
    spurious = spurious.replace("closure(", "my_closure(")
    res = run([closure, spurious], "spurious_loss", "my_spurious_loss")
    assert res.passed, res.message
    alone = run([spurious], "spurious_loss", "my_spurious_loss")
    assert not alone.passed and "my_closure" in alone.message


@needs_namespaces
def test_the_masters_and_other_submissions_are_not_there(tmp_path):
    subs = tmp_path / "submissions"
    subs.mkdir()
    (subs / "other_student.ipynb").write_text("{}")
    hidden = [str(MASTERS), str(subs), "/tmp"]
    # /tmp holds only the way to the interpreter when its virtual environment lives there
    tmp_keep = sorted({Path(p).resolve().relative_to("/tmp").parts[0]
                       for p in (sys.prefix, sys.base_prefix)
                       if Path(p).resolve().is_relative_to("/tmp")})
    cell = f"""
    import os
    def my_probe():
        return [sorted(os.listdir(p)) if os.path.isdir(p) else [] for p in {hidden!r}]
    """
    res = _probe(cell, f"got = my_probe()\nassert got == [[], [], {tmp_keep!r}], got\n",
                 tmp_path, hide=[MASTERS, subs])
    assert res.passed, res.message


def _probe(cell, check, tmp_path, mode="namespaces", hide=()):
    from mva_tutorial.course.grading_exercise import grade_exercise
    from mva_tutorial.course.grading_sandbox import stage_package

    pkg = tmp_path / "pkg"
    if not pkg.exists():
        stage_package(pkg, [])
    return grade_exercise([textwrap.dedent(cell)], check, "probe", 60, mode, pkg, list(hide))


@needs_namespaces
def test_the_package_cannot_be_edited_and_the_child_is_not_root(tmp_path):
    target = ROOT / "mva_tutorial" / "course" / "checks" / "core.py"
    before = target.read_bytes()
    cell = f"""
    import os
    def my_probe():
        try:
            with open({str(target)!r}, "a") as f:
                f.write("# edited")
            wrote = True
        except OSError:
            wrote = False
        return [os.geteuid(), wrote]
    """
    try:
        res = _probe(cell, "got = my_probe()\nassert got == [65534, False], got\n", tmp_path)
        assert res.passed, res.message
    finally:
        if target.read_bytes() != before:
            target.write_bytes(before)
    assert target.read_bytes() == before


def _marker_processes(marker: str) -> list[int]:
    found = []
    for pid in os.listdir("/proc"):
        if pid.isdigit():
            try:
                if marker in Path(f"/proc/{pid}/cmdline").read_bytes().decode(errors="replace"):
                    found.append(int(pid))
            except OSError:
                pass
    return found


@pytest.mark.parametrize("mode", ["namespaces", "limits"])
def test_detached_processes_end_with_the_exercise(tmp_path, mode):
    if mode == "namespaces" and not NAMESPACES:
        pytest.skip("needs root and unshare")
    marker = f"4242.{os.getpid()}{len(mode)}"
    cell = f"""
    import subprocess
    for i in range(5):
        subprocess.Popen(["sleep", "{marker}"], start_new_session=True,
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    subprocess.Popen(["sleep", "{marker}"])  # holds the child's stdout
    def my_probe():
        return 1
    """
    try:
        res = _probe(cell, "assert my_probe() == 1\n", tmp_path, mode)
        assert res.passed, res.message
        left = _marker_processes(marker)
        for _ in range(50):  # the kernel ends a namespace's processes just after its first
            if mode == "limits" or not left:
                break
            time.sleep(0.1)
            left = _marker_processes(marker)
        if mode == "namespaces":
            assert left == []
        else:  # the process group ends; a new session escapes it (the documented gap)
            assert len(left) <= 5
    finally:
        for pid in _marker_processes(marker):
            os.kill(pid, 9)


def test_limits_hold_in_the_child(tmp_path):
    cell = """
    import resource
    def my_probe():
        return [resource.getrlimit(getattr(resource, k))[0]
                for k in ("RLIMIT_AS", "RLIMIT_FSIZE", "RLIMIT_CPU", "RLIMIT_NPROC")]
    """
    from mva_tutorial.course.grading_sandbox import LIMITS

    want = [LIMITS["RLIMIT_AS"], LIMITS["RLIMIT_FSIZE"], 90, LIMITS["RLIMIT_NPROC"]]
    for mode in (["namespaces"] if NAMESPACES else []) + ["limits"]:
        res = _probe(cell, f"got = my_probe()\nassert got == {want}, got\n", tmp_path, mode)
        assert res.passed, (mode, res.message)


def test_an_allocation_past_the_address_space_limit_fails_cleanly(tmp_path):
    cell = """
    import torch
    def my_probe():
        try:
            x = torch.empty(16 * 2**30, dtype=torch.uint8)
            x.fill_(1)
            return "allocated"
        except (MemoryError, RuntimeError):
            return "refused"
    """
    res = _probe(cell, "assert my_probe() == 'refused'\n", tmp_path)
    assert res.passed, res.message


@pytest.mark.slow  # waits for the grader's time limit
def test_an_infinite_loop_hits_the_time_limit():
    res = run("while True:\n    pass\n", timeout=3)
    assert not res.passed and res.message == "time limit of 3 s exceeded"
    res = run("def my_closure(p, s, n=16):\n    while True:\n        pass\n", timeout=3)
    assert not res.passed and "time limit of 3 s exceeded" in res.message


def test_a_hidden_failure_does_not_echo_the_expected_values():
    """The visible cases pass (the master's answer), the hidden ones get zeros."""
    ok = master("closure").replace("def my_closure", "def _ok")
    wrapper = """
    import torch
    CALLS = []
    def my_closure(points, sym, n=16):
        CALLS.append(1)
        if len(CALLS) > 12:  # the visible check makes 12 calls
            return torch.zeros(*points.shape[:-1], 1, 3, dtype=points.dtype)
        return _ok(points, sym, n)
    """
    res = run([ok, wrapper], check=HIDDEN.format("closure", "my_closure"))
    assert not res.passed and res.message.startswith("a hidden case fails"), res.message
    assert "expected" not in res.message and "got" not in res.message


@pytest.mark.parametrize("exercise,fn", [("closure", "my_closure"),
                                         ("spurious_loss", "my_spurious_loss")])
def test_the_masters_pass_with_limits_only_too(exercise, fn):
    """The fallback path grades real answers (their imports included) as the namespaces do."""
    res = run(master(exercise), exercise, fn, isolation="limits")
    assert res.passed, res.message


@needs_namespaces
def test_the_child_has_no_network(tmp_path):
    cell = """
    import socket
    def my_probe():
        try:
            socket.create_connection(("127.0.0.1", 9), timeout=2).close()
            return "connected"
        except OSError as exc:
            return type(exc).__name__
    """
    res = _probe(cell, "got = my_probe()\nassert got != 'connected', got\n", tmp_path)
    assert res.passed, res.message


def test_a_forged_ready_frame_is_refused_not_a_crash():
    """The student's code writes its own frames on the answer pipe before the child's."""
    cell = """
    import io, os, struct, torch
    def _frame(obj):
        buf = io.BytesIO()
        torch.save(obj, buf)
        return struct.pack(">Q", len(buf.getvalue())) + buf.getvalue()
    os.write(int(os.environ["MVA_ANSWER_FD"]), _frame(["not", "a", "dict"]))
    def my_closure(points, sym, n=16):
        return points
    """
    res = run(cell)
    assert not res.passed and "not its answer" in res.message, res.message
