"""The DeepVoxels-style renderer R(V, camera): novel views from the aggregate feature grid.

DESIGN.md sections 2 and 7. For a query camera:

1. rays through the pixel centres of an ``Hc x Wc`` grid (32 x 32; the intrinsics K, given at
   the output image resolution, are rescaled by ``ray_grid / image_size``);
2. ``D`` points per ray at evenly spaced camera depths from ``near`` to ``far`` (both
   included); their canonical coordinates sample V trilinearly, zero outside the grid
   -> frustum features ``(B, C, D, Hc, Wc)``;
3. the normalised depth (``-1`` at near, ``+1`` at far) is concatenated as a channel and a
   small 3D CNN over ``(D, Hc, Wc)`` scores every sample (the occlusion network);
4. a softmax over D turns the scores into weights; the weighted sum of the features over D
   gives ``(B, C, Hc, Wc)``, and the weighted sum of the depths the expected depth;
5. a 2D CNN decodes, upsampling to the output image ``(B, 3, H, W)``, RGB in ``[0, 1]``.

Cost: at the default size (20 views of 32 x 32 rays x 32 depths x 16 channels, 10 M values)
the frustum dominates; the occlusion network is therefore one pointwise layer and one
``3x3x3`` convolution, and every frustum tensor stays in ``channels_last_3d`` layout.

Convention
----------
Cameras as in DESIGN.md section 1: K in pixels with pixel centres at integer + 0.5 (row 0 at
the top), cam2world 4x4 in the OpenGL convention (the camera looks down its -z, y up). The
world frame is the canonical frame. "Depth" is the distance along the camera's -z axis, so a
point at depth d on the ray of pixel (u, v) is ``origin + d * dir``
(:func:`mva_tutorial.ops.camera.camera_rays`).
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from ..ops.camera import camera_rays, scale_intrinsics
from ..ops.frustum import CornerCache, gather_frustum
from ..ops.grid import to_grid_sample_coords
from ..ops.input_checks import check_finite, check_floating, check_positive_int, check_shape
from .unet2d import group_norm_groups

__all__ = ["composite", "DepthScoreNet", "ImageDecoder", "OCCLUSION", "ray_context_dilations",
           "ray_depths", "ray_points", "sample_frustum"]


def ray_depths(near: float, far: float, n: int, dtype=torch.float32, device=None) -> torch.Tensor:
    """The ``n`` evenly spaced sample depths ``(n,)`` from ``near`` to ``far``, both included."""
    return torch.linspace(near, far, n, dtype=dtype, device=device)


def sample_frustum(volume: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """Trilinear samples of ``volume (B, C, R, R, R)`` at ``points (B, V, D, Hc, Wc, 3)``, zero
    outside the grid -> ``(B*V, C, D, Hc, Wc)`` in ``channels_last_3d`` memory format.

    The same values as :func:`mva_tutorial.ops.grid.sample_volume` (the reference in the tests), in
    the layout the occlusion network wants: sampling all V views of an object in one call and
    swapping whole ``(D, Hc, Wc)`` blocks is faster than a per-point ``(B, N, C)`` layout.
    """
    b, n_views, d, h, w, _ = points.shape
    c = volume.shape[1]
    grid = to_grid_sample_coords(points.to(volume.dtype)).reshape(b, n_views * d, h, w, 3)
    out = F.grid_sample(volume, grid, mode="bilinear", padding_mode="zeros",
                        align_corners=False)  # (B, C, V*D, Hc, Wc)
    # one copy to (B, V, D, Hc, Wc, C), which *is* (B*V, C, D, Hc, Wc) in channels_last_3d
    out = out.view(b, c, n_views, d, h, w).permute(0, 2, 3, 4, 5, 1).contiguous()
    return out.view(b * n_views, d, h, w, c).permute(0, 4, 1, 2, 3)


def ray_points(K: torch.Tensor, cam2world: torch.Tensor, grid: int, depths: torch.Tensor,
               image_size: int) -> torch.Tensor:
    """Sample points ``(B, D, Hc, Wc, 3)`` (world = canonical frame) of a ``grid x grid`` ray
    grid, for ``K (B, 3, 3)`` given at ``image_size`` and ``cam2world (B, 4, 4)``."""
    K_rays = scale_intrinsics(K, grid / image_size)  # fx, fy, cx, cy * Hc / H
    origins, dirs = camera_rays(K_rays, cam2world, grid, grid)  # (B, Hc, Wc, 3) each
    d = depths.to(dirs.dtype)[None, :, None, None, None]  # (1, D, 1, 1, 1)
    return origins[:, None] + d * dirs[:, None]  # (B, D, Hc, Wc, 3)


def _composite(feats: torch.Tensor, scores: torch.Tensor, depths: torch.Tensor):
    """Unchecked core of :func:`composite`: ``feats (N, C, D, H, W)``, ``scores (N, D, H, W)``."""
    weights = torch.softmax(scores, dim=1)  # (N, D, H, W)
    feature = (feats * weights[:, None]).sum(2)  # (N, C, H, W)
    exp_depth = (weights * depths.to(weights.dtype)[None, :, None, None]).sum(1, keepdim=True)
    return feature, weights, exp_depth  # exp_depth (N, 1, H, W)


def composite(features: torch.Tensor, scores: torch.Tensor,
              depths: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Softmax-over-depth compositing of the samples along each ray (step 4 of the module).

    Args:
        features: ``(B, C, D, H, W)`` the features of the D samples of every ray.
        scores: ``(B, 1, D, H, W)`` one occlusion score per sample (any real number).
        depths: ``(D,)`` the samples' depths along the camera's -z.

    Returns:
        ``feature (B, C, H, W)`` = ``sum_d weights_d features_d``, ``weights (B, D, H, W)`` the
        softmax of the scores over D (non-negative, summing to 1 along each ray) and
        ``expected_depth (B, 1, H, W)`` = ``sum_d weights_d depths_d``.

    Convention: D is axis 2 of ``features`` and ``scores`` and axis 1 of ``weights``. The
    softmax is the numerically stable one (``torch.softmax``), so large scores are fine.
    :class:`VolumeRenderer` composites with exactly this function.
    """
    sizes = check_shape(features, "features", ("B", "C", "D", "H", "W"))
    check_shape(scores, "scores", ("B", 1, "D", "H", "W"), sizes)
    check_shape(depths, "depths", ("D",), sizes)
    for x, name in ((features, "features"), (scores, "scores"), (depths, "depths")):
        check_floating(x, name)
    return _composite(features, scores[:, 0], depths)


OCCLUSION = ("local", "ray")
"""The occlusion networks :class:`DepthScoreNet` builds: ``"local"`` (each score sees +-1
sample in depth) and ``"ray"`` (each score sees every sample of its ray)."""


def ray_context_dilations(depth_samples: int) -> tuple[int, ...]:
    """Dilations 1, 2, 4, ... of the ``(3, 1, 1)`` depth convolutions whose stacked reach
    (the sum of the dilations) covers ``depth_samples - 1``: the first sample of a ray then
    depends on the last. 32 samples: ``(1, 2, 4, 8, 16)``."""
    out, reach = [], 0
    while reach < depth_samples - 1:
        out.append(2 ** len(out))
        reach += out[-1]
    return tuple(out)


class DepthScoreNet(nn.Module):
    """The occlusion network: frustum features ``(N, C, D, Hc, Wc)`` -> scores ``(N, D, Hc, Wc)``.

    A pointwise (``1x1x1``) layer on ``[features; normalised depth]`` (C + 1 channels), then
    with ``occlusion="ray"`` residual ``(3, 1, 1)`` convolutions along depth with dilations
    1, 2, 4, ... (:func:`ray_context_dilations`), so that every score sees its whole ray and can
    learn that the first surface along it wins, as DeepVoxels' occlusion network sees its whole
    frustum; then ReLU and a ``3x3x3`` convolution over (D, Hc, Wc) to one score per sample,
    which also mixes neighbouring rays. With ``occlusion="local"`` there are no depth
    convolutions and a score sees only +-1 sample in depth.

    The depth channel is the same for every ray and every view, so its part of the first layer
    is computed once on a ``(1, 1, D, Hc, Wc)`` tensor and broadcast: the result is exactly the
    layer applied to the concatenation (:meth:`first_layer_reference`), without building a
    ``C + 1`` channel copy of the frustum.
    """

    def __init__(self, channels: int, width: int = 8, kernel_size: int = 1,
                 occlusion: str = "ray", depth_samples: int = 32):
        super().__init__()
        if occlusion not in OCCLUSION:
            raise ValueError(f"occlusion must be one of {OCCLUSION}, got {occlusion!r}")
        self.first = nn.Conv3d(channels + 1, width, kernel_size, padding=kernel_size // 2)
        dilations = ray_context_dilations(depth_samples) if occlusion == "ray" else ()
        self.context = nn.ModuleList(
            nn.Conv3d(width, width, (3, 1, 1), padding=(d, 0, 0), dilation=(d, 1, 1))
            for d in dilations)
        self.rest = nn.Sequential(nn.ReLU(inplace=True), nn.Conv3d(width, 1, 3, padding=1))

    def first_layer(self, feats: torch.Tensor, depth: torch.Tensor) -> torch.Tensor:
        """``feats (N, C, D, Hc, Wc)``, ``depth (1, 1, D, Hc, Wc)`` -> ``(N, width, D, Hc, Wc)``."""
        w, pad = self.first.weight, self.first.padding
        out = F.conv3d(feats, w[:, :-1], None, padding=pad)
        return out + F.conv3d(depth, w[:, -1:], self.first.bias, padding=pad)

    def first_layer_reference(self, feats: torch.Tensor, depth: torch.Tensor) -> torch.Tensor:
        """Naive reference of :meth:`first_layer`: the layer applied to the concatenation."""
        return self.first(torch.cat([feats, depth.expand(feats.shape[0], -1, -1, -1, -1)], 1))

    def forward(self, feats: torch.Tensor, depth: torch.Tensor) -> torch.Tensor:
        h = self.first_layer(feats, depth)  # (N, width, D, Hc, Wc)
        for conv in self.context:  # "ray": the reach along depth doubles with each layer
            h = h + conv(F.relu(h))
        return self.rest(h)[:, 0]  # (N, D, Hc, Wc)


class ImageDecoder(nn.Sequential):
    """``(N, C, Hc, Wc) -> (N, 3, H, W)`` RGB in ``[0, 1]``: conv, bilinear upsample, conv, conv."""

    def __init__(self, channels: int, image_size: int, width: int = 32):
        half = max(width // 2, 1)
        super().__init__(
            nn.Conv2d(channels, width, 3, padding=1),
            nn.GroupNorm(group_norm_groups(width), width),
            nn.ReLU(inplace=True),
            nn.Upsample(size=(image_size, image_size), mode="bilinear", align_corners=False),
            nn.Conv2d(width, half, 3, padding=1),
            nn.GroupNorm(group_norm_groups(half), half),
            nn.ReLU(inplace=True),
            nn.Conv2d(half, 3, 3, padding=1),
            nn.Sigmoid(),
        )


class VolumeRenderer(nn.Module):
    """R(V, camera): ``volume (B, C, R, R, R)`` and query cameras -> images and depths.

    Args:
        channels: C, the channels of the volume it reads.
        image_size: H = W of the output image (and the resolution K is given at).
        ray_grid: Hc = Wc, rays per side.
        depth_samples: D, samples per ray.
        near, far: sample depths along the camera's -z (DESIGN.md section 7: 2 -/+ 0.75).
        score_width, decoder_width: widths of the occlusion network and of the decoder.
        occlusion: ``"local"`` or ``"ray"``, the occlusion network's reach along a ray
            (:class:`DepthScoreNet`).

    Convention: see the module docstring (OpenGL cameras, pixel centres at integer + 0.5,
    world frame = canonical frame).
    """

    def __init__(self, channels: int = 16, image_size: int = 64, ray_grid: int = 32,
                 depth_samples: int = 32, near: float = 1.25, far: float = 2.75,
                 score_width: int = 8, decoder_width: int = 32, occlusion: str = "ray"):
        super().__init__()
        if not 0 < near < far:
            raise ValueError(f"need 0 < near < far, got near={near}, far={far}")
        for name, value in (("channels", channels), ("image_size", image_size),
                            ("ray_grid", ray_grid), ("depth_samples", depth_samples),
                            ("score_width", score_width), ("decoder_width", decoder_width)):
            check_positive_int(value, name)
        self.channels, self.image_size, self.ray_grid = channels, image_size, ray_grid
        self.depth_samples, self.near, self.far = depth_samples, float(near), float(far)
        self.score_net = DepthScoreNet(channels, score_width, occlusion=occlusion,
                                       depth_samples=depth_samples)
        self.decoder = ImageDecoder(channels, image_size, decoder_width)

    def _checked_inputs(self, volume: torch.Tensor, K, cam2world) -> tuple:
        """The entry checks of :meth:`forward`: ``(volume, K (B, V, 3, 3), cam2world
        (B, V, 4, 4), cameras, sizes)``, the volume in the weights' dtype, the cameras on its
        device, ``cameras`` the pair as given (the key of the corner cache) and the named
        sizes; ``ValueError`` or ``TypeError`` saying what is wrong."""
        sizes = check_shape(volume, "volume", ("B", self.channels, "R", "R", "R"))
        check_floating(volume, "volume")
        check_finite(volume, "volume")
        weight = next(self.parameters())
        if torch.is_autocast_enabled(volume.device.type) and volume.is_floating_point():
            volume = volume.to(weight.dtype)  # sample points and cameras stay float32
        if volume.dtype != weight.dtype or volume.device != weight.device:
            raise TypeError(f"volume is {volume.dtype} on {volume.device} but the renderer's "
                            f"weights are {weight.dtype} on {weight.device}; convert the volume")
        # cameras as numpy arrays (camera.intrinsics() returns one) or on another device are
        # converted to the volume's device; their dtype follows the volume's below
        K = torch.as_tensor(K, device=volume.device)
        cam2world = torch.as_tensor(cam2world, device=volume.device)
        cameras = (K, cam2world)  # as given: the key of the corner cache
        if cam2world.dim() == 3:  # one view per object
            cam2world = cam2world[:, None]
        check_shape(cam2world, "cam2world", ("B", "V", 4, 4), sizes)
        if K.dim() == 3:
            check_shape(K, "K", ("B", 3, 3), sizes)
            K = K[:, None].expand(-1, sizes["V"], -1, -1)
        check_shape(K, "K", ("B", "V", 3, 3), sizes)
        if sizes["V"] == 0:
            raise ValueError("cam2world has zero cameras (V = 0); pass at least one camera")
        check_finite(K, "K")
        check_finite(cam2world, "cam2world")
        return volume, K, cam2world, cameras, sizes

    def forward(self, volume: torch.Tensor, K: torch.Tensor, cam2world: torch.Tensor,
                corner_cache: CornerCache | None = None) -> dict[str, torch.Tensor]:
        """Render ``volume (B, C, R, R, R)`` from V cameras per object.

        Args:
            volume: ``(B, C, R, R, R)`` the aggregate V.
            K: ``(B, V, 3, 3)`` or ``(B, 3, 3)`` (shared by the V views) intrinsics at
                ``image_size``.
            cam2world: ``(B, V, 4, 4)``, or ``(B, 4, 4)`` for one view per object.
            corner_cache: a :class:`~mva_tutorial.ops.frustum.CornerCache` for a caller that
                renders the same camera tensors again (the evaluation): their frustum corners
                are computed once and sampled by ``gather_frustum``, equal to ``grid_sample``
                up to rounding; None: ``grid_sample`` (:func:`sample_frustum`).

        Returns:
            A dict; with ``cam2world (B, V, 4, 4)`` the entries carry the V axis, with
            ``(B, 4, 4)`` they do not:
            ``rgb`` ``(B, V, 3, H, W)`` in ``[0, 1]``; ``depth`` ``(B, V, 1, Hc, Wc)`` the
            expected depth (along -z); ``weights`` ``(B, V, D, Hc, Wc)`` the softmax over D.
        """
        volume, K, cam2world, cameras, sizes = self._checked_inputs(volume, K, cam2world)
        single = cameras[1].dim() == 3
        b, n_views = sizes["B"], sizes["V"]
        n, g, d_n = b * n_views, self.ray_grid, self.depth_samples
        dtype = volume.dtype
        depths = ray_depths(self.near, self.far, d_n, dtype, volume.device)  # (D,)

        def points() -> torch.Tensor:  # (B, V, D, Hc, Wc, 3); camera geometry never in half
            with torch.autocast(volume.device.type, enabled=False):
                pts = ray_points(K.reshape(n, 3, 3).to(dtype), cam2world.reshape(n, 4, 4)
                                 .to(dtype), g, depths, self.image_size)  # (B*V, D, Hc, Wc, 3)
            return pts.view(b, n_views, d_n, g, g, 3)

        # the views are folded into the batch axis for the CNNs: feats (B*V, C, D, Hc, Wc);
        # with a corner cache (the evaluation's) cameras seen before reuse their corners
        if corner_cache is None:
            feats = sample_frustum(volume, points())
        else:
            corners = corner_cache.corners(cameras[0], cameras[1], volume.shape[-1], dtype,
                                           points, (g, d_n, self.near, self.far,
                                                    self.image_size))
            feats = gather_frustum(volume, corners).view(n, d_n, g, g, -1).permute(0, 4, 1, 2, 3)
        depth_channel = (2 * (depths - self.near) / (self.far - self.near) - 1)
        depth_channel = depth_channel[None, None, :, None, None].expand(1, 1, d_n, g, g)
        scores = self.score_net(feats, depth_channel.contiguous())  # (B*V, D, Hc, Wc)
        # softmax over D, weighted sums over D: (B*V, C, Hc, Wc), (B*V, D, Hc, Wc), (B*V, 1, ...)
        ray_feats, weights, exp_depth = _composite(feats, scores, depths)
        rgb = self.decoder(ray_feats)  # (B*V, 3, H, W)
        out = {"rgb": rgb, "depth": exp_depth, "weights": weights}
        shape = (b,) if single else (b, n_views)
        return {k: v.reshape(*shape, *v.shape[1:]) for k, v in out.items()}
