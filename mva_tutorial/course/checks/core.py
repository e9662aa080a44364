"""Machinery shared by the exercise checkers of :mod:`mva_tutorial.course.checks`: the failure type,
the known-mistake hints, the comparison and the messages.

A checker calls the student's function on a list of named cases (:func:`.guard.call`, under
the guard), compares each result with
the package's implementation, and either prints one ``"check_x: passed (...)"`` line or raises
:class:`CheckFailed` (an ``AssertionError``, so nbgrader and pytest treat it as a failed test)
whose message names the case, the first entry that differs (expected against got) and, when
the result matches a known wrong answer, the likely mistake.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
import torch

HIDDEN_SEED = 1000
"""``check_x(fn, hidden=True)`` draws its random cases from seeds shifted by this when no
instructor's secret is set (:func:`set_hidden_secret`): other inputs than the ones a student
sees, but known to anyone who reads the package."""

_SECRET_OFFSET: list[int] = []


def set_hidden_secret(secret: bytes | None) -> None:
    """Derive the hidden cases' seed shift from an instructor's ``secret`` (``None``: back to
    :data:`HIDDEN_SEED`). The grader calls it with ``--secret FILE`` or
    ``MVA_GRADER_SECRET``; the package holds no secret, so its hidden cases cannot be
    computed ahead from the package alone.

    >>> set_hidden_secret(b"course 2027"); hidden_seed(True) != HIDDEN_SEED
    True
    >>> set_hidden_secret(None); hidden_seed(True), hidden_seed(False)
    (1000, 0)
    """
    import hashlib

    _SECRET_OFFSET.clear()
    if secret is not None:
        if not secret:
            raise ValueError("the grading secret is empty: put a long random string in it")
        digest = hashlib.sha256(b"mva-tutorial hidden cases\0" + bytes(secret)).digest()
        _SECRET_OFFSET.append(2000 + int.from_bytes(digest[:6], "big"))


def hidden_seed(hidden: bool) -> int:
    """The seed shift of the hidden cases (0 for the visible ones)."""
    if not hidden:
        return 0
    return _SECRET_OFFSET[0] if _SECRET_OFFSET else HIDDEN_SEED


class CheckFailed(AssertionError):
    """The student's function disagrees with the package; the message says where and how."""


@dataclass
class Mistake:
    """A known wrong answer: ``hint`` is shown when the result looks like it.

    Give ``wrong`` (the result the mistake produces on this case, compared with ``allclose``)
    or ``test`` (a predicate on the student's result), or both (either one matching counts).
    """

    hint: str
    wrong: object = None
    test: Callable[[torch.Tensor], bool] | None = None

    def matches(self, got: torch.Tensor) -> bool:
        if self.test is not None:
            try:
                if bool(self.test(got)):
                    return True
            except Exception:  # a predicate that cannot apply simply does not match
                pass
        if self.wrong is None:
            return False
        wrong = torch.as_tensor(self.wrong, dtype=torch.float64)
        if wrong.shape != got.shape:
            return False
        both_nan = torch.isnan(wrong) & torch.isnan(got)
        close = torch.isclose(got, wrong, rtol=1e-4, atol=1e-6) | both_nan
        return bool(close.all())


def describe(args: Sequence, names: Sequence[str]) -> str:
    """``"points (2, 3) float64, sym='rot4_z'"``: the inputs of a case, for messages."""
    parts = []
    for name, a in zip(names, args):
        if isinstance(a, torch.Tensor):
            parts.append(f"{name} {tuple(a.shape)} {str(a.dtype).replace('torch.', '')}")
        elif isinstance(a, (list, tuple)) and len(a) > 4:
            parts.append(f"{name} ({len(a)} values from {a[0]} to {a[-1]})")
        else:
            parts.append(f"{name}={a!r}")
    return ", ".join(parts)


def clone_args(args: Sequence) -> list:
    """Copies of the tensors, so a function that writes into its inputs cannot fool a check."""
    return [a.clone() if isinstance(a, torch.Tensor) else a for a in args]


def as_tensor(check: str, what: str, got, case: str) -> torch.Tensor:
    """The student's result as a float64 tensor (numpy arrays and numbers are accepted)."""
    if isinstance(got, torch.Tensor):
        return got.detach().to(torch.float64)
    if isinstance(got, (np.ndarray, float, int, np.floating, np.integer)) and not isinstance(
            got, bool):
        return torch.as_tensor(np.asarray(got, dtype=np.float64))
    raise CheckFailed(f"{check}: on case '{case}' {what} should be a tensor, got "
                      f"{type(got).__name__}: {str(got)[:200]}")


def _fmt(x: float) -> str:
    return f"{x:.6g}"


def _hints(got: torch.Tensor, mistakes: Sequence[Mistake]) -> str:
    found = [m.hint for m in mistakes if m.matches(got)]
    if not found:
        return ""
    return "\n  Likely mistake: " + "\n  Likely mistake: ".join(dict.fromkeys(found))


def compare(check: str, what: str, got, expected: torch.Tensor, case: str, inputs: str,
            mistakes: Sequence[Mistake] = (), atol: float = 1e-5, rtol: float = 1e-4) -> None:
    """Raise :class:`CheckFailed` unless ``got`` equals ``expected`` (shape, then values).

    The message gives the case and its inputs, the first differing index with expected and
    got, how many entries differ, and the hints of the ``mistakes`` that ``got`` matches.
    """
    got_t = as_tensor(check, what, got, case)
    exp = torch.as_tensor(expected).detach().to(torch.float64)
    head = f"{check}: wrong {what} on case '{case}' ({inputs})."
    if got_t.shape != exp.shape:
        raise CheckFailed(f"{head}\n  expected shape {tuple(exp.shape)}, got "
                          f"{tuple(got_t.shape)}" + _hints(got_t, mistakes))
    bad = ~(torch.isclose(got_t, exp, rtol=rtol, atol=atol) | (torch.isnan(got_t)
                                                               & torch.isnan(exp)))
    if not bool(bad.any()):
        return
    n_bad, n = int(bad.sum()), bad.numel()
    if exp.dim() == 0:
        where = f"  expected {_fmt(float(exp))}, got {_fmt(float(got_t))}"
    else:
        idx = tuple(int(i) for i in bad.nonzero()[0])
        where = (f"  at index {idx}: expected {_fmt(float(exp[idx]))}, got "
                 f"{_fmt(float(got_t[idx]))} ({n_bad} of {n} entries differ)")
    nonfinite = ~torch.isfinite(got_t) & torch.isfinite(exp)
    if bool(nonfinite.any()):
        k = int(nonfinite.sum())
        where += f"\n  {k} {'entry is' if k == 1 else 'entries are'} NaN or inf where the answer " \
                 "is finite"
    raise CheckFailed(f"{head}\n{where}" + _hints(got_t, mistakes))


def unpack(check: str, got, n: int, names: str, case: str) -> tuple:
    """Check that the function returned a tuple of ``n`` things (``names`` for the message)."""
    if not isinstance(got, (tuple, list)) or len(got) != n:
        kind = f"a {type(got).__name__}" if not isinstance(got, (tuple, list)) else \
            f"{len(got)} values"
        raise CheckFailed(f"{check}: on case '{case}' your function should return {n} values "
                          f"({names}), got {kind}")
    return tuple(got)


def passed(check: str, cases: Sequence[str], extra: str = "", n: int | None = None) -> None:
    """Print the one-line success message (``n`` cases, default ``len(cases)``)."""
    more = f"; {extra}" if extra else ""
    n = len(cases) if n is None else n
    print(f"{check}: passed ({n} cases: {'; '.join(cases)}{more})")
