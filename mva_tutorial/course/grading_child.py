"""The process that runs one student's code for one exercise, and nothing else.

Started by :func:`mva_tutorial.course.grading_sandbox.start_child` (``python -m
mva_tutorial.course.grading_child``, from a staged copy of the package in which the exercise's
answers raise; see :mod:`.grading_sandbox`). It

1. reads the job, one frame (:mod:`.grading_wire`) on stdin: the student's exercise cells of
   one notebook in notebook order (check cells excluded, so an exercise may call the
   student's earlier ones), the library functions the exercise forbids, the limits and the
   user to run as;
2. replaces those library functions by stand-ins that raise, drops to the unprivileged user
   and applies the limits, then sends fd 1 and 2 to ``/dev/null``;
3. runs the cells in order in one namespace and answers, on the pipe the grader gave it
   (``MVA_ANSWER_FD``), a "ready" frame naming the
   functions the cells defined and the cells that raised;
4. serves calls: each request frame names a function and holds its arguments as plain data,
   and each answer holds the result as plain data (:func:`.grading_wire.encode_result`) or the
   error it raised.

Nothing it sends is a score: the grader runs the master's check cell in its own process and
compares. What a student's code prints, writes or patches here changes only this process.
"""

from __future__ import annotations

import os
import resource
import sys

REFERENCE_MARK = "@@reference@@"
"""Starts the message of a stand-in's error: the student's function called an answer."""


def forbidden_message(name: str) -> str:
    """The error message of a forbidden function's stand-in."""
    return (f"{REFERENCE_MARK} {name} is what this exercise asks you to write: use your own "
            "implementation")


def _stand_in(name: str):
    def forbidden(*args, **kwargs):
        raise RuntimeError(forbidden_message(name))

    forbidden.__name__ = forbidden.__qualname__ = name.rpartition(".")[2]
    return forbidden


def _forbid_library(specs: list[str]) -> None:
    """Replace the non-``mva_tutorial`` functions of ``specs`` (``"torch:softmax"``, ...) for
    good, with their ``torch.ops.aten`` and ``torch._C`` twins (the staged package's own
    answers raise from their source already)."""
    import importlib

    import torch

    for spec in specs:
        mod_name, _, path = spec.partition(":")
        if mod_name.split(".")[0] == "mva_tutorial":
            continue
        *parents, attr = path.split(".")
        owner = importlib.import_module(mod_name)
        for p in parents:
            owner = getattr(owner, p)
        if hasattr(owner, attr):
            setattr(owner, attr, _stand_in(spec.replace(":", ".")))
        for twin in (torch._C._VariableFunctions, torch._C._nn, torch._C._special):
            try:
                if hasattr(twin, attr):
                    setattr(twin, attr, _stand_in(f"torch._C.{attr}"))
            except (AttributeError, TypeError):  # a read-only builtin namespace
                pass
        for op in (attr, f"_{attr}", f"special_{attr}"):
            try:
                getattr(torch.ops.aten, op)
            except (AttributeError, RuntimeError):
                continue
            setattr(torch.ops.aten, op, _stand_in(f"torch.ops.aten.{op}"))
    if any(s.endswith(("softmax", "log_softmax")) for s in specs):
        torch.Tensor.softmax = _stand_in("torch.Tensor.softmax")
        torch.Tensor.log_softmax = _stand_in("torch.Tensor.log_softmax")


def _limit(job: dict) -> None:
    """Apply the job's limits and drop to its user (when the grader runs as root)."""
    limits = job.get("limits", {})
    for key, value in limits.items():
        which = getattr(resource, key)
        resource.setrlimit(which, (value, value))
    user = job.get("user")
    if user is not None and os.geteuid() == 0:
        uid, gid = user
        os.setgroups([])
        os.setgid(gid)
        os.setuid(uid)
    home = job.get("cwd")
    if home:
        os.chdir(home)
        os.environ["HOME"] = home


def _strip_magics(source: str) -> str:
    return "\n".join(line for line in source.splitlines()
                     if not line.lstrip().startswith(("%", "!")))


def _error(exc: BaseException) -> dict:
    text = str(exc).strip()
    if isinstance(exc, NotImplementedError):
        kind = "not_implemented"
    elif text.startswith(REFERENCE_MARK) or REFERENCE_MARK in text:
        kind, text = "reference", text.split(REFERENCE_MARK, 1)[1].strip()
    else:
        kind = "error"
    return {"ok": False, "kind": kind, "type": type(exc).__name__,
            "message": (text or type(exc).__name__)[:2000]}


def main() -> int:
    """Run the job on stdin, answer on fd 3 (see the module docstring)."""
    import torch

    from . import grading_wire as wire

    torch.set_num_threads(1)
    stdin = os.fdopen(0, "rb", buffering=0)
    answers = os.fdopen(int(os.environ["MVA_ANSWER_FD"]), "wb", buffering=0)
    try:
        job = wire.read_frame(stdin)
    except wire.WireError as exc:
        print(f"error: the grader's job is not a frame of plain data ({exc})", file=sys.stderr)
        return 2
    _forbid_library(list(job.get("forbidden", ())))
    _limit(job)
    wire.write_frame(answers, {"started": True})
    devnull = os.open(os.devnull, os.O_WRONLY)
    sys.stdout.flush()
    sys.stderr.flush()
    os.dup2(devnull, 1)
    os.dup2(devnull, 2)
    ns: dict = {"__name__": "__main__"}
    errors = []
    for i, source in enumerate(job["cells"]):
        try:
            exec(compile(_strip_magics(source), f"<cell {i + 1}>", "exec"), ns)
        except BaseException as exc:  # noqa: BLE001  (a student's cell may raise anything)
            errors.append({"cell": i, **_error(exc)})
    defined = {n: ("function" if callable(ns[n]) else type(ns[n]).__name__)
               for n in job.get("names", ()) if n in ns}
    wire.write_frame(answers, {"ready": True, "defined": defined, "errors": errors})
    while True:
        try:
            request = wire.read_frame(stdin)
        except wire.WireError:
            return 0
        fn = ns.get(request["name"])
        try:
            args = request["args"]
            leaves = wire.set_requires_grad(args, request.get("grad", []))
            result = fn(*args)
            answer = {"ok": True, "result": wire.encode_result(result, leaves)}
        except BaseException as exc:  # noqa: BLE001
            answer = _error(exc)
        try:
            wire.write_frame(answers, answer)
        except wire.WireError as exc:
            wire.write_frame(answers, {"ok": False, "kind": "error", "type": "WireError",
                                       "message": str(exc)})


if __name__ == "__main__":
    sys.exit(main())
