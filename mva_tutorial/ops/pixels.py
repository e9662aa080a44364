"""Pixel packing: keep the foreground pixels of flattened images, drop most of the background.

An object covers about a tenth of a view, so the per-pixel work of the splat
(:func:`mva_tutorial.ops.splat.lift`) and of the losses L_c and L_s
(:mod:`mva_tutorial.ops.symmetry`) runs on the foreground pixels only. :func:`foreground_index`
finds them, :func:`gather_pixels` gathers any per-pixel tensor at them. The results of those
functions do not change: the padded entries have mask 0 and add nothing.

Convention: pixels are flattened row-major, ``(B, ..., H*W)``, as ``x.reshape(b, ..., h * w)``
gives them.
"""

from __future__ import annotations

import torch

__all__ = ["foreground_index", "gather_pixels"]


def foreground_index(mask: torch.Tensor) -> torch.Tensor | None:
    """Indices ``(N, n)`` of the non-zero entries of ``mask (N, P)``, padded per row.

    Row i lists its foreground positions first (in increasing order), then background ones,
    and every row keeps ``n`` = the largest foreground count, so gathering with it keeps all
    of the foreground and drops most of the background. ``None`` when nothing would be dropped
    or when ``mask`` requires grad (its zeros then still carry gradients).

    >>> mask = torch.tensor([[0, 1, 0, 1, 0], [1, 0, 0, 0, 0]]).bool()
    >>> foreground_index(mask).tolist()  # row 1 is padded with background pixel 1
    [[1, 3], [0, 1]]
    >>> foreground_index(torch.ones(2, 3)) is None  # all foreground: nothing to drop
    True
    """
    if mask.requires_grad:
        return None
    fg = mask != 0
    n = int(fg.sum(1).max()) if fg.numel() else 0
    if n >= mask.shape[1]:
        return None
    return torch.argsort((~fg).to(torch.uint8), dim=1, stable=True)[:, :max(n, 1)]


def gather_pixels(x: torch.Tensor, idx: torch.Tensor | None) -> torch.Tensor:
    """``x (B, ..., H*W)`` -> ``(B, ..., n)`` at ``idx (B, n)`` (``x`` itself when idx is None).

    >>> x = torch.arange(10.0).reshape(2, 1, 5)  # (B, C, H*W)
    >>> gather_pixels(x, torch.tensor([[1, 3], [0, 1]])).tolist()
    [[[1.0, 3.0]], [[5.0, 6.0]]]
    """
    if idx is None:
        return x
    shape = x.shape[:-1]
    flat = x.reshape(shape[0], -1, x.shape[-1])
    out = flat.gather(2, idx[:, None, :].expand(-1, flat.shape[1], -1))
    return out.reshape(*shape, idx.shape[1])
