"""No way around an exercise: while a checker runs the student's function, the package's own
answer to that exercise (and the library functions its text forbids) raise.

:data:`FORBIDDEN` maps each exercise id to ``"module:attribute"`` names. :func:`forbid` swaps
each of them, wherever the student could reach it (the module's attribute, every
``mva_tutorial`` module that re-exports it, and the globals of the student's function), for a
stand-in that records the call and raises :class:`ReferenceUsed` ("use your own
implementation"); everything is restored when the call returns. The checkers compute their
expected values outside the guard, so only the student's code is refused: they call the
student's function through :func:`call`, which runs it under :func:`forbid` and turns a
``NotImplementedError``, a crash or a forbidden call into a readable :class:`.core.CheckFailed`.
"""

from __future__ import annotations

import contextlib
import importlib
import sys
from collections.abc import Callable, Iterator, Sequence

from .core import CheckFailed, clone_args, describe

_SOFTMAX = ("torch:softmax", "torch:log_softmax", "torch.nn.functional:softmax",
            "torch.nn.functional:log_softmax", "torch:Tensor.softmax", "torch:Tensor.log_softmax",
            "torch.special:softmax", "torch.special:log_softmax")

FORBIDDEN: dict[str, tuple[str, ...]] = {
    "closure": ("mva_tutorial.ops.symmetry:closure",),
    "cont_distance": ("mva_tutorial.ops.symmetry:min_closure_distance",
                      "mva_tutorial.ops.symmetry:closure"),
    "coord_loss": ("mva_tutorial.ops.symmetry:coord_loss",),
    "spurious_loss": ("mva_tutorial.ops.symmetry:spurious_loss",),
    "project_points": ("mva_tutorial.ops.camera:project",),
    "nocs_from_depth": ("mva_tutorial.ops.camera:unproject_depth",
                        "mva_tutorial.ops.camera:unproject_depth_torch",
                        "mva_tutorial.ops.camera:unproject",
                        "mva_tutorial.ops.camera:camera_rays"),
    "cell_weights": ("mva_tutorial.ops.splat:cell_weights", "mva_tutorial.ops.splat:hat_weight"),
    "lift": ("mva_tutorial.ops.splat:lift", "mva_tutorial.ops.coverage:ground_truth_lift",
             "mva_tutorial.models.dnp:DepthPoseModel.lift_from"),
    "aggregate": ("mva_tutorial.ops.splat:aggregate",),
    "occupancy_head": ("mva_tutorial.models.heads:OccupancyHead.forward",),
    "occupancy_loss": ("mva_tutorial.models.heads:occupancy_loss",
                       "torch.nn.functional:binary_cross_entropy_with_logits",
                       "torch.nn.functional:binary_cross_entropy",
                       "torch:binary_cross_entropy_with_logits"),
    "threshold_iou": ("mva_tutorial.ops.metrics:choose_threshold",
                      "mva_tutorial.ops.metrics:best_threshold",
                      "mva_tutorial.ops.metrics:iou"),
    "ray_points": ("mva_tutorial.models.renderer:ray_points",
                   "mva_tutorial.ops.camera:camera_rays"),
    "composite": ("mva_tutorial.models.renderer:composite",
                  "mva_tutorial.models.renderer:_composite") + _SOFTMAX,
    "dnp_lift": ("mva_tutorial.models.dnp:DepthPoseModel.lift_from",),
    "joint_loss": ("mva_tutorial.course.capstone:joint_objective",
                   "mva_tutorial.models.methods:JointLoss.forward",
                   "mva_tutorial.models.methods:joint_terms",
                   "mva_tutorial.models.methods:_symmetry_terms",
                   "mva_tutorial.models.methods:_view_loss",
                   "mva_tutorial.models.methods:_view_l1"),
}
"""Exercise id -> what its student function may not call (``module:attribute[.attribute]``)."""


class ReferenceUsed(CheckFailed):
    """The student's function called what the exercise asks them to write."""


def _resolve(spec: str):
    """``"pkg.mod:Cls.attr"`` -> (owner object, attribute name, current value)."""
    mod_name, _, path = spec.partition(":")
    owner = importlib.import_module(mod_name)
    *parents, attr = path.split(".")
    for p in parents:
        owner = getattr(owner, p)
    return owner, attr, getattr(owner, attr)


def _stand_in(spec: str, hits: list[str]) -> Callable:
    name = spec.replace(":", ".")

    def forbidden(*args, **kwargs):
        hits.append(name)
        raise ReferenceUsed(f"{name} is what this exercise asks you to write: use your own "
                            "implementation")

    forbidden.__name__ = forbidden.__qualname__ = spec.rpartition(".")[2].rpartition(":")[2]
    return forbidden


@contextlib.contextmanager
def forbid(exercise: str, fn: Callable | None = None) -> Iterator[list[str]]:
    """Within the block, the names of :data:`FORBIDDEN[exercise]` raise :class:`ReferenceUsed`.

    Yields the list of forbidden names the block called (a student who catches the error still
    fails: the checker looks at the list); ``fn`` itself being one of them (the package's
    answer handed in as the student's function) counts as a call.
    """
    hits: list[str] = []
    patched: list[tuple[object, str, object]] = []
    scopes = [m for n, m in list(sys.modules.items())
              if m is not None and (n == "mva_tutorial" or n.startswith("mva_tutorial."))]
    student_globals = getattr(fn, "__globals__", None)
    try:
        for spec in FORBIDDEN.get(exercise, ()):
            try:
                owner, attr, original = _resolve(spec)
            except (ImportError, AttributeError):
                continue
            if fn is not None and (original is fn or original is getattr(fn, "__func__", None)):
                hits.append(spec.replace(":", "."))  # the reference itself, handed in
            stand_in = _stand_in(spec, hits)
            patched.append((owner, attr, original))
            setattr(owner, attr, stand_in)
            if "." in spec.partition(":")[2]:
                continue  # a method: patching its class reaches every caller
            for scope in scopes:
                for key, value in list(vars(scope).items()):
                    if value is original and scope is not owner:
                        patched.append((scope, key, original))
                        setattr(scope, key, stand_in)
            if isinstance(student_globals, dict):
                for key, value in list(student_globals.items()):
                    if value is original:
                        patched.append((student_globals, key, original))
                        student_globals[key] = stand_in
        yield hits
    finally:
        for owner, attr, original in reversed(patched):
            if isinstance(owner, dict):
                owner[attr] = original
            else:
                setattr(owner, attr, original)


def call(check: str, fn: Callable, args: Sequence, case: str, names: Sequence[str]):
    """``fn(*args)``, turning NotImplementedError and crashes into a readable CheckFailed."""
    if not callable(fn):
        raise CheckFailed(f"{check}: expected your function, got {type(fn).__name__} {fn!r}")
    fname = getattr(fn, "__name__", "your function")
    used: list[str] = []
    # a function that runs in another process (the grader's proxy of a student's function)
    # is guarded there: patching this process would only race with other checks
    guard = contextlib.nullcontext([]) if getattr(fn, "runs_elsewhere", False) else \
        forbid(check.removeprefix("check_"), fn)
    try:
        with guard as used:
            result = fn(*clone_args(args))
    except NotImplementedError:
        if used:
            raise _reference_used(check, fname, used) from None
        raise CheckFailed(
            f"{check}: {fname} is not implemented yet (it raised NotImplementedError). Replace "
            "the lines `# YOUR CODE HERE` and `raise NotImplementedError()` in the exercise "
            "cell by your code, run that cell, then run this one again."
        ) from None
    except BaseException as exc:
        if used:
            raise _reference_used(check, fname, used) from None
        if isinstance(exc, CheckFailed) or not isinstance(exc, Exception):
            raise
        raise CheckFailed(
            f"{check}: {fname} raised {type(exc).__name__} on case '{case}' "
            f"({describe(args, names)}): {exc}"
        ) from exc
    if used:  # the student caught the error and went on
        raise _reference_used(check, fname, used)
    return result


def _reference_used(check: str, fname: str, used: list[str]) -> CheckFailed:
    return CheckFailed(
        f"{check}: {fname} calls {used[0]}, the package's answer to this exercise (or a "
        "library function the exercise asks you to write yourself): use your own "
        "implementation")
