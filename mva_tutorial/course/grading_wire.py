"""What travels between the grader and the process that runs a student's code: plain data only.

The grader (:mod:`mva_tutorial.course.grading`) runs the master's check cell in its own process.
Each time the checker calls the student's function, the call goes to the exercise's child process
(:mod:`mva_tutorial.course.grading_child`) as a frame of plain data, and the child answers with the
result as plain data. A frame is ``torch.save`` of nested dicts, lists, tuples, tensors,
numbers, strings and ``None``, read back with ``torch.load(weights_only=True)``: no pickled
code ever reaches the grader, so nothing the student's code defines runs in it.

Gradients travel as numbers too. When an argument tensor requires grad, the child computes,
for every tensor of the result that has a graph, the gradient of its **sum** with respect to
each such argument; the grader rebuilds the tensor with :class:`ReplayGrad`, whose backward
returns those gradients. ``torch.autograd.grad(out.sum(), leaf)`` (and the gradient of a
scalar result) is then exactly the student's; other reductions of a non-scalar result are not
reproduced, and the checkers use none.

Convention: a frame is an 8-byte big-endian length followed by that many bytes.

>>> import io
>>> buf = io.BytesIO()
>>> write_frame(buf, {"x": torch.ones(2), "n": 3})
>>> _ = buf.seek(0)
>>> read_frame(buf)["n"]
3
"""

from __future__ import annotations

import io
import os
import select
import struct
import time
import warnings

import numpy as np
import torch

MAX_FRAME = 256 * 2**20  # bytes: a result larger than this is refused
_HEADER = struct.Struct(">Q")


class WireError(RuntimeError):
    """A frame that is not plain data, too large, or cut short."""


def write_frame(stream, obj) -> None:
    """Write ``obj`` (plain data, see the module docstring) as one frame to ``stream``."""
    buf = io.BytesIO()
    torch.save(obj, buf)
    data = buf.getvalue()
    if len(data) > MAX_FRAME:
        raise WireError(f"a frame of {len(data)} bytes is over the limit of {MAX_FRAME}")
    stream.write(_HEADER.pack(len(data)) + data)
    stream.flush()


def _read_exact(stream, n: int, deadline: float | None) -> bytes:
    if deadline is None:
        return stream.read(n)
    chunks, got = [], 0
    while got < n:
        left = deadline - time.monotonic()
        if left <= 0 or not select.select([stream], [], [], left)[0]:
            raise TimeoutError("no answer before the time limit")
        chunk = os.read(stream.fileno(), n - got)
        if not chunk:
            break
        chunks.append(chunk)
        got += len(chunk)
    return b"".join(chunks)


def read_frame(stream, deadline: float | None = None):
    """Read one frame written by :func:`write_frame`; :class:`WireError` if it is not one,
    ``TimeoutError`` if none is complete by ``deadline`` (a ``time.monotonic()`` value)."""
    head = _read_exact(stream, _HEADER.size, deadline)
    if len(head) < _HEADER.size:
        raise WireError("the stream ended before a frame")
    (size,) = _HEADER.unpack(head)
    if size > MAX_FRAME:
        raise WireError(f"a frame announces {size} bytes, over the limit of {MAX_FRAME}")
    data = _read_exact(stream, size, deadline)
    if len(data) < size:
        raise WireError(f"a frame of {size} bytes ended after {len(data)}")
    try:
        with warnings.catch_warnings():  # a protocol-4 pickle of plain data is fine
            warnings.simplefilter("ignore", UserWarning)
            return torch.load(io.BytesIO(data), weights_only=True, map_location="cpu")
    except Exception as exc:  # noqa: BLE001  (anything that is not plain data)
        raise WireError(f"a frame that is not plain data: {type(exc).__name__}: "
                        f"{str(exc)[:200]}") from None


def encode_args(args) -> tuple[object, list[tuple]]:
    """``(plain args, paths of the tensors that require grad)`` of a checker's arguments."""
    paths: list[tuple] = []

    def walk(x, path):
        if isinstance(x, torch.Tensor):
            if x.requires_grad:
                paths.append(path)
            return x.detach().clone()
        if isinstance(x, dict):
            return {k: walk(v, (*path, k)) for k, v in x.items()}
        if isinstance(x, (list, tuple)):
            return type(x)(walk(v, (*path, i)) for i, v in enumerate(x))
        return x

    return walk(list(args), ()), paths


def get_path(obj, path: tuple):
    """The item of nested containers ``obj`` at ``path``."""
    for key in path:
        obj = obj[key]
    return obj


def set_requires_grad(args, paths: list[tuple]) -> list[torch.Tensor]:
    """Mark the tensors of ``args`` at ``paths`` as leaves that require grad; returns them."""
    leaves = []
    for path in paths:
        t = get_path(args, path)
        if not isinstance(t, torch.Tensor) or not t.is_floating_point():
            raise WireError(f"argument {path} is not a float tensor")
        t.requires_grad_(True)
        leaves.append(t)
    return leaves


def encode_result(result, leaves: list[torch.Tensor], depth: int = 0):
    """The student's ``result`` as plain data; each tensor with a graph carries the gradients
    of its sum with respect to ``leaves`` (``None`` where it does not depend on one)."""
    if depth > 8:
        return {"__kind__": "other", "type": "nested too deep", "repr": ""}
    if isinstance(result, torch.Tensor):
        value = result.detach().clone().as_subclass(torch.Tensor)
        if not result.requires_grad or not leaves:
            return {"__kind__": "tensor", "value": value, "grad": None,
                    "graph": bool(result.requires_grad)}
        grads = torch.autograd.grad(result.sum(), leaves, allow_unused=True, retain_graph=True)
        return {"__kind__": "tensor", "value": value, "graph": True,
                "grad": [None if g is None else g.detach().clone() for g in grads]}
    if isinstance(result, np.ndarray) and result.dtype != object:
        return {"__kind__": "ndarray", "value": torch.from_numpy(np.array(result))}
    if isinstance(result, (np.floating, np.integer, np.bool_)):
        return result.item()
    if result is None or isinstance(result, (bool, int, float, str)):
        return result
    if isinstance(result, dict) and all(isinstance(k, str) for k in result):
        return {"__kind__": "dict", "items": {k: encode_result(v, leaves, depth + 1)
                                              for k, v in result.items()}}
    if isinstance(result, (list, tuple)):
        return {"__kind__": type(result).__name__,
                "items": [encode_result(v, leaves, depth + 1) for v in result]}
    return {"__kind__": "other", "type": type(result).__name__, "repr": repr(result)[:200]}


class ReplayGrad(torch.autograd.Function):
    """``value`` in the forward; in the backward, ``grad_output * grad_i`` for each leaf i
    (``grad_i`` the gradient of the student's result's sum, computed in the child)."""

    @staticmethod
    def forward(ctx, value, grads, *leaves):  # noqa: D102
        ctx.grads = grads
        return value.clone()

    @staticmethod
    def backward(ctx, grad_output):  # noqa: D102
        out = []
        for g in ctx.grads:
            if g is None:
                out.append(None)
            elif grad_output.dim() == 0:
                out.append(grad_output * g)
            else:  # d(sum)/d(leaf): the backward of a sum passes ones
                out.append(grad_output.mean() * g)
        return (None, None, *out)


def _opaque(type_name: str, text: str) -> object:
    cls = type(type_name, (), {"__repr__": lambda self: text or f"<{type_name}>"})
    return cls()


def decode_result(plain, leaves: list[torch.Tensor]):
    """The student's result rebuilt in the grader: tensors with a graph get their gradients
    back through :class:`ReplayGrad` (with respect to the grader's own ``leaves``)."""
    if not isinstance(plain, dict) or "__kind__" not in plain:
        if plain is None or isinstance(plain, (bool, int, float, str)):
            return plain
        raise WireError(f"an unexpected {type(plain).__name__} in a result")
    kind = plain["__kind__"]
    if kind == "tensor":
        value = plain["value"]
        if not isinstance(value, torch.Tensor):
            raise WireError("a tensor entry without a tensor")
        if not plain.get("graph"):
            return value
        grads = plain.get("grad") or [None] * len(leaves)
        if len(grads) != len(leaves) or not value.is_floating_point():
            raise WireError("gradients that do not match the arguments")
        used = [leaf for leaf, g in zip(leaves, grads) if g is not None]
        if not used:  # a graph, but none through the arguments
            anchor = torch.zeros((), dtype=value.dtype, requires_grad=True)
            return value + anchor * 0
        kept = [g.to(leaf.dtype) for leaf, g in zip(leaves, grads) if g is not None]
        return ReplayGrad.apply(value, kept, *used)
    if kind == "ndarray":
        return plain["value"].numpy()
    if kind == "dict":
        return {k: decode_result(v, leaves) for k, v in plain["items"].items()}
    if kind in ("list", "tuple"):
        items = [decode_result(v, leaves) for v in plain["items"]]
        return items if kind == "list" else tuple(items)
    if kind == "other":
        return _opaque(str(plain.get("type", "object")), str(plain.get("repr", "")))
    raise WireError(f"an unknown entry {kind!r} in a result")

