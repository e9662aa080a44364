import pytest
import torch

from mva_tutorial.models.heads import OccupancyHead, occupancy_loss


def test_head_shape_and_gradients():
    torch.manual_seed(0)
    head = OccupancyHead(in_channels=6, hidden=4)
    v = torch.randn(2, 6, 8, 8, 8, requires_grad=True)
    logits = head(v)
    assert logits.shape == (2, 1, 8, 8, 8)
    occupancy_loss(logits, torch.rand(2, 8, 8, 8) > 0.5).backward()
    for name, p in head.named_parameters():
        assert p.grad is not None and torch.isfinite(p.grad).all(), name


def test_loss_matches_naive_bce():
    g = torch.Generator().manual_seed(1)
    logits = torch.randn(2, 1, 4, 4, 4, generator=g, dtype=torch.float64)
    target = torch.rand(2, 4, 4, 4, generator=g) > 0.6
    p = torch.sigmoid(logits[:, 0])
    t = target.double()
    naive = -(t * torch.log(p) + (1 - t) * torch.log(1 - p)).mean()
    assert torch.allclose(occupancy_loss(logits, target), naive, atol=1e-12)
    assert torch.allclose(occupancy_loss(logits, target[:, None].double()), naive, atol=1e-12)
    naive_w = -(3 * t * torch.log(p) + (1 - t) * torch.log(1 - p)).mean()
    assert torch.allclose(occupancy_loss(logits, target, pos_weight=3.0), naive_w, atol=1e-12)


def test_loss_is_finite_for_extreme_logits():
    logits = torch.tensor([-200.0, 200.0]).view(1, 1, 1, 1, 2).expand(1, 1, 2, 2, 2).contiguous()
    target = torch.zeros(1, 2, 2, 2, dtype=torch.bool)
    loss = occupancy_loss(logits, target)
    # half the cells have logit 200 against target 0 (BCE 200 each), half -200 (BCE 0): mean 100
    assert torch.isfinite(loss) and float(loss) == pytest.approx(100.0)


def test_bad_shapes_raise():
    with pytest.raises(ValueError, match="target"):
        occupancy_loss(torch.zeros(2, 1, 4, 4, 4), torch.zeros(2, 4, 4, 2))
    with pytest.raises(ValueError, match="logits"):
        occupancy_loss(torch.zeros(2, 2, 4, 4, 4), torch.zeros(2, 4, 4, 4))
