"""Tests for the Depth and Pose baseline (models/dnp.py): the pose vector, the depth loss and
the lifting from depth and pose."""

from __future__ import annotations

import math

import pytest
import torch
from _inputs import random_views

from mva_tutorial.models.dnp import (
    DepthPoseModel,
    DnPConfig,
    cam2world_from_pose,
    depth_loss,
    pose_loss,
    pose_vector,
)
from mva_tutorial.ops import camera as C
from mva_tutorial.ops.splat import aggregate, lift


def test_pose_vector_round_trip_and_gradcheck():
    T = torch.tensor(C.sample_cameras(50, seed=1))
    pose = pose_vector(T)
    assert pose.shape == (50, 6) and pose.abs().max() <= 1.0 + 1e-9  # every entry of order 1
    assert torch.allclose(cam2world_from_pose(pose), T, atol=1e-9)
    assert torch.allclose(cam2world_from_pose(torch.cat([3 * pose[:, :2], pose[:, 2:]], 1)), T,
                          atol=1e-9), "only the direction of (sin, cos) matters"
    assert float(pose_loss(pose, T)) < 1e-9
    assert float(pose_loss(pose + 0.1, T)) == pytest.approx(0.1)  # L1: the mean offset
    # differentiable: pose -> cam2world -> unprojected points, in float64
    K = torch.tensor(C.intrinsics(4)).expand(2, 3, 3)
    depth = 2 + torch.rand(2, 4, 4, dtype=torch.float64)

    def points(p, d):
        return C.unproject_depth_torch(d, K, cam2world_from_pose(p))

    p = pose[:2].clone().requires_grad_(True)
    assert torch.autograd.gradcheck(points, (p, depth.requires_grad_(True)))


def test_depth_loss_ignores_background():
    pred, target = torch.full((2, 1, 4, 4), 2.0), torch.full((2, 1, 4, 4), 2.0)
    mask = torch.zeros(2, 1, 4, 4, dtype=torch.bool)
    mask[:, :, :2] = True
    target[~mask] = 0.0  # the dataset's depth is 0 on the background
    assert float(depth_loss(pred, target, mask)) == 0.0
    target[mask] += 0.5
    assert math.isclose(float(depth_loss(pred, target, mask)), 0.5, rel_tol=1e-6)


@pytest.fixture(scope="module")
def tiny_batch():
    from mva_tutorial import data

    ds = data.MVADataset("train", 3, 2, config="tiny")  # builds it if missing, as elsewhere
    return torch.utils.data.default_collate([ds[i] for i in range(2)])


def test_dnp_true_depth_and_pose_give_nocs_lifting(tiny_batch):
    b = tiny_batch
    model = DepthPoseModel(DnPConfig.tiny()).eval()
    bsz, k, _, h, w = b["rgb"].shape
    feats = torch.rand(bsz, k, 4, h, w, generator=torch.Generator().manual_seed(0))
    got = model.lift_from(feats, b["depth"], b["cam2world"], b["mask"], K=b["K"])
    target = b["nocs"] - 0.5  # (B, K, 3, H, W), centred canonical coordinates
    fg = b["mask"][:, :, 0]  # (B, K, H, W)
    err = (got["coords"][:, :, 0] - target).abs().amax(2)[fg]
    assert fg.sum() > 100 and err.max() < 2e-3, float(err.max())
    v_k, w_k = lift(target[:, :, None], torch.ones_like(target[:, :, :1]), feats, b["mask"],
                    model.config.resolution, types=("identity",))
    v_bar, w_bar = aggregate(v_k, w_k)
    assert torch.allclose(got["W_bar"], w_bar, atol=2e-2 * float(w_bar.max()))
    assert (got["W_bar"] - w_bar).abs().sum() < 1e-2 * w_bar.sum()
    assert torch.allclose(got["V_bar"], v_bar, atol=2e-2)
    # a wrong camera does not: the test can fail
    wrong = model.lift_from(feats, b["depth"], b["cam2world"].roll(1, dims=1), b["mask"],
                            K=b["K"])
    assert (wrong["W_bar"] - w_bar).abs().sum() > 0.3 * w_bar.sum()


def test_dnp_known_intrinsics_are_the_datasets(tiny_batch):
    model = DepthPoseModel(DnPConfig.tiny())
    assert torch.allclose(model.K, tiny_batch["K"][0].float())
    rgb, mask = random_views(size=64)
    with pytest.raises(ValueError, match="64 x 64 but this model takes 32 x 32"):
        model(rgb, mask)


def test_dnp_points_are_detached_by_default():
    rgb, mask = random_views(k=2)
    for detach in (True, False):
        torch.manual_seed(0)
        model = DepthPoseModel(DnPConfig.tiny(detach_coords=detach))
        model(rgb, mask)["occupancy_logits"].sum().backward()
        for net in (model.pose_net, model.depth_net.depth_head):
            reached = any(p.grad is not None and p.grad.abs().sum() > 0 for p in net.parameters())
            assert reached is (not detach)
