import pytest
import torch

from mva_tutorial.models.unet2d import UNet2D


def _inputs(n=3, h=32, w=32, seed=0):
    g = torch.Generator().manual_seed(seed)
    rgb = torch.rand(n, 3, h, w, generator=g)
    mask = torch.rand(n, 1, h, w, generator=g) > 0.5
    return rgb, mask


def test_shapes_and_ranges():
    torch.manual_seed(0)
    net = UNet2D(feat_channels=6, n_types=5, widths=(8, 16, 32))
    rgb, mask = _inputs()
    out = net(rgb, mask)
    assert out["feats"].shape == (3, 6, 32, 32)
    assert out["coords"].shape == (3, 5, 3, 32, 32)
    assert out["probs"].shape == (3, 5, 32, 32)
    assert out["coords"].abs().max() < 0.5  # bounded to the unit cube (centred)
    assert torch.allclose(out["probs"].sum(1), torch.ones(3, 32, 32), atol=1e-6)
    assert (out["probs"] > 0).all()


def test_single_type_has_probability_one():
    net = UNet2D(feat_channels=4, n_types=1, widths=(8, 16))
    out = net(*_inputs(n=2, h=16, w=24))
    assert out["coords"].shape == (2, 1, 3, 16, 24)
    assert torch.allclose(out["probs"], torch.ones(2, 1, 16, 24))


def test_bool_and_float_masks_agree_and_mask_matters():
    torch.manual_seed(1)
    net = UNet2D(feat_channels=4, n_types=2, widths=(8, 16))
    rgb, mask = _inputs()
    a = net(rgb, mask)["feats"]
    b = net(rgb, mask.float())["feats"]
    c = net(rgb, ~mask)["feats"]
    assert torch.equal(a, b)
    assert not torch.allclose(a, c)


def test_images_are_independent_of_the_batch():
    """GroupNorm, not BatchNorm: one image's output does not depend on the others."""
    torch.manual_seed(2)
    net = UNet2D(feat_channels=4, n_types=5, widths=(8, 16)).train()
    rgb, mask = _inputs(n=4)
    full = net(rgb, mask)["coords"]
    one = net(rgb[2:3], mask[2:3])["coords"]
    assert torch.allclose(full[2:3], one, atol=1e-6)


def test_every_parameter_gets_a_gradient():
    torch.manual_seed(3)
    net = UNet2D(feat_channels=4, n_types=3, widths=(8, 16, 16))
    out = net(*_inputs(h=16, w=16))
    (out["feats"].square().mean() + out["coords"].sum() + (out["probs"] * torch.rand_like(
        out["probs"])).sum()).backward()
    for name, p in net.named_parameters():
        assert p.grad is not None and torch.isfinite(p.grad).all(), name
        assert p.grad.abs().sum() > 0, name


def test_bad_inputs_raise():
    net = UNet2D(feat_channels=4, n_types=2, widths=(8, 16, 32))
    rgb, mask = _inputs(h=32, w=32)
    with pytest.raises(ValueError, match="mask"):
        net(rgb, mask[:, :, :16])
    with pytest.raises(ValueError, match="rgb"):
        net(rgb[:, :2], mask)
    with pytest.raises(ValueError, match="divisible"):
        net(rgb[..., :30, :30], mask[..., :30, :30])
    with pytest.raises(TypeError):
        net((rgb * 255).to(torch.uint8), mask)
    with pytest.raises(ValueError, match="non-finite"):
        net(rgb * float("nan"), mask)
    with pytest.raises(ValueError):
        UNet2D(widths=())


def test_widths_and_group_counts_are_checked_once():
    from mva_tutorial.models.unet2d import check_widths, group_norm_groups

    assert check_widths([8, 16], "unet2d_widths") == (8, 16)
    with pytest.raises(TypeError, match=r"widths\[0\] must be an int, got bool"):
        UNet2D(widths=(True, 8))
    with pytest.raises(ValueError, match=r"widths\[1\] must be >= 1"):
        UNet2D(widths=(8, 0))
    with pytest.raises(ValueError, match="non-empty"):
        UNet2D(widths=())
    with pytest.raises(TypeError, match="n_types must be an int"):
        UNet2D(n_types=1.5)
    assert [group_norm_groups(c) for c in (1, 8, 12, 16, 64)] == [1, 2, 2, 4, 8]
