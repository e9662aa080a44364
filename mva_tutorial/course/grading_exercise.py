"""One exercise of one student: the student's code in a child, the master's check in the grader.

:func:`grade_exercise` starts the exercise's child (:mod:`.grading_sandbox`), sends it the
student's exercise cells of the notebook in order, and then runs the **master's** check cell
in the grader's own process. The names the check cell takes from the student's notebook
(``my_closure``, ...) are bound to :class:`StudentFunction` proxies: calling one sends the
arguments to the child as plain data and returns the child's answer as plain data
(:mod:`.grading_wire`). So the comparison with the reference, the points and the message are
the grader's alone: nothing the student's code prints, writes or patches can score.

The visible cases run first; a failure in the hidden cases (the ``### BEGIN HIDDEN TESTS``
region) is reported by its first line and its hints only, never by the expected values.

Before any of it, a student's function whose body is the package's answer copied verbatim
(compared as syntax trees, docstrings aside) scores 0.
"""

from __future__ import annotations

import ast
import builtins
import contextlib
import importlib
import inspect
import io
import textwrap
import time
from dataclasses import dataclass

from . import grading_sandbox as sandbox
from . import grading_wire as wire
from .markers import BEGIN_HIDDEN, END_HIDDEN, strip_hidden_tests

__all__ = ["CHILD_START_S", "copied_reference", "ExerciseFailed", "free_names", "grade_exercise",
           "Outcome", "StudentError", "StudentFunction"]

CHILD_START_S = 30.0  # seconds the child may take to start, on top of the exercise's time


class ExerciseFailed(BaseException):
    """The exercise scores 0 whatever the checker does; the message says why (a
    ``BaseException``, so the checkers' ``call`` lets it through untouched)."""


def free_names(source: str) -> list[str]:
    """Names ``source`` reads that it neither binds nor finds in builtins, in order.

    >>> free_names("from mva_tutorial.course import checks\\nchecks.check_closure(my_closure)")
    ['my_closure']
    """
    tree = ast.parse(source)
    bound = set(dir(builtins))
    for node in ast.walk(tree):
        if isinstance(node, (ast.Import, ast.ImportFrom)):
            bound |= {(a.asname or a.name).split(".")[0] for a in node.names}
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            bound.add(node.id)
        elif isinstance(node, (ast.FunctionDef, ast.ClassDef)):
            bound.add(node.name)
    seen: list[str] = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Name) and isinstance(node.ctx, ast.Load) and \
                node.id not in bound and node.id not in seen:
            seen.append(node.id)
    return seen


def _hidden_part(check: str) -> str:
    lines, keep, inside = check.splitlines(), [], False
    for line in lines:
        if line.strip() == BEGIN_HIDDEN:
            inside = True
        elif line.strip() == END_HIDDEN:
            inside = False
        elif inside:
            keep.append(line)
    return "\n".join(keep)


def _bodies(source: str) -> dict[str, str]:
    """Function name -> dump of its body without a docstring, for every def in ``source``."""
    out = {}
    try:
        tree = ast.parse(textwrap.dedent(source))
    except SyntaxError:
        return out
    for node in ast.walk(tree):
        if isinstance(node, (ast.FunctionDef, ast.AsyncFunctionDef)):
            body = node.body
            if body and isinstance(body[0], ast.Expr) and isinstance(
                    getattr(body[0], "value", None), ast.Constant) and isinstance(
                    body[0].value.value, str):
                body = body[1:]
            out[node.name] = ast.dump(ast.Module(body=body, type_ignores=[]))
    return out


def copied_reference(source: str, forbidden: list[str]) -> str | None:
    """The package function of ``forbidden`` whose body a function of ``source`` repeats."""
    mine = set(_bodies(source).values())
    for spec in forbidden:
        mod, _, path = spec.partition(":")
        if mod.split(".")[0] != "mva_tutorial":
            continue
        try:
            obj = importlib.import_module(mod)
            for part in path.split("."):
                obj = getattr(obj, part)
            ref = inspect.getsource(obj)
        except (ImportError, AttributeError, OSError, TypeError):
            continue
        if set(_bodies(ref).values()) & mine:
            return spec.replace(":", ".")
    return None


def _ended(child: sandbox.Child) -> str:
    """Why the child ended, in words (its exit status; the CPU limit as a time limit)."""
    try:
        code = child.proc.wait(timeout=5)
    except Exception:  # noqa: BLE001
        return "it stopped answering"
    if code in (-24, 128 + 24, 152):  # SIGXCPU, directly or through unshare
        return "its CPU time limit was exceeded"
    if code in (-9, 137):
        return "it was killed (out of memory or a limit)"
    return f"exit status {code}"


class StudentFunction:
    """The grader's stand-in for a function defined in the child: calls travel as data."""

    runs_elsewhere = True  # the checkers' guard applies in the child, not here

    def __init__(self, name: str, child: sandbox.Child, deadline: float):
        self.__name__ = self.__qualname__ = name
        self._child, self._deadline = child, deadline

    def __repr__(self) -> str:
        return f"<your function {self.__name__}>"

    def __call__(self, *args):
        from .checks.guard import ReferenceUsed

        plain, paths = wire.encode_args(args)
        leaves = [wire.get_path(list(args), p) for p in paths]
        try:
            wire.write_frame(self._child.proc.stdin, {"name": self.__name__, "args": plain,
                                                      "grad": paths})
            answer = wire.read_frame(self._child.answers, self._deadline)
        except TimeoutError:
            raise ExerciseFailed("time limit exceeded") from None
        except (BrokenPipeError, wire.WireError, OSError):
            raise ExerciseFailed(f"the exercise's process ended before answering: "
                                 f"{_ended(self._child)}") from None
        if not isinstance(answer, dict):
            raise ExerciseFailed("the exercise's process sent something that is not an answer")
        if answer.get("ok"):
            return wire.decode_result(answer.get("result"), leaves)
        kind, text = answer.get("kind"), str(answer.get("message", ""))
        if kind == "not_implemented":
            raise NotImplementedError(text)
        if kind == "reference":
            raise ReferenceUsed(f"{self.__name__} calls {text.split(' is what')[0]}, the "
                                "package's answer to this exercise (or a library function the "
                                "exercise asks you to write yourself): use your own "
                                "implementation")
        name = str(answer.get("type", "Error"))
        raise type(name if name.isidentifier() else "Error", (StudentError,), {})(text)


class StudentError(Exception):
    """An exception the student's function raised in the child, under its own type name."""


@dataclass
class Outcome:
    """What one exercise scored: passed, the message, the warnings."""

    passed: bool
    message: str
    warnings: tuple[str, ...] = ()


def _run_check(source: str, ns: dict) -> str:
    captured = io.StringIO()
    with contextlib.redirect_stdout(captured):
        exec(compile(source, "<check cell>", "exec"), ns)
    return (captured.getvalue().strip().splitlines() or ["passed"])[-1]


def _failure(exc: BaseException, hidden: bool) -> str:
    text = str(exc).strip() or type(exc).__name__
    if not isinstance(exc, AssertionError):
        text = f"{type(exc).__name__}: {text}"
    if isinstance(exc, NameError):
        name = getattr(exc, "name", None) or text
        text = (f"{name} is not defined by the notebook's exercise cells: define it in its "
                "exercise cell (the cell the check follows)")
    if not hidden:
        return text
    lines = text.splitlines()
    keep = [lines[0]] + [ln for ln in lines[1:] if "Likely mistake" in ln]
    return "a hidden case fails: " + "\n".join(keep)


def _ready(frame, names: list[str]) -> tuple[dict[str, str], list[tuple[int, str, str]]]:
    """The child's "ready" frame, checked: ``({name: kind}, [(cell, type, message)])`` for the
    ``names`` the check takes (anything else raises: the child is not trusted)."""
    if not isinstance(frame, dict) or frame.get("ready") is not True:
        raise ValueError("not a ready frame")
    defined = {str(k): str(v) for k, v in dict(frame.get("defined", {})).items() if k in names}
    errors = [(int(e["cell"]), str(e["type"]), str(e["message"]))
              for e in list(frame.get("errors", []))]
    return defined, errors


def grade_exercise(cells: list[str], check: str, exercise: str, timeout: float,
                   mode: str, package, hide: list) -> Outcome:
    """Run the student's ``cells`` (the last is the graded exercise) in a child and the master
    ``check`` cell here; see the module docstring."""
    from .checks import FORBIDDEN

    forbidden = list(FORBIDDEN.get(exercise, ()))
    copied = copied_reference(cells[-1], forbidden)
    if copied:
        return Outcome(False, f"the exercise cell repeats the body of {copied}, the package's "
                              "answer: write your own implementation")
    names = free_names(check)
    child = sandbox.start_child(package, hide, mode)
    deadline = time.monotonic() + timeout + CHILD_START_S
    try:
        job = {"cells": cells, "names": names, "forbidden": forbidden,
               "cwd": sandbox.child_job_paths(mode, child.folder),
               "user": list(sandbox.NOBODY) if sandbox.can_drop_privileges(mode) else None,
               "limits": {**sandbox.LIMITS, "RLIMIT_CPU": int(timeout + CHILD_START_S)}}
        try:
            wire.write_frame(child.proc.stdin, job)
            wire.read_frame(child.answers, deadline)  # "started": the limits are in place
        except (BrokenPipeError, OSError, wire.WireError, TimeoutError):
            child.proc.kill()
            err = child.proc.stderr.read().decode(errors="replace").strip().splitlines()
            return Outcome(False, "the exercise's process did not start "
                                  f"(exit {child.proc.wait()}): {(err or [''])[-1][:300]}")
        deadline = time.monotonic() + timeout
        try:
            ready = wire.read_frame(child.answers, deadline)
        except TimeoutError:
            return Outcome(False, f"time limit of {timeout:g} s exceeded")
        except (BrokenPipeError, OSError, wire.WireError):
            return Outcome(False, "the exercise's process ended while running the cells: "
                                  f"{_ended(child)}")
        try:
            defined, errors = _ready(ready, names)
        except (AttributeError, KeyError, TypeError, ValueError):
            return Outcome(False, "the exercise's process sent something that is not its "
                                  "answer (a frame written by the student's code?)")
        warnings = tuple(
            f"{'the exercise cell' if cell == len(cells) - 1 else 'an earlier exercise cell'}"
            f" raised {kind}: {text[:200]}" for cell, kind, text in errors)
        ns: dict = {"__name__": "__main__"}
        for name, what in defined.items():
            ns[name] = StudentFunction(name, child, deadline) if what == "function" else \
                wire.decode_result({"__kind__": "other", "type": str(what),
                                    "repr": f"<a {what}>"}, [])
        return _run_master_check(check, ns, timeout, warnings)
    finally:
        sandbox.stop_child(child)


def _run_master_check(check: str, ns: dict, timeout: float, warnings: tuple) -> Outcome:
    """The master ``check`` cell, its visible part and then its hidden tests, on the
    student's names ``ns`` (proxies into the child): the exercise's :class:`Outcome`."""
    visible, hidden = strip_hidden_tests(check)[0], _hidden_part(check)
    part = False
    try:
        message = _run_check(visible, ns)
        if hidden.strip():
            part = True
            _run_check(hidden, ns)
    except ExerciseFailed as exc:
        text = str(exc)
        if text == "time limit exceeded":
            text = f"time limit of {timeout:g} s exceeded"
        return Outcome(False, text, warnings)
    except Exception as exc:  # noqa: BLE001  (the checker's failures and the student's)
        return Outcome(False, _failure(exc, part), warnings)
    return Outcome(True, message, warnings)
