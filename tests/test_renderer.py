
import pytest
import torch

from mva_tutorial.models.renderer import (
    DepthScoreNet,
    VolumeRenderer,
    composite,
    ray_context_dilations,
    ray_depths,
    ray_points,
    sample_frustum,
)
from mva_tutorial.ops.camera import intrinsics, sample_cameras
from mva_tutorial.ops.grid import sample_volume

NEAR, FAR = 1.25, 2.75


def cameras(b: int, v: int, size: int, seed: int = 0):
    """``K (b, v, 3, 3)``, ``cam2world (b, v, 4, 4)`` float64: the paper's random views."""
    c2w = torch.from_numpy(sample_cameras(b * v, seed)).reshape(b, v, 4, 4)
    return torch.from_numpy(intrinsics(size)).expand(b, v, 3, 3).clone(), c2w


def project(K, cam2world, pts):
    """Naive projection of world points (N, 3) -> pixel u, v and camera depth, one camera."""
    w2c = torch.linalg.inv(cam2world)
    pc = pts @ w2c[:3, :3].T + w2c[:3, 3]
    d = -pc[:, 2]
    u = K[0, 0] * pc[:, 0] / d + K[0, 2]
    v = -K[1, 1] * pc[:, 1] / d + K[1, 2]
    return u, v, d


def naive_ray_points(K, cam2world, grid, depths, image_size):
    """Reference for ``ray_points``, one camera: pixel by pixel, in camera coordinates."""
    s = grid / image_size
    fx, fy, cx, cy = K[0, 0] * s, K[1, 1] * s, K[0, 2] * s, K[1, 2] * s
    out = torch.empty(len(depths), grid, grid, 3, dtype=torch.float64)
    for i, d in enumerate(depths.tolist()):
        for r in range(grid):
            for c in range(grid):
                x, y = (c + 0.5 - cx) / fx * d, -(r + 0.5 - cy) / fy * d
                p = cam2world @ torch.tensor([x, y, -d, 1.0], dtype=torch.float64)
                out[i, r, c] = p[:3]
    return out


def test_ray_points_match_naive_reference_and_project_back():
    K, c2w = cameras(2, 1, 16, seed=4)
    depths = ray_depths(NEAR, FAR, 3, torch.float64)
    pts = ray_points(K[:, 0], c2w[:, 0], 8, depths, 16)  # (2, 3, 8, 8, 3)
    assert pts.shape == (2, 3, 8, 8, 3)
    for b in range(2):
        ref = naive_ray_points(K[b, 0], c2w[b, 0], 8, depths, 16)
        assert torch.allclose(pts[b], ref, atol=1e-10)
        u, v, d = project(K[b, 0], c2w[b, 0], pts[b].reshape(-1, 3))
        rows, cols = torch.meshgrid(torch.arange(8.0), torch.arange(8.0), indexing="ij")
        # ray (r, c) of the 8 x 8 grid goes through the centre of a 2 x 2 block of 16-pixels
        assert torch.allclose(u, (2 * cols + 1).reshape(-1).repeat(3).double(), atol=1e-9)
        assert torch.allclose(v, (2 * rows + 1).reshape(-1).repeat(3).double(), atol=1e-9)
        assert torch.allclose(d, depths.repeat_interleave(64), atol=1e-9)


def test_sample_frustum_matches_sample_volume():
    g = torch.Generator().manual_seed(0)
    vol = torch.randn(2, 3, 5, 5, 5, generator=g, dtype=torch.float64)
    pts = torch.rand(2, 4, 3, 2, 2, 3, generator=g, dtype=torch.float64) * 1.4 - 0.7
    got = sample_frustum(vol, pts)  # (8, 3, 3, 2, 2)
    assert got.shape == (8, 3, 3, 2, 2)
    want = sample_volume(vol, pts.reshape(2, -1, 3))  # (2, N, 3)
    want = want.reshape(2, 4, 3, 2, 2, 3).permute(0, 1, 5, 2, 3, 4).reshape(8, 3, 3, 2, 2)
    assert torch.allclose(got, want, atol=1e-12)


def test_depths_are_evenly_spaced_and_inclusive():
    d = ray_depths(NEAR, FAR, 32, torch.float64)
    assert d[0] == NEAR and d[-1] == FAR
    assert torch.allclose(d.diff(), torch.full((31,), 1.5 / 31, dtype=torch.float64))


def test_depth_channel_split_equals_concatenation():
    torch.manual_seed(0)
    net = DepthScoreNet(channels=5, width=4, kernel_size=3).double()
    feats = torch.randn(3, 5, 6, 4, 4, dtype=torch.float64)
    depth = torch.linspace(-1, 1, 6, dtype=torch.float64)[None, None, :, None, None]
    depth = depth.expand(1, 1, 6, 4, 4).contiguous()
    assert torch.allclose(net.first_layer(feats, depth), net.first_layer_reference(feats, depth),
                          atol=1e-12)
    net = DepthScoreNet(channels=5, width=4).double()  # the default pointwise first layer
    assert torch.allclose(net.first_layer(feats, depth), net.first_layer_reference(feats, depth),
                          atol=1e-12)


def _small_renderer(**kw):
    args = dict(channels=4, image_size=16, ray_grid=8, depth_samples=8, near=NEAR, far=FAR,
                score_width=4, decoder_width=8)
    args.update(kw)
    return VolumeRenderer(**args)


def test_shapes_weights_and_depth_range():
    torch.manual_seed(1)
    ren = _small_renderer()
    vol = torch.randn(2, 4, 8, 8, 8)
    K, c2w = cameras(2, 3, 16)
    out = ren(vol, K.float(), c2w.float())
    assert out["rgb"].shape == (2, 3, 3, 16, 16)
    assert out["depth"].shape == (2, 3, 1, 8, 8)
    assert out["weights"].shape == (2, 3, 8, 8, 8)
    assert ((out["rgb"] >= 0) & (out["rgb"] <= 1)).all()
    assert torch.allclose(out["weights"].sum(2), torch.ones(2, 3, 8, 8), atol=1e-5)
    assert ((out["depth"] >= NEAR - 1e-5) & (out["depth"] <= FAR + 1e-5)).all()
    single = ren(vol, K[:, 0].float(), c2w[:, 0].float())
    assert single["rgb"].shape == (2, 3, 16, 16)
    assert torch.allclose(single["rgb"], out["rgb"][:, 0], atol=1e-6)


def test_views_folded_into_the_batch_match_one_by_one():
    torch.manual_seed(2)
    ren = _small_renderer()
    vol = torch.randn(2, 4, 8, 8, 8)
    K, c2w = cameras(2, 3, 16, seed=3)
    shared = ren(vol, K[:, 0].float(), c2w.float())["rgb"]  # K (B, 3, 3) shared by the views
    for v in range(3):
        one = ren(vol, K[:, v].float(), c2w[:, v].float())["rgb"]
        assert torch.allclose(shared[:, v], one, atol=1e-6)
    # each object reads its own volume
    swapped = ren(vol.flip(0), K[:, 0].float(), c2w.flip(0).float())["rgb"]
    assert torch.allclose(swapped.flip(0), shared, atol=1e-6)


def test_gradients_reach_every_parameter_and_the_volume():
    torch.manual_seed(3)
    ren = _small_renderer()
    vol = torch.randn(1, 4, 8, 8, 8, requires_grad=True)
    K, c2w = cameras(1, 2, 16)
    out = ren(vol, K.float(), c2w.float())
    (out["rgb"].mean() + out["depth"].mean()).backward()
    assert vol.grad is not None and vol.grad.abs().sum() > 0
    for name, p in ren.named_parameters():
        assert p.grad is not None and torch.isfinite(p.grad).all(), name


def test_a_blob_is_found_at_its_depth():
    """A volume non-zero only near one point: the ray through it puts its weight there."""
    res, size, grid, n_d = 32, 64, 32, 32
    ren = _small_renderer(channels=2, image_size=size, ray_grid=grid, depth_samples=n_d).double()
    with torch.no_grad():  # a score net that scores "how much of channel 0 is here", sharply
        for p in ren.score_net.parameters():
            p.zero_()
        ren.score_net.first.weight[:, 0] = 1.0
        ren.score_net.rest[1].weight[0, :, 1, 1, 1] = 10.0
    centre = torch.tensor([0.12, -0.08, 0.05], dtype=torch.float64)
    c = -0.5 + (torch.arange(res, dtype=torch.float64) + 0.5) / res
    cells = torch.stack(torch.meshgrid(c, c, c, indexing="ij"), -1)  # (R, R, R, 3)
    vol = torch.zeros(1, 2, res, res, res, dtype=torch.float64)
    vol[0, 0] = ((cells - centre).norm(dim=-1) < 0.07).double()
    K, c2w = cameras(1, 3, size, seed=5)
    with torch.no_grad():
        out = ren(vol, K, c2w)
    depths = ray_depths(NEAR, FAR, n_d, torch.float64)
    for v in range(3):
        u, vv, d_true = project(K[0, v], c2w[0, v], centre[None])
        col, row = int(u / (size / grid)), int(vv / (size / grid))  # the ray grid pixel
        w = out["weights"][0, v, :, row, col]
        assert abs(float(out["depth"][0, v, 0, row, col]) - float(d_true)) < 0.06
        assert abs(float(depths[w.argmax()]) - float(d_true)) < 0.06
        near_blob = (depths - d_true).abs() < 0.1
        assert w[near_blob].sum() > 0.99
        # a ray that misses the blob spreads its weight evenly (nothing to see)
        far_ray = out["weights"][0, v, :, 0, 0]
        assert torch.allclose(far_ray, torch.full_like(far_ray, 1.0 / n_d), atol=1e-6)


def test_bad_inputs_raise():
    ren = _small_renderer()
    vol = torch.zeros(1, 4, 8, 8, 8)
    K, c2w = cameras(1, 2, 16)
    with pytest.raises(ValueError, match="volume"):
        ren(torch.zeros(1, 3, 8, 8, 8), K.float(), c2w.float())
    with pytest.raises(ValueError, match="cam2world"):
        ren(vol, K.float(), c2w[..., :3, :].float())
    with pytest.raises(ValueError, match="K"):
        ren(vol, K[:, :1].float(), c2w.float())
    with pytest.raises(ValueError, match="non-finite"):
        ren(vol, K.float(), c2w.float() * float("nan"))
    with pytest.raises(ValueError, match="near"):
        _small_renderer(near=3.0, far=2.0)


def test_gradcheck_sample_frustum_and_score_net():
    g = torch.Generator().manual_seed(6)
    vol = torch.randn(1, 2, 3, 3, 3, generator=g, dtype=torch.float64, requires_grad=True)
    pts = torch.rand(1, 2, 2, 2, 2, 3, generator=g, dtype=torch.float64) * 0.9 - 0.45
    assert torch.autograd.gradcheck(lambda v: sample_frustum(v, pts), (vol,))
    net = DepthScoreNet(channels=2, width=3).double()
    feats = torch.randn(2, 2, 4, 3, 3, generator=g, dtype=torch.float64, requires_grad=True)
    depth = torch.linspace(-1, 1, 4, dtype=torch.float64)[None, None, :, None, None]
    depth = depth.expand(1, 1, 4, 3, 3).contiguous()
    assert torch.autograd.gradcheck(lambda f: net(f, depth), (feats,))


def test_gradcheck_composite_and_the_whole_renderer():
    """float64 gradchecks of the softmax compositing (features and scores) and of the whole
    renderer (ray points, trilinear sampling, occlusion net, compositing, decoder) with respect
    to the volume, at a size gradcheck can afford."""
    g = torch.Generator().manual_seed(8)
    feats = torch.randn(1, 2, 3, 2, 2, generator=g, dtype=torch.float64, requires_grad=True)
    scores = torch.randn(1, 1, 3, 2, 2, generator=g, dtype=torch.float64, requires_grad=True)
    depths = torch.linspace(1.5, 2.5, 3, dtype=torch.float64)
    assert torch.autograd.gradcheck(lambda f, s: composite(f, s, depths), (feats, scores))
    torch.manual_seed(8)
    ren = _small_renderer(channels=1, image_size=4, ray_grid=2, depth_samples=3,
                          score_width=2, decoder_width=2).double()
    K, c2w = cameras(1, 1, 4, seed=8)
    vol = torch.randn(1, 1, 3, 3, 3, generator=g, dtype=torch.float64, requires_grad=True)
    out = ren(vol, K, c2w)
    assert out["rgb"].shape == (1, 1, 3, 4, 4)
    assert torch.autograd.gradcheck(lambda v: ren(v, K, c2w)["rgb"], (vol,))
    grad = torch.autograd.grad(out["rgb"].sum(), vol)[0]
    assert grad.abs().sum() > 0  # the image does depend on the volume


@pytest.mark.parametrize("d", [32, 16, 7, 2])
def test_the_ray_occlusion_network_sees_the_whole_ray(d):
    """With occlusion="ray", changing the frustum features at the last depth sample of a ray
    changes the score (before the softmax) of its first sample; the "local" network cannot
    (it sees +-1 sample). The dilations reach exactly far enough."""
    assert sum(ray_context_dilations(d)) >= d - 1
    assert sum(ray_context_dilations(d)[:-1]) < d - 1
    torch.manual_seed(0)
    feats = torch.randn(1, 4, d, 3, 3, dtype=torch.float64)
    depth = torch.linspace(-1, 1, d, dtype=torch.float64)[None, None, :, None, None]
    depth = depth.expand(1, 1, d, 3, 3).contiguous()
    changed = feats.clone()
    changed[0, :, -1, 1, 1] += 5.0  # the last sample of the centre ray
    for occlusion, reaches in (("ray", True), ("local", d <= 2)):
        torch.manual_seed(1)
        net = DepthScoreNet(4, 6, occlusion=occlusion, depth_samples=d).double()
        before, after = net(feats, depth), net(changed, depth)
        moved = float((after[0, 0, 1, 1] - before[0, 0, 1, 1]).abs().detach())
        assert (moved > 1e-9) == reaches, (occlusion, moved)


def test_ray_occlusion_in_the_renderer_and_its_gradcheck():
    ren = VolumeRenderer(2, 8, ray_grid=4, depth_samples=8, near=NEAR, far=FAR, score_width=3,
                         decoder_width=4, occlusion="ray").double()
    assert len(ren.score_net.context) == len(ray_context_dilations(8)) == 3
    K, c2w = cameras(1, 1, 8)
    vol = torch.randn(1, 2, 4, 4, 4, dtype=torch.float64, requires_grad=True)
    assert ren(vol, K, c2w)["rgb"].shape == (1, 1, 3, 8, 8)
    net = ren.score_net
    feats = torch.randn(1, 2, 8, 2, 2, dtype=torch.float64, requires_grad=True)
    depth = torch.zeros(1, 1, 8, 2, 2, dtype=torch.float64)
    assert torch.autograd.gradcheck(lambda f: net(f, depth), (feats,))
    with pytest.raises(ValueError, match="occlusion must be one of"):
        VolumeRenderer(2, 8, occlusion="global")
