"""Small input checks shared by every module (shapes, finiteness, dtypes, sizes); the one
atomic file write lives in :mod:`mva_tutorial.files`.

Every public function of the package checks its tensors on entry with these helpers, so a
wrong shape gives one readable ``ValueError`` that names the argument, the expected layout and
what was received, instead of a traceback from deep inside torch.
"""

from __future__ import annotations

import contextlib
import contextvars
import numbers
from collections.abc import Sequence

import torch

__all__ = ["as_float_mask", "check_finite", "check_floating", "check_mask", "check_nonempty",
           "check_positive_int", "check_range", "check_resolution", "check_shape",
           "trusted_inputs", "value_checks_on"]

Dim = int | str | None


def check_shape(x: torch.Tensor, name: str, expected: Sequence[Dim], sizes: dict | None = None):
    """Check that ``x`` has the layout ``expected`` and return the dict of named sizes.

    ``expected`` lists one entry per dimension: an ``int`` (that exact size), a ``str``
    (a named size, which must agree with earlier uses of the same name in ``sizes``), or
    ``None`` (any size). A leading ``"..."`` accepts any number of leading dimensions.

    Example: ``check_shape(coords, "coords", ("B", "G", 3, "H", "W"))``.
    """
    if not isinstance(x, torch.Tensor):
        raise TypeError(f"{name} must be a torch.Tensor, got {type(x).__name__}")
    sizes = {} if sizes is None else sizes
    spec = list(expected)
    layout = "(" + ", ".join("..." if d == "..." else str(d) for d in spec) + ")"
    shape = tuple(x.shape)
    if spec and spec[0] == "...":
        spec = spec[1:]
        if x.dim() < len(spec):
            raise ValueError(
                f"{name} must have shape {layout} (at least {len(spec)} dims), got {shape}"
            )
        shape = shape[x.dim() - len(spec):]
    elif x.dim() != len(spec):
        raise ValueError(
            f"{name} must have shape {layout} ({len(spec)} dims), got {tuple(x.shape)}"
        )
    for d, (want, got) in enumerate(zip(spec, shape)):
        if want is None:
            continue
        if isinstance(want, int):
            if got != want:
                raise ValueError(
                    f"{name} must have shape {layout}, got {tuple(x.shape)} (dim {d} is {got}, "
                    f"expected {want})"
                )
        else:
            if want in sizes and sizes[want] != got:
                raise ValueError(
                    f"{name} must have shape {layout}, got {tuple(x.shape)}: {want} is {got} "
                    f"here but {sizes[want]} elsewhere"
                )
            sizes[want] = got
    return sizes


# inside trusted_inputs(): the value checks are skipped. A context variable, like torch's grad
# mode: each thread and each asyncio task sees its own setting, scoped by the context manager
_TRUSTED: contextvars.ContextVar[bool] = contextvars.ContextVar("trusted_inputs", default=False)


@contextlib.contextmanager
def trusted_inputs(enabled: bool = True):
    """Within this context (``enabled``), skip the *value* checks of the package's entry
    checks: finiteness (:func:`check_finite`), ranges (:func:`check_range`, the value part of
    :func:`check_mask`) and the other checks that read tensor values. Each of them is a full
    pass over a tensor and a host-device synchronisation (about ten per training forward),
    which a GPU pays for on every step. Shapes, dtypes and sizes are still checked (they read
    no values). For batches that were checked once already, e.g. training, where
    ``train`` checks every batch once (:func:`mva_tutorial.training.fast_path.check_batch`, one
    synchronisation) and then runs the step inside this context; everywhere else the checks
    stay on."""
    token = _TRUSTED.set(bool(enabled))
    try:
        yield
    finally:
        _TRUSTED.reset(token)


def value_checks_on() -> bool:
    """False inside :func:`trusted_inputs`: the value checks are skipped."""
    return not _TRUSTED.get()


def check_finite(x: torch.Tensor, name: str) -> None:
    """Raise ``ValueError`` if ``x`` holds NaN or infinity (skipped in :func:`trusted_inputs`)."""
    if _TRUSTED.get():
        return
    if not bool(torch.isfinite(x).all()):
        n_bad = int((~torch.isfinite(x)).sum())
        raise ValueError(
            f"{name} contains {n_bad} non-finite values (NaN or inf); clean the input or check "
            "the upstream computation that produced it"
        )


def check_floating(x: torch.Tensor, name: str) -> None:
    """Raise ``TypeError`` unless ``x`` has a floating dtype."""
    if not x.is_floating_point():
        raise TypeError(f"{name} must be a floating tensor (float32 or float64), got {x.dtype}")


def check_nonempty(sizes: dict, name: str, dims: Sequence[str] = ("B", "K")) -> None:
    """``ValueError`` when a named size of ``dims`` in ``sizes`` (from :func:`check_shape`) is
    0: an empty batch or zero views has no answer, and would fail later in a reshape."""
    for d in dims:
        if sizes.get(d) == 0:
            what = {"B": "objects", "K": "views", "G": "symmetry types", "N": "points"}.get(d, d)
            raise ValueError(f"{name} has zero {what} ({d} = 0); pass at least one")


def check_range(x: torch.Tensor, name: str, lo: float = 0.0, hi: float | None = None,
                what: str = "") -> None:
    """``x`` is a floating tensor whose values are finite and lie in ``[lo, hi]`` (``hi=None``:
    no upper bound), checked with one host-device transfer; ``TypeError`` for an integer
    tensor (integer probabilities or weights would silently truncate), ``ValueError`` naming
    the range found otherwise. ``what`` says what the values are, for the message."""
    check_floating(x, name)
    if x.numel() == 0 or _TRUSTED.get():
        return
    d = x.detach()
    low, high = torch.stack([d.min(), d.max()]).tolist()  # NaN propagates through min / max
    bad = not (low >= lo and high < float("inf") and (hi is None or high <= hi))
    if bad:
        want = f"[{lo:g}, {hi:g}]" if hi is not None else f">= {lo:g} and finite"
        raise ValueError(f"{name} must lie in {want}{' (' + what + ')' if what else ''}, got "
                         f"values in [{low:.4g}, {high:.4g}]")


def as_float_mask(mask: torch.Tensor, like: torch.Tensor) -> torch.Tensor:
    """Masks are accepted as bool or float; return a float mask of ``like``'s dtype/device."""
    return mask.to(dtype=like.dtype, device=like.device)


def check_mask(mask: torch.Tensor, name: str = "mask") -> None:
    """Masks are bool, or float / integer with values in ``[0, 1]`` (1 on the object).

    A mask saved as an 8-bit image (0 and 255) would otherwise weigh every pixel 255 times; a
    negative or NaN value has no meaning as a weight.
    """
    if not isinstance(mask, torch.Tensor):
        raise TypeError(f"{name} must be a torch.Tensor, got {type(mask).__name__}")
    if mask.dtype == torch.bool or mask.numel() == 0:
        return
    if mask.is_complex():
        raise TypeError(f"{name} must be bool or real, got {mask.dtype}")
    if _TRUSTED.get():
        return
    if mask.is_floating_point():
        check_finite(mask, name)
    elif mask.is_complex():
        raise TypeError(f"{name} must be bool or real, got {mask.dtype}")
    m = mask.detach()  # a soft mask may require grad; its range is only read here
    lo, hi = float(m.min()), float(m.max())
    if lo < 0 or hi > 1:
        raise ValueError(f"{name} values must lie in [0, 1] (1 on the object), got {lo:g} to "
                         f"{hi:g}; for an 8-bit mask pass mask > 0 (a bool mask)")


def check_positive_int(value, name: str, minimum: int = 1, maximum: int | None = None) -> int:
    """``value`` as an ``int`` in ``[minimum, maximum]``: a Python or numpy integer, never a
    ``bool`` (``True`` is not a count). ``TypeError`` for another type, ``ValueError`` for an
    integer out of range; both name the argument. The one "positive int" check of the package.

    >>> check_positive_int(32, "resolution")
    32
    >>> check_positive_int(0, "views", maximum=5)
    Traceback (most recent call last):
    ...
    ValueError: views must be an int in [1, 5], got 0
    """
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise TypeError(f"{name} must be an int, got {type(value).__name__} {value!r}")
    if value < minimum or (maximum is not None and value > maximum):
        span = f">= {minimum}" if maximum is None else f"an int in [{minimum}, {maximum}]"
        raise ValueError(f"{name} must be {span}, got {value}")
    return int(value)


def check_resolution(resolution, name: str = "resolution") -> int:
    """A grid or image resolution: :func:`check_positive_int` with ``minimum=1``.

    >>> check_resolution(16)
    16
    """
    return check_positive_int(resolution, name)
