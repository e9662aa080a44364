"""Where a student's code runs: a corner of the machine of its own, for one exercise.

:func:`start_child` starts :mod:`mva_tutorial.course.grading_child` for one exercise of one student:

- **its own folder**: a fresh temporary folder is the child's home and working folder; the
  package it imports is a copy (:func:`stage_package`) in which the exercise's answers (the
  ``mva_tutorial`` entries of :data:`mva_tutorial.course.checks.FORBIDDEN`) raise from their source,
  so no saved reference, ``__code__``, ``inspect.getsource`` or copy of the module reaches them;
- **isolation** (:func:`isolation`): as root on Linux with util-linux's ``unshare``, the child
  gets new mount, PID and network namespaces. In them the real package, the master notebooks,
  the submissions, the grades, ``/tmp`` and ``/var/tmp`` are empty folders, the network has no
  interface up, and when the child ends every process it started ends with it. It then drops to
  the user ``nobody``. Without root or ``unshare`` (``"limits"``), only the rest below holds,
  and :func:`isolation_warning` says what is not isolated;
- **limits** (:data:`LIMITS`): address space, CPU seconds, file size, open files and processes;
- **a process group of its own**, killed whole by :func:`stop_child`.
"""

from __future__ import annotations

import ast
import os
import shutil
import signal
import subprocess
import sys
import tempfile
from dataclasses import dataclass, field
from pathlib import Path

from .grading_child import forbidden_message

PACKAGE_DIR = Path(__file__).resolve().parents[1]  # mva_tutorial/, copied whole
LIMITS = {"RLIMIT_AS": 8 * 2**30, "RLIMIT_FSIZE": 64 * 2**20, "RLIMIT_NOFILE": 256,
          "RLIMIT_NPROC": 512}
"""The child's resource limits (``resource`` names; CPU seconds are the exercise's timeout)."""
NOBODY = (65534, 65534)  # uid, gid the child drops to when the grader runs as root


def _namespaces_work() -> bool:
    if os.name != "posix" or os.geteuid() != 0 or shutil.which("unshare") is None:
        return False
    try:
        res = subprocess.run(["unshare", "--mount", "--net", "--pid", "--fork", "--kill-child",
                              "--mount-proc", "true"], capture_output=True, timeout=20)
    except (OSError, subprocess.TimeoutExpired):
        return False
    return res.returncode == 0


_ISOLATION: dict[str, str] = {}


def isolation(requested: str = "auto") -> str:
    """``"namespaces"`` or ``"limits"``: what :func:`start_child` uses.

    ``requested`` is ``"auto"`` (namespaces where they work), ``"namespaces"`` (an error where
    they do not) or ``"limits"``.
    """
    if requested not in ("auto", "namespaces", "limits"):
        raise ValueError(f"isolation must be auto, namespaces or limits, got {requested!r}")
    if requested == "limits":
        return "limits"
    if "probe" not in _ISOLATION:
        _ISOLATION["probe"] = "namespaces" if _namespaces_work() else "limits"
    found = _ISOLATION["probe"]
    if requested == "namespaces" and found != "namespaces":
        raise ValueError("namespace isolation needs root on Linux and util-linux's unshare; run "
                         "the grader as root (in a container: docs/course.md) or pass "
                         "--isolation limits")
    return found


def isolation_warning(mode: str) -> str:
    """What ``mode`` does not isolate (empty for ``"namespaces"``)."""
    if mode == "namespaces":
        return ""
    user = ("" if can_drop_privileges(mode) or os.geteuid() != 0 else
            " It runs as root: the interpreter sits in a folder the user nobody cannot enter.")
    return ("warning: the students' code runs with limits and a process group of its own, but "
            "not isolated: it can read the master notebooks, the other submissions and the "
            "network, and a detached process can outlive its exercise." + user + " Run the "
            "grader as root on Linux with util-linux's unshare (in a container: "
            "docs/course.md) to isolate it.")


def _body_span(node: ast.FunctionDef) -> tuple[int, int, int]:
    first = node.body[0]
    if first.lineno == node.lineno:
        raise ValueError(f"{node.name}: a one-line function cannot be staged")
    return first.lineno - 1, node.end_lineno, first.col_offset


def _find(tree: ast.Module, path: list[str]) -> ast.FunctionDef | None:
    body = tree.body
    node = None
    for name in path:
        node = next((n for n in body if isinstance(n, (ast.FunctionDef, ast.AsyncFunctionDef,
                                                       ast.ClassDef)) and n.name == name), None)
        if node is None:
            return None
        body = node.body
    return node if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)) else None


def stage_package(dest: Path, forbidden: list[str]) -> Path:
    """Copy the package to ``dest/mva_tutorial`` with the bodies of the ``mva_tutorial``
    functions of ``forbidden`` (``"mva_tutorial.ops.symmetry:closure"``, ``"...:Cls.method"``)
    replaced by a ``raise``; compile it. Returns ``dest``."""
    target = dest / "mva_tutorial"
    shutil.copytree(PACKAGE_DIR, target, ignore=shutil.ignore_patterns("__pycache__", "*.pyc"))
    by_file: dict[Path, list[str]] = {}
    for spec in forbidden:
        mod, _, attr = spec.partition(":")
        if mod.split(".")[0] != "mva_tutorial":
            continue
        rel = Path(*mod.split(".")[1:])
        file = target / rel.with_suffix(".py")
        if not file.exists():
            file = target / rel / "__init__.py"
        by_file.setdefault(file, []).append(spec)
    for file, specs in by_file.items():
        lines = file.read_text().splitlines()
        tree = ast.parse("\n".join(lines))
        spans = []
        for spec in specs:
            node = _find(tree, spec.partition(":")[2].split("."))
            if node is None:
                raise ValueError(f"{spec}: no such function in the package to stage")
            spans.append((*_body_span(node), spec.replace(":", ".")))
        for start, end, indent, name in sorted(spans, reverse=True):
            lines[start:end] = [" " * indent + f"raise RuntimeError({forbidden_message(name)!r})"]
        file.write_text("\n".join(lines) + "\n")
    subprocess.run([sys.executable, "-m", "compileall", "-q", str(target)], check=True,
                   capture_output=True)
    return dest


@dataclass
class Child:
    """A running exercise child: the process, its pipes and its folder."""

    proc: subprocess.Popen
    answers: object  # the readable end of the child's fd 3
    folder: Path
    warnings: list[str] = field(default_factory=list)


def _prefixes() -> list[Path]:
    return [Path(p).resolve() for p in dict.fromkeys([sys.base_prefix, sys.prefix])]


def private_ancestors(hidden: list[str] = ()) -> list[tuple[str, str]]:
    """``(ancestor, needed)`` for each folder the interpreter needs (its prefixes) that sits
    under a folder others cannot enter (an interpreter in a home folder of mode 700) or
    under one of ``hidden`` (a virtual environment in ``/tmp``): the child, as ``nobody``,
    sees ``needed`` through a bind mount in an open, otherwise empty ``ancestor``."""
    out = []
    for path in _prefixes():
        for anc in reversed(path.parents):
            if anc == Path("/"):
                continue
            if not anc.stat().st_mode & 0o001 or str(anc) in hidden:
                out.append((str(anc), str(path)))
                break
    return out


def can_drop_privileges(mode: str) -> bool:
    """Whether the child can run as ``nobody``: in the namespaces (which open the way to the
    interpreter), or where the interpreter's folders are open to every user."""
    return mode == "namespaces" or not private_ancestors()


_SETUP = """set -e
mount --make-rprivate /
mount --bind "$MVA_EX" /dev/shm
mount --bind "$MVA_PKG" /dev/shm/pkg
mount -o remount,bind,ro /dev/shm/pkg
i=0
for pair in $MVA_EXPOSE; do
  anc=${pair%%:*}; need=${pair#*:}
  mkdir -p /dev/shm/.expose$i; mount --bind "$need" /dev/shm/.expose$i
  mount -t tmpfs -o size=1m,mode=755 tmpfs "$anc"; mkdir -p "$need"
  mount --bind /dev/shm/.expose$i "$need"; i=$((i+1))
done
for d in $MVA_HIDE; do
  if [ -d "$d" ]; then mount -t tmpfs -o size=1m,mode=755 tmpfs "$d"
  elif [ -e "$d" ]; then mount --bind /dev/null "$d"; fi
done
exec "$MVA_PYTHON" -m mva_tutorial.course.grading_child
"""


def start_child(package: Path, hide: list[Path], mode: str) -> Child:
    """Start the child for one exercise with the staged ``package`` (:func:`stage_package`),
    the paths of ``hide`` emptied (``"namespaces"``). The caller sends the job
    (:func:`mva_tutorial.course.grading_wire.write_frame` on ``child.proc.stdin``) and reads the
    answers from ``child.answers``; :func:`stop_child` ends it."""
    folder = Path(tempfile.mkdtemp(prefix="mva-grade-"))
    (folder / "work").mkdir()
    (folder / "pkg").mkdir()
    root = os.geteuid() == 0 if os.name == "posix" else False
    if root:
        os.chown(folder / "work", *NOBODY)
        os.chmod(folder, 0o755)
    read_end, write_end = os.pipe()
    env = {k: v for k, v in os.environ.items() if not k.startswith("MVA_")}
    env.update(PYTHONDONTWRITEBYTECODE="1", OMP_NUM_THREADS="1", MVA_ANSWER_FD=str(write_end))
    if mode == "namespaces":
        hidden = list(dict.fromkeys(["/tmp", "/var/tmp", str(PACKAGE_DIR)]
                                    + [str(Path(p).resolve()) for p in hide]))
        expose = private_ancestors(hidden)
        covered = {a for a, _ in expose}  # emptied by the expose step already
        env.update(MVA_EX=str(folder), MVA_PKG=str(package), MVA_PYTHON=sys.executable,
                   MVA_HIDE=" ".join(h for h in hidden if h not in covered),
                   PYTHONPATH="/dev/shm/pkg",
                   MVA_EXPOSE=" ".join(f"{a}:{n}" for a, n in expose))
        cmd = ["unshare", "--mount", "--net", "--pid", "--fork", "--kill-child", "--mount-proc",
               "sh", "-c", _SETUP]
        cwd = "/"
    else:
        env.update(PYTHONPATH=str(package))
        cmd = [sys.executable, "-m", "mva_tutorial.course.grading_child"]
        cwd = str(folder / "work")
    proc = subprocess.Popen(cmd, stdin=subprocess.PIPE, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, cwd=cwd, env=env, pass_fds=(write_end,),
                            start_new_session=True)
    os.close(write_end)
    return Child(proc, os.fdopen(read_end, "rb", buffering=0), folder)


def child_job_paths(mode: str, folder: Path) -> str:
    """The child's working folder, as the child sees it."""
    return "/dev/shm/work" if mode == "namespaces" else str(folder / "work")


def stop_child(child: Child) -> None:
    """Kill the child's whole process group, close its pipes and remove its folder."""
    try:
        os.killpg(child.proc.pid, signal.SIGKILL)
    except (ProcessLookupError, PermissionError):
        pass
    for stream in (child.proc.stdin, child.answers, child.proc.stderr):
        try:
            stream.close()
        except (OSError, AttributeError):
            pass
    try:
        child.proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        pass
    shutil.rmtree(child.folder, ignore_errors=True)
