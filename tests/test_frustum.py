"""The frustum kernel (mva_tutorial.ops.frustum): the same numbers and gradients as grid_sample,
and the evaluation's corner cache."""

from __future__ import annotations

import torch

from mva_tutorial.models.renderer import VolumeRenderer, ray_depths, ray_points, sample_frustum
from mva_tutorial.ops import frustum
from mva_tutorial.ops.camera import intrinsics, sample_cameras


def _points(b=2, v=3, grid=8, depths=8, dtype=torch.float64):
    K = torch.tensor(intrinsics(32), dtype=dtype).expand(b * v, 3, 3)
    cams = torch.tensor(sample_cameras(b * v, 0), dtype=dtype)
    pts = ray_points(K, cams, grid, ray_depths(1.25, 2.75, depths, dtype), 32)
    return pts.view(b, v, depths, grid, grid, 3)


def test_gather_equals_grid_sample_float64():
    """Values and volume gradients of the precomputed-corner sampling equal grid_sample's."""
    torch.manual_seed(0)
    pts = _points()
    # points outside the grid and on its faces, too
    pts = torch.cat([pts, torch.full_like(pts[:, :1], 0.5), pts[:, :1] * 3], dim=1)
    vol = torch.randn(2, 5, 6, 6, 6, dtype=torch.float64, requires_grad=True)
    a = sample_frustum(vol, pts)
    b = frustum.sample_frustum_fast(vol, pts)
    assert b.shape == a.shape and b.is_contiguous(memory_format=torch.channels_last_3d)
    torch.testing.assert_close(b, a, atol=1e-12, rtol=0)
    g = torch.randn_like(a)
    ga, = torch.autograd.grad(a, vol, g)
    gb, = torch.autograd.grad(b, vol, g)
    torch.testing.assert_close(gb, ga, atol=1e-12, rtol=0)


def test_gather_gradcheck():
    pts = _points(1, 1, 3, 3)
    vol = torch.randn(1, 2, 4, 4, 4, dtype=torch.float64, requires_grad=True)
    corners = frustum.frustum_corners(pts, 4)
    assert torch.autograd.gradcheck(lambda v: frustum.gather_frustum(v, corners), (vol,))


def test_renderer_corner_cache_same_output_and_reuse():
    torch.manual_seed(0)
    r = VolumeRenderer(4, 32, 8, 8).double()
    vol = torch.randn(2, 4, 8, 8, 8, dtype=torch.float64)
    K = torch.tensor(intrinsics(32), dtype=torch.float64).expand(2, 3, 3)
    cams = torch.tensor(sample_cameras(6, 1), dtype=torch.float64).reshape(2, 3, 4, 4)
    plain = r(vol, K, cams)
    cache = frustum.CornerCache()
    first = r(vol, K, cams, corner_cache=cache)
    assert len(cache) == 1
    second = r(vol * 2, K, cams, corner_cache=cache)  # the same cameras: the cached corners
    assert len(cache) == 1
    r(vol, K, cams.clone(), corner_cache=cache)  # other camera tensors: new corners
    assert len(cache) == 2
    other = VolumeRenderer(4, 32, 8, 6).double()  # other depth samples: its own corners
    torch.testing.assert_close(other(vol, K, cams, corner_cache=cache)["rgb"],
                               other(vol, K, cams)["rgb"], atol=1e-12, rtol=0)
    assert len(cache) == 3
    r(vol, K, cams)  # no cache given: grid_sample, the cache untouched
    assert len(cache) == 3
    for key in plain:
        torch.testing.assert_close(first[key], plain[key], atol=1e-12, rtol=0)
    torch.testing.assert_close(second["rgb"], r(vol * 2, K, cams)["rgb"], atol=1e-12, rtol=0)
