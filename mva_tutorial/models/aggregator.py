"""The object-centric multi-view aggregator, in one readable file (nanoGPT style).

The paper's full model (DESIGN.md section 2)::

    images (B,K,3,H,W) + masks (B,K,1,H,W)
      --UNet2D f_theta--> feats F (B,K,Cf,H,W), coords C^g (B,K,G,3,H,W), probs P^g (B,K,G,H,W)
      --lift (closures of C^g, weights P^g, foreground only) + trilinear splat-->
            V_k (B,K,Cf,R,R,R), W_k (B,K,1,R,R,R)
      --average over views--> V_bar (B,Cf,R,R,R), W_bar (B,1,R,R,R)
      --UNet3D h_psi on [V_bar; log(1 + W_bar)]--> V (B,Cv,R,R,R)
      --occupancy head--> logits (B,1,R,R,R)     --renderer(V, camera)--> image (B,V,3,H,W)

Averaging over the views makes the model independent of the order of the views and defines it
for any number of them (1 to 5 in the paper's experiments); the number still matters, as it
should: W_bar, the evidence, grows with it. The paper's h_psi reads ``[V_bar; W_bar]``; this one
reads ``log(1 + W_bar)``, so that 1 and 5 views give inputs of a similar range.

The coordinates and probabilities are detached before the splat by default (``detach_coords``):
the paper trains them with L_c and L_s only, and the task losses (occupancy, view synthesis)
then reach f_theta only through the features.

Convention: canonical frame, voxel grid and cameras as in DESIGN.md section 1; the world frame
of the query cameras is the canonical frame.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import torch

from ..ops.input_checks import as_float_mask
from ..ops.splat import aggregate, lift, splat_dtype
from ..ops.symmetry import TYPES, check_types
from .base import ConfigIO, VolumeModel, check_views
from .heads import OccupancyHead
from .unet2d import UNet2D
from .unet3d import UNet3D


@dataclass
class ModelConfig(ConfigIO):
    """Hyper-parameters of :class:`MultiViewAggregator` (defaults: DESIGN.md section 7);
    ``to_dict`` / ``from_dict`` (from :class:`ConfigIO`) round-trip it through checkpoints."""

    types: tuple[str, ...] = TYPES  # G symmetry types per pixel; ours_nosym: ("identity",)
    n_cont: int = 16  # samples of the continuous rotation in the splat
    resolution: int = 32  # R, voxel grid cells per axis
    feat_channels: int = 16  # Cf, per-pixel features splatted into the grid
    volume_channels: int = 16  # Cv, channels of the aggregate V
    image_size: int = 64  # H = W of the input images and of the rendered ones
    ray_grid: int = 32  # Hc = Wc, renderer rays per side
    depth_samples: int = 32  # D, samples per ray
    near: float = 2.0 - 0.75  # first sample depth along the camera's -z
    far: float = 2.0 + 0.75  # last sample depth
    detach_coords: bool = True  # coords and probs detached before the splat (the paper)
    threshold: float = 0.5  # occupancy binarisation threshold (tuned on validation later)
    unet2d_widths: tuple[int, ...] = (16, 32, 64)  # f_theta, finest level first
    unet3d_widths: tuple[int, ...] = (16, 32, 64)  # h_psi, finest level first
    occupancy_hidden: int = 16  # hidden channels of the occupancy head
    score_width: int = 8  # hidden channels of the renderer's occlusion network
    decoder_width: int = 32  # channels of the renderer's 2D decoder
    occlusion: str = "ray"  # the renderer's occlusion network: "ray" or "local"

    tuple_fields = ("unet2d_widths", "unet3d_widths")
    int_fields = ("n_cont", "resolution", "feat_channels", "volume_channels", "image_size",
                  "ray_grid", "depth_samples", "occupancy_hidden", "score_width", "decoder_width")

    def __post_init__(self):
        self.types = check_types(self.types)  # a bare string, unknown or repeated types: errors
        self.check_fields()  # widths, positive ints, near / far, threshold (ConfigIO)

    @classmethod
    def tiny(cls, **overrides) -> ModelConfig:
        """A small config for fast tests: grid 16^3, images 32, 16 x 16 rays, 16 depths, 8
        feature channels and two-level UNets of widths 8 / 16; ``overrides`` replace fields."""
        kw = dict(resolution=16, image_size=32, ray_grid=16, depth_samples=16,
                  unet2d_widths=(8, 16), unet3d_widths=(8, 16), occupancy_hidden=8,
                  score_width=4, decoder_width=8, feat_channels=8, volume_channels=8)
        kw.update(overrides)
        return cls(**kw)


class MultiViewAggregator(VolumeModel):
    """Images of an object from unknown cameras -> canonical voxel features, occupancy, views.

    Attributes:
        threshold: a 0-d buffer (saved in the state dict) with the occupancy binarisation
            threshold; change it with :meth:`set_threshold`.

    The model has no BatchNorm and no dropout (GroupNorm only), so ``train()`` and ``eval()``
    give the same outputs and no object or view influences another through batch statistics.
    Checkpoints: save ``{"config": model.config.to_dict(), "state": model.state_dict()}`` and
    rebuild with ``MultiViewAggregator(ModelConfig.from_dict(ckpt["config"]))``.
    """

    config_class = ModelConfig

    def __init__(self, config: ModelConfig | None = None):
        super().__init__(config)  # the config copy, the renderer and the threshold buffer
        c = self.config
        self.encoder = UNet2D(c.feat_channels, len(c.types), c.unet2d_widths)  # f_theta
        self.unet3d = UNet3D(c.feat_channels + 1, c.volume_channels, c.unet3d_widths)  # h_psi
        self.occupancy_head = OccupancyHead(c.volume_channels, c.occupancy_hidden)

    def forward(self, rgb: torch.Tensor, mask: torch.Tensor,
                view_mask: torch.Tensor | None = None,
                lift_fn: Callable = lift) -> dict[str, torch.Tensor]:
        """Aggregate K views of each of B objects.

        Args:
            rgb: ``(B, K, 3, H, W)`` images in ``[0, 1]``, K >= 1.
            mask: ``(B, K, 1, H, W)`` foreground masks, bool or float.
            view_mask: optional ``(B, K)`` bool/float, which views are real (padding views
                are ignored); default all.
            lift_fn: the lifting of eqs. 3-4, called as ``lift_fn(coords, probs, feats,
                masks, R, n_cont, types) -> (V_k, W_k)`` with the arguments of
                :func:`~mva_tutorial.ops.splat.lift` (the default); notebook 09 passes the
                student's own.

        Returns:
            A dict: ``coords (B, K, G, 3, H, W)``, ``probs (B, K, G, H, W)``,
            ``feats (B, K, Cf, H, W)`` (f_theta's outputs, not detached),
            ``V_bar (B, Cf, R, R, R)``, ``W_bar (B, 1, R, R, R)``, ``volume (B, Cv, R, R, R)``
            and ``occupancy_logits (B, 1, R, R, R)``.
        """
        c = self.config
        check_views(rgb, mask, view_mask, like=next(self.parameters()),
                    image_size=self.config.image_size)  # shapes, K >= 1, ...
        b, k, _, h, w = rgb.shape
        m = as_float_mask(mask, rgb)  # (B, K, 1, H, W)
        out = self.encoder(rgb.reshape(b * k, 3, h, w), m.reshape(b * k, 1, h, w))
        feats = out["feats"].reshape(b, k, -1, h, w)  # (B, K, Cf, H, W)
        coords = out["coords"].reshape(b, k, -1, 3, h, w)  # (B, K, G, 3, H, W)
        probs = out["probs"].reshape(b, k, -1, h, w)  # (B, K, G, H, W)
        c_s, p_s = (coords.detach(), probs.detach()) if c.detach_coords else (coords, probs)
        dt = splat_dtype(feats)  # under autocast (CUDA), the splat still runs in float32
        with torch.autocast(feats.device.type, enabled=False):
            v_k, w_k = lift_fn(c_s.to(dt), p_s.to(dt), feats.to(dt), m.to(dt), c.resolution,
                               c.n_cont, tuple(c.types))
        vm = None if view_mask is None else as_float_mask(view_mask, rgb)
        v_bar, w_bar = aggregate(v_k, w_k, view_mask=vm)  # (B, Cf, R^3), (B, 1, R^3)
        # W_bar grows with the number of views and of foreground pixels; h_psi reads it on a
        # log scale, log(1 + W_bar), so that 1 and 5 views give inputs of similar range.
        volume = self.unet3d(torch.cat([v_bar, torch.log1p(w_bar)], dim=1))  # (B, Cv, R, R, R)
        logits = self.occupancy_head(volume)  # (B, 1, R, R, R)
        return {"coords": coords, "probs": probs, "feats": feats, "V_bar": v_bar,
                "W_bar": w_bar, "volume": volume, "occupancy_logits": logits}
