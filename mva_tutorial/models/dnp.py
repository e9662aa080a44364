"""The Depth and Pose baseline (DnP, the paper's section 4), in one file.

Instead of canonical coordinates, a 2D UNet predicts each pixel's depth and a small
ResNet-18-like CNN predicts each view's camera (5 dof: azimuth, elevation, the offset of the
centre), both supervised. Through the known intrinsics K each foreground pixel becomes one
canonical point, and the rest is ours with the identity type only::

    images (B,K,3,H,W) + masks
      --DepthUNet--> feats (B,K,Cf,H,W), depth (B,K,1,H,W)
      --PoseNet--> pose (B,K,6) = (sin a, cos a, e [rad], offset / 0.1) --> cam2world (B,K,4,4)
      --unproject(depth, K, cam2world)--> coords (B,K,1,3,H,W)       (detached by default)
      --lift (identity) + trilinear splat + view averaging--> V_bar, W_bar
      --UNet3D h_psi--> volume (B,Cv,R,R,R) --occupancy head / renderer--> as ours

Losses (:class:`mva_tutorial.models.methods.DnPLoss`): :func:`depth_loss` (L1 on foreground pixels),
:func:`pose_loss` (L1 on the pose vector), then L_vol and L_vs exactly as ours. Trained from
scratch (no ImageNet weights can be downloaded here; the paper's DnP starts from ImageNet).

Convention: cameras as in DESIGN.md section 1 (OpenGL, look-at the origin from distance 2, the
centre shifted by the offset without turning); depth along the camera's -z; the world frame
is the canonical frame, so unprojected points are centred canonical coordinates.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from ..ops.camera import (
    DISTANCE,
    FOV_DEG,
    OFFSET_RANGE,
    cam2world_from_params,
    camera_params_from_cam2world,
    intrinsics,
    unproject_depth_torch,
)
from ..ops.input_checks import as_float_mask, check_shape
from ..ops.splat import aggregate, lift, splat_dtype
from .base import ConfigIO, VolumeModel, check_views
from .heads import OccupancyHead
from .unet2d import UNet2D, group_norm_groups
from .unet3d import UNet3D

__all__ = ["BasicBlock", "cam2world_from_pose", "depth_loss", "DepthPoseModel", "DepthUNet",
           "DnPConfig", "pose_loss", "pose_vector", "PoseNet"]


@dataclass
class DnPConfig(ConfigIO):
    """Hyper-parameters of :class:`DepthPoseModel`; the shared parts have the sizes of ours."""

    resolution: int = 32  # R
    feat_channels: int = 16  # Cf, per-pixel features splatted into the grid
    volume_channels: int = 16  # Cv
    image_size: int = 64  # H = W
    ray_grid: int = 32
    depth_samples: int = 32
    near: float = 2.0 - 0.75
    far: float = 2.0 + 0.75
    detach_coords: bool = True  # points detached before the splat (as ours)
    threshold: float = 0.5
    unet2d_widths: tuple[int, ...] = (16, 32, 64)  # the depth UNet, finest level first
    unet3d_widths: tuple[int, ...] = (16, 32, 64)  # h_psi
    occupancy_hidden: int = 16
    score_width: int = 8
    decoder_width: int = 32
    occlusion: str = "ray"  # the renderer's occlusion network: "ray" or "local"
    pose_widths: tuple[int, ...] = (16, 32, 64, 128)  # PoseNet stages (2 basic blocks each)
    fov_deg: float = FOV_DEG  # the known intrinsics when forward gets no K
    distance: float = DISTANCE  # camera distance of the look-at
    depth_range: float = 1.0  # predicted depth = distance + depth_range * tanh(.)

    tuple_fields = ("unet2d_widths", "unet3d_widths", "pose_widths")
    int_fields = ("resolution", "feat_channels", "volume_channels", "image_size", "ray_grid",
                   "depth_samples", "occupancy_hidden", "score_width", "decoder_width")

    def __post_init__(self):
        self.check_fields()
        if not 0 < self.fov_deg < 180:
            raise ValueError(f"fov_deg must lie in (0, 180), got {self.fov_deg}")
        if not 0 < self.depth_range < self.distance:
            raise ValueError(f"need 0 < depth_range < distance, got {self.depth_range}, "
                             f"{self.distance}")

    @classmethod
    def tiny(cls, **overrides) -> DnPConfig:
        """The sizes of ``ModelConfig.tiny()`` and a two-stage PoseNet of widths 8 / 16."""
        kw = dict(resolution=16, image_size=32, ray_grid=16, depth_samples=16,
                  unet2d_widths=(8, 16), unet3d_widths=(8, 16), occupancy_hidden=8,
                  score_width=4, decoder_width=8, feat_channels=8, volume_channels=8,
                  pose_widths=(8, 16))
        kw.update(overrides)
        return cls(**kw)


# --------------------------------------------------------------------------- pose vector


def pose_vector(cam2world: torch.Tensor, distance: float = DISTANCE) -> torch.Tensor:
    """The regression target of a camera: ``cam2world (..., 4, 4) -> (..., 6)``.

    ``(sin a, cos a, e, offset / OFFSET_RANGE)`` with the azimuth a and elevation e in radians
    (:func:`~mva_tutorial.ops.camera.camera_params_from_cam2world`); every entry is of order 1.
    """
    p = camera_params_from_cam2world(cam2world, distance)
    a, e = p["azimuth"] * (math.pi / 180), p["elevation"] * (math.pi / 180)
    return torch.cat([torch.stack([a.sin(), a.cos(), e], -1), p["offset"] / OFFSET_RANGE], -1)


def cam2world_from_pose(pose: torch.Tensor, distance: float = DISTANCE) -> torch.Tensor:
    """Inverse of :func:`pose_vector` (differentiable): ``(..., 6) -> cam2world (..., 4, 4)``.

    The azimuth is ``atan2(sin, cos)`` of the two (unnormalised) predicted entries, so only
    their direction matters.
    """
    check_shape(pose, "pose", ("...", 6))
    az = torch.atan2(pose[..., 0], pose[..., 1]) * (180 / math.pi)
    return cam2world_from_params(az, pose[..., 2] * (180 / math.pi),
                                 pose[..., 3:] * OFFSET_RANGE, distance)


def depth_loss(pred: torch.Tensor, target: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean L1 of the depth ``(..., 1, H, W)`` over the foreground ``mask`` (same shape)."""
    sizes = check_shape(pred, "pred", ("...", 1, "H", "W"))
    check_shape(target, "target", ("...", 1, "H", "W"), sizes)
    m = as_float_mask(mask, pred)
    return ((pred - target).abs() * m).sum() / m.sum().clamp_min(1.0)


def pose_loss(pred: torch.Tensor, cam2world: torch.Tensor,
              distance: float = DISTANCE) -> torch.Tensor:
    """Mean L1 of the predicted pose ``(..., 6)`` against :func:`pose_vector` of the true
    ``cam2world (..., 4, 4)``."""
    check_shape(pred, "pred", ("...", 6))
    target = pose_vector(cam2world.to(pred.dtype), distance)
    return (pred - target).abs().mean()


# --------------------------------------------------------------------------- networks


class DepthUNet(UNet2D):
    """The DnP depth network: :class:`UNet2D`'s trunk with a feature and a depth head.

    ``rgb (N, 3, H, W)``, ``mask (N, 1, H, W)`` -> ``feats (N, Cf, H, W)``, ``depth (N, 1, H, W)``
    with ``depth = distance + depth_range * tanh(.)`` (bounded, never behind the camera).
    """

    def __init__(self, feat_channels: int, widths: Sequence[int], distance: float = DISTANCE,
                 depth_range: float = 1.0):
        super().__init__(feat_channels, 1, widths)
        self.coord_head = self.prob_head = None  # no coordinates: depth instead
        self.depth_head = nn.Conv2d(self.widths[0], 1, 1)
        self.distance, self.depth_range = float(distance), float(depth_range)

    def forward(self, rgb: torch.Tensor, mask: torch.Tensor) -> dict[str, torch.Tensor]:
        sizes = check_shape(rgb, "rgb", ("N", 3, "H", "W"))
        check_shape(mask, "mask", ("N", 1, "H", "W"), sizes)
        h, w = rgb.shape[-2:]
        factor = 2 ** (len(self.widths) - 1)
        if h % factor or w % factor:
            raise ValueError(f"image size {h}x{w} must be divisible by {factor}")
        x = torch.cat([rgb, as_float_mask(mask, rgb)], dim=1)  # (N, 4, H, W)
        skips = []
        for i, block in enumerate(self.down):  # the trunk of UNet2D.forward
            x = block(F.max_pool2d(x, 2) if i > 0 else x)
            skips.append(x)
        for lateral, block, skip in zip(self.lateral, self.up, reversed(skips[:-1])):
            x = block(skip + F.interpolate(lateral(x), size=skip.shape[-2:], mode="bilinear",
                                           align_corners=False))
        depth = self.distance + self.depth_range * torch.tanh(self.depth_head(x))  # (N,1,H,W)
        return {"feats": self.feat_head(x), "depth": depth}


class BasicBlock(nn.Module):
    """ResNet basic block with GroupNorm: ``(N, Cin, H, W) -> (N, Cout, H / s, W / s)``."""

    def __init__(self, in_channels: int, out_channels: int, stride: int = 1):
        super().__init__()
        self.body = nn.Sequential(
            nn.Conv2d(in_channels, out_channels, 3, stride, 1, bias=False),
            nn.GroupNorm(group_norm_groups(out_channels), out_channels),
            nn.ReLU(inplace=True),
            nn.Conv2d(out_channels, out_channels, 3, 1, 1, bias=False),
            nn.GroupNorm(group_norm_groups(out_channels), out_channels),
        )
        self.skip = (nn.Identity() if stride == 1 and in_channels == out_channels else
                     nn.Sequential(nn.Conv2d(in_channels, out_channels, 1, stride, bias=False),
                                   nn.GroupNorm(group_norm_groups(out_channels), out_channels)))

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return F.relu(self.body(x) + self.skip(x))


class PoseNet(nn.Module):
    """A small ResNet-18-like camera regressor: ``rgb``, ``mask (N, ., H, W) -> pose (N, 6)``.

    A stride-2 stem, then one stage of two basic blocks per width (stride 2 from the second
    stage on; ResNet-18 has four stages of two blocks), global average pooling and a linear
    layer to the pose vector of :func:`pose_vector`. GroupNorm instead of BatchNorm.
    """

    def __init__(self, widths: Sequence[int] = (16, 32, 64, 128)):
        super().__init__()
        widths = tuple(widths)
        self.stem = nn.Sequential(nn.Conv2d(4, widths[0], 3, 2, 1, bias=False),
                                  nn.GroupNorm(group_norm_groups(widths[0]), widths[0]),
                                  nn.ReLU(inplace=True))
        blocks, c_in = [], widths[0]
        for i, w in enumerate(widths):
            blocks += [BasicBlock(c_in, w, 1 if i == 0 else 2), BasicBlock(w, w)]
            c_in = w
        self.blocks = nn.Sequential(*blocks)
        self.fc = nn.Linear(c_in, 6)

    def forward(self, rgb: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        x = torch.cat([rgb, as_float_mask(mask, rgb)], dim=1)  # (N, 4, H, W)
        x = self.blocks(self.stem(x))  # (N, C, H / 2^s, W / 2^s)
        return self.fc(x.mean((2, 3)))  # (N, 6)


# --------------------------------------------------------------------------- the model


class DepthPoseModel(VolumeModel):
    """DnP: per-pixel depth and per-view camera -> canonical points -> our aggregation.

    Same interface as :class:`~mva_tutorial.models.MultiViewAggregator` (``render``,
    ``predict_occupancy``, ``predict_voxels``, ``synthesize``, ``threshold``, ``config``);
    ``forward`` takes the intrinsics as an optional extra argument (default: the known
    ``intrinsics(config.image_size, config.fov_deg)`` of the dataset).
    """

    config_class = DnPConfig

    def __init__(self, config: DnPConfig | None = None):
        super().__init__(config)
        c = self.config
        self.types = ("identity",)
        self.depth_net = DepthUNet(c.feat_channels, c.unet2d_widths, c.distance, c.depth_range)
        self.pose_net = PoseNet(c.pose_widths)
        self.unet3d = UNet3D(c.feat_channels + 1, c.volume_channels, c.unet3d_widths)  # h_psi
        self.occupancy_head = OccupancyHead(c.volume_channels, c.occupancy_hidden)
        K = torch.tensor(intrinsics(c.image_size, c.fov_deg), dtype=torch.float32)
        self.register_buffer("K", K, persistent=False)  # (3, 3), the known intrinsics

    def _intrinsics(self, K: torch.Tensor | None, b: int, h: int, w: int,
                    like: torch.Tensor) -> torch.Tensor:
        if K is None:
            if h != self.config.image_size or w != self.config.image_size:
                raise ValueError(f"images are {h}x{w} but the known intrinsics are for "
                                 f"{self.config.image_size}^2; pass K (B, 3, 3)")
            return self.K.to(like).expand(b, 3, 3)
        check_shape(K, "K", (b, 3, 3))
        return K.to(like)

    def lift_from(self, feats: torch.Tensor, depth: torch.Tensor, cam2world: torch.Tensor,
                  mask: torch.Tensor, K: torch.Tensor | None = None,
                  view_mask: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """Unproject depths into canonical points and splat their features (no networks).

        Args:
            feats: ``(B, K, Cf, H, W)`` per-pixel features.
            depth: ``(B, K, 1, H, W)`` depth along each camera's -z.
            cam2world: ``(B, K, 4, 4)`` the views' cameras.
            mask: ``(B, K, 1, H, W)`` foreground (only those pixels are splatted).
            K: ``(B, 3, 3)`` intrinsics; default the known ones.
            view_mask: optional ``(B, K)``, which views count.

        Returns:
            ``coords (B, K, 1, 3, H, W)`` (centred canonical points of every pixel, also the
            background's), ``V_bar (B, Cf, R, R, R)`` and ``W_bar (B, 1, R, R, R)``. With the
            true depth and cameras this is the ground-truth NOCS lifting.
        """
        sizes = check_shape(feats, "feats", ("B", "K", "C", "H", "W"))
        check_shape(depth, "depth", ("B", "K", 1, "H", "W"), sizes)
        check_shape(cam2world, "cam2world", ("B", "K", 4, 4), sizes)
        check_shape(mask, "mask", ("B", "K", 1, "H", "W"), sizes)
        b, k, _, h, w = feats.shape
        # under autocast (CUDA) the geometry and the splat still run in float32
        dt = splat_dtype(feats)
        feats, depth = feats.to(dt), depth.to(dt)
        with torch.autocast(feats.device.type, enabled=False):
            Kb = self._intrinsics(K, b, h, w, depth).repeat_interleave(k, dim=0)  # (B*K, 3, 3)
            pts = unproject_depth_torch(depth.reshape(b * k, h, w), Kb,
                                        cam2world.to(depth).reshape(b * k, 4, 4))  # (B*K,H,W,3)
            coords = pts.permute(0, 3, 1, 2).reshape(b, k, 1, 3, h, w)  # (B, K, 1, 3, H, W)
            c_s = coords.detach() if self.config.detach_coords else coords
            m = as_float_mask(mask, feats)
            probs = torch.ones_like(m[:, :, 0])[:, :, None]  # (B, K, 1, H, W)
            v_k, w_k = lift(c_s, probs, feats, m, self.config.resolution, types=self.types)
        vm = None if view_mask is None else as_float_mask(view_mask, feats)
        v_bar, w_bar = aggregate(v_k, w_k, view_mask=vm)
        return {"coords": coords, "V_bar": v_bar, "W_bar": w_bar}

    def forward(self, rgb: torch.Tensor, mask: torch.Tensor,
                view_mask: torch.Tensor | None = None,
                K: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """Aggregate K >= 1 views of each of B objects.

        Args:
            rgb: ``(B, K, 3, H, W)`` images in ``[0, 1]``.
            mask: ``(B, K, 1, H, W)`` foreground masks, bool or float.
            view_mask: optional ``(B, K)``, which views are real.
            K: optional ``(B, 3, 3)`` intrinsics (default the known ones, at ``image_size``).

        Returns:
            A dict: ``depth (B, K, 1, H, W)``, ``pose (B, K, 6)`` (see :func:`pose_vector`),
            ``cam2world (B, K, 4, 4)`` (predicted), ``coords (B, K, 1, 3, H, W)``,
            ``probs (B, K, 1, H, W)`` (ones), ``feats (B, K, Cf, H, W)``,
            ``V_bar (B, Cf, R, R, R)``, ``W_bar (B, 1, R, R, R)``, ``volume (B, Cv, R, R, R)``
            and ``occupancy_logits (B, 1, R, R, R)``.
        """
        sizes = check_views(rgb, mask, view_mask, like=next(self.parameters()),
                            image_size=self.config.image_size)
        b, k, h, w = sizes["B"], sizes["K"], sizes["H"], sizes["W"]
        flat_rgb, flat_mask = rgb.reshape(b * k, 3, h, w), mask.reshape(b * k, 1, h, w)
        out = self.depth_net(flat_rgb, flat_mask)
        feats = out["feats"].reshape(b, k, -1, h, w)  # (B, K, Cf, H, W)
        depth = out["depth"].reshape(b, k, 1, h, w)  # (B, K, 1, H, W)
        pose = self.pose_net(flat_rgb, flat_mask).reshape(b, k, 6)  # (B, K, 6)
        cam2world = cam2world_from_pose(pose, self.config.distance)  # (B, K, 4, 4)
        lifted = self.lift_from(feats, depth, cam2world, mask, K, view_mask)
        v_bar, w_bar = lifted["V_bar"], lifted["W_bar"]
        volume = self.unet3d(torch.cat([v_bar, torch.log1p(w_bar)], dim=1))  # (B, Cv, R, R, R)
        logits = self.occupancy_head(volume)  # (B, 1, R, R, R)
        return {"depth": depth, "pose": pose, "cam2world": cam2world,
                "coords": lifted["coords"], "probs": torch.ones_like(depth[:, :, 0])[:, :, None],
                "feats": feats, "V_bar": v_bar, "W_bar": w_bar, "volume": volume,
                "occupancy_logits": logits}
