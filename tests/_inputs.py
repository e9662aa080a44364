"""Synthetic inputs and small models shared by the tests (test_aggregator.py, test_base.py,
test_evaluate.py, test_scoring.py, test_view_order.py)."""

from __future__ import annotations

import torch


def random_views(b: int = 2, k: int = 3, size: int = 32, seed: int = 0):
    """``rgb (b, k, 3, size, size)`` uniform in [0, 1] and a bool ``mask (b, k, 1, size, size)``
    that is a centred box (the middle half of the rows, the middle three fifths of the
    columns)."""
    g = torch.Generator().manual_seed(seed)
    rgb = torch.rand(b, k, 3, size, size, generator=g)
    mask = torch.zeros(b, k, 1, size, size, dtype=torch.bool)
    mask[..., size // 4: 3 * size // 4, size // 5: 4 * size // 5] = True
    return rgb, mask


def tiny_model(method: str, seed: int = 0):
    """An untrained ``method`` model of the tiny size, its weights drawn from ``seed``, in eval
    mode."""
    from mva_tutorial.models.methods import build_model

    torch.manual_seed(seed)
    return build_model(method, "tiny").eval()
