"""Tests for the 3D-R2N2 baseline (models/r2n2.py): the order-dependent fusion of the views,
the view mask and the convolutional GRU cell."""

from __future__ import annotations

import pytest
import torch
from _inputs import random_views

from mva_tutorial.models.r2n2 import ConvGRU3d, R2N2Config, R2N2Model, gru_reference


@pytest.fixture(scope="module")
def models():
    torch.manual_seed(0)
    return {"r2n2": R2N2Model(R2N2Config.tiny()).eval()}


def test_r2n2_depends_on_view_order(models):
    model = models["r2n2"]
    rgb, mask = random_views(k=4, seed=1)
    perm = torch.tensor([2, 0, 3, 1])
    out, out_p = model(rgb, mask), model(rgb[:, perm], mask[:, perm])
    assert torch.allclose(out["codes"][:, perm], out_p["codes"], atol=1e-6)  # per view: same
    for key in ("state", "volume", "occupancy_logits"):
        assert (out[key] - out_p[key]).abs().max() > 1e-4, key  # fused: order dependent


def test_r2n2_view_mask_skips_views(models):
    model = models["r2n2"]
    rgb, mask = random_views(k=3, seed=2)
    vm = torch.tensor([[True, True, False], [True, True, True]])
    out = model(rgb, mask, view_mask=vm)
    first_two = model(rgb[:1, :2], mask[:1, :2])
    assert torch.allclose(out["volume"][:1], first_two["volume"], atol=1e-6)
    assert torch.allclose(out["volume"][1:], model(rgb[1:], mask[1:])["volume"], atol=1e-6)


def test_conv_gru_matches_reference_and_gradcheck():
    torch.manual_seed(0)
    cell = ConvGRU3d(3, 5).double()
    x, h = torch.randn(2, 3, 4, 4, 4, dtype=torch.float64), torch.randn(2, 5, 4, 4, 4,
                                                                        dtype=torch.float64)
    assert torch.allclose(cell(x, h), gru_reference(cell, x, h), atol=1e-12)
    small = ConvGRU3d(2, 2).double()
    xs = torch.randn(1, 2, 2, 2, 2, dtype=torch.float64, requires_grad=True)
    hs = torch.randn(1, 2, 2, 2, 2, dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(small, (xs, hs))
