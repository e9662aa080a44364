"""Tests for the pixel packing of mva_tutorial/ops/pixels.py (used by the splat and the losses)."""

from __future__ import annotations

import torch

from mva_tutorial.ops.pixels import foreground_index, gather_pixels


def test_foreground_index_keeps_every_foreground_pixel():
    mask = torch.tensor([[0, 1, 0, 1, 0, 0], [1, 0, 0, 0, 0, 0], [0, 0, 0, 0, 0, 0]]).bool()
    idx = foreground_index(mask)
    assert idx.shape == (3, 2)
    assert idx[0].tolist() == [1, 3] and idx[1, 0] == 0 and not mask[2, idx[2]].any()
    x = torch.arange(18.0).reshape(3, 1, 6)
    assert gather_pixels(x, idx)[0, 0].tolist() == [1.0, 3.0]
    assert foreground_index(torch.ones(2, 4, dtype=torch.bool)) is None  # nothing to drop
    assert foreground_index(torch.rand(2, 4, requires_grad=True)) is None  # zeros carry grads


def test_gather_pixels_keeps_the_leading_dims():
    x = torch.arange(2 * 3 * 2 * 5.0).reshape(2, 3, 2, 5)  # (B, G, 3', H*W)
    idx = torch.tensor([[4, 0], [2, 2]])
    out = gather_pixels(x, idx)
    assert out.shape == (2, 3, 2, 2)
    assert torch.equal(out[1, 2, 1], x[1, 2, 1, [2, 2]])
    assert torch.equal(out[0, :, :, 0], x[0, ..., 4])
    assert gather_pixels(x, None) is x
