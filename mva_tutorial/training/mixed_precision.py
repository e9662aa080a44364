"""Mixed-precision training: ``--precision fp32 | bf16 | fp16 | auto``.

- ``fp32`` (the default, and the recipe of the shipped checkpoints): no autocast.
- ``bf16``: the forward and the losses under ``torch.autocast(dtype=torch.bfloat16)``; bf16
  has fp32's exponent range, so no loss scaling. On CUDA it needs an Ampere or newer GPU
  (``torch.cuda.is_bf16_supported()``); on the CPU it runs everywhere (fast with AMX or
  AVX-512 BF16, emulated and slower on AVX2).
- ``fp16``: autocast to float16 with a ``torch.amp.GradScaler``, which scales the loss so
  that small gradients survive fp16's range and skips the steps whose gradients overflow.
  CUDA only here.
- ``auto``: bf16 where the GPU has it, fp16 on other GPUs, fp32 on the CPU.

Autocast casts the convolutions and matrix products; the splat, the closures and the losses'
reductions stay in fp32 (autocast's own lists, and the package's scatter ops take fp32). The
parameters and the optimiser's state stay fp32 (the "master weights").

>>> resolve_precision("auto", "cpu")
'fp32'
>>> resolve_precision("fp16", "cpu")
Traceback (most recent call last):
...
ValueError: --precision fp16 needs a CUDA device; use bf16 on the CPU
"""

from __future__ import annotations

import contextlib

import torch

__all__ = ["autocast", "backward_and_step", "DTYPES", "grad_scaler", "PRECISIONS",
           "resolve_precision"]

PRECISIONS = ("fp32", "bf16", "fp16", "auto")
DTYPES = {"bf16": torch.bfloat16, "fp16": torch.float16}


def resolve_precision(precision: str, device: str | torch.device) -> str:
    """``precision`` made concrete for ``device`` (``auto`` chosen); ``ValueError`` naming what
    to pass for a precision the device cannot run."""
    if precision not in PRECISIONS:
        raise ValueError(f"--precision must be one of {list(PRECISIONS)}, got {precision!r}")
    kind = torch.device(device).type
    if precision == "auto":
        if kind != "cuda":
            return "fp32"
        return "bf16" if torch.cuda.is_bf16_supported() else "fp16"
    if precision == "fp16" and kind != "cuda":
        raise ValueError("--precision fp16 needs a CUDA device; use bf16 on the CPU")
    if precision == "bf16" and kind == "cuda" and not torch.cuda.is_bf16_supported():
        raise ValueError("this GPU has no bf16 (it predates Ampere); use --precision fp16")
    return precision


def autocast(precision: str, device: str | torch.device):
    """The context the forward and the losses run in: autocast to ``precision``'s dtype, or
    nothing for fp32."""
    if precision == "fp32":
        return contextlib.nullcontext()
    return torch.autocast(device_type=torch.device(device).type, dtype=DTYPES[precision])


def grad_scaler(precision: str, device: str | torch.device) -> torch.amp.GradScaler | None:
    """A ``GradScaler`` for fp16, None otherwise (bf16 and fp32 need no loss scaling)."""
    if precision != "fp16":
        return None
    return torch.amp.GradScaler(torch.device(device).type)


def backward_and_step(loss: torch.Tensor, optimizer: torch.optim.Optimizer, parameters,
                      scaler: torch.amp.GradScaler | None,
                      max_norm: float | None = 5.0) -> None:
    """``loss.backward()``, the gradient of ``parameters`` clipped to ``max_norm`` (None: not
    clipped), one optimiser step; with a scaler, the scaled loss, the gradients unscaled
    before the clip, the step skipped when they overflowed."""
    parameters = list(parameters)
    if scaler is None:
        loss.backward()
        if max_norm is not None:
            torch.nn.utils.clip_grad_norm_(parameters, max_norm)
        optimizer.step()
        return
    scaler.scale(loss).backward()
    scaler.unscale_(optimizer)
    if max_norm is not None:
        torch.nn.utils.clip_grad_norm_(parameters, max_norm)
    scaler.step(optimizer)
    scaler.update()
