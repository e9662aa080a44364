"""f_theta: the per-pixel 2D UNet that predicts features, symmetry-aware coordinates and types.

The paper's section 3.1: for every pixel of an input image the network predicts a feature
vector F (what gets splatted into the voxel grid), and, for each symmetry type g, a canonical
coordinate C^g and a probability P^g (a softmax over the G types). The coordinates are bounded
to the unit cube: ``C^g = 0.5 * tanh(.)`` lies in ``(-0.5, 0.5)^3``, the centred canonical
convention of DESIGN.md section 1.

Small and fast on purpose: three levels (64, 32, 16 pixels for a 64 x 64 input), base width
16, GroupNorm (independent of the batch, so views never influence each other), written here
without torchvision. The decoder's skip connections are additive (LinkNet / FPN style): the
coarser features are projected to the finer width by a 1x1 convolution, upsampled and added
to the encoder's features, which costs a third of a concatenation at the finest level.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import nn

from ..ops.input_checks import (
    as_float_mask,
    check_finite,
    check_floating,
    check_positive_int,
    check_shape,
)

__all__ = ["check_widths", "ConvBlock2d", "group_norm_groups"]


def group_norm_groups(channels: int) -> int:
    """The number of GroupNorm groups for ``channels``: the most of 8, 4, 2 that divides it
    with at least 4 channels per group, else 1. Every network of the package uses it.

    >>> [group_norm_groups(c) for c in (4, 8, 16, 32, 64, 6)]
    [1, 2, 4, 8, 8, 1]
    """
    for g in (8, 4, 2):
        if channels % g == 0 and channels // g >= 4:
            return g
    return 1


def check_widths(widths: Sequence[int], name: str = "widths") -> tuple[int, ...]:
    """``widths`` (channels per level) as a non-empty tuple of positive ints: ``ValueError``
    for an empty one or a zero width, ``TypeError`` for a ``bool`` or a non-integer entry
    (:func:`~mva_tutorial.ops.input_checks.check_positive_int`); the messages name the argument.

    >>> check_widths([16, 32])
    (16, 32)
    """
    if isinstance(widths, (str, bytes)) or not isinstance(widths, Sequence) or not widths:
        raise ValueError(f"{name} must be a non-empty list of positive ints, got {widths!r}")
    return tuple(check_positive_int(w, f"{name}[{i}]") for i, w in enumerate(widths))


class ConvBlock2d(nn.Sequential):
    """Two ``3x3 conv -> GroupNorm -> ReLU`` layers: ``(N, Cin, H, W) -> (N, Cout, H, W)``."""

    def __init__(self, in_channels: int, out_channels: int):
        super().__init__(
            nn.Conv2d(in_channels, out_channels, 3, padding=1, bias=False),
            nn.GroupNorm(group_norm_groups(out_channels), out_channels),
            nn.ReLU(inplace=True),
            nn.Conv2d(out_channels, out_channels, 3, padding=1, bias=False),
            nn.GroupNorm(group_norm_groups(out_channels), out_channels),
            nn.ReLU(inplace=True),
        )


class UNet2D(nn.Module):
    """f_theta: ``rgb (N, 3, H, W)`` and ``mask (N, 1, H, W)`` -> features, coords, probs.

    Args:
        feat_channels: Cf, the channels of the per-pixel features F.
        n_types: G, the number of symmetry types predicted (5 for all of ``TYPES``).
        widths: channels per level, finest first; ``len(widths)`` levels, so H and W must be
            divisible by ``2 ** (len(widths) - 1)``.

    Returns (from ``forward``) a dict:
        ``feats`` ``(N, Cf, H, W)``: unbounded features F;
        ``coords`` ``(N, G, 3, H, W)``: centred canonical coordinates C^g in ``(-0.5, 0.5)``;
        ``probs`` ``(N, G, H, W)``: P^g, a softmax over G (all ones when G = 1).

    Convention: the mask is the 4th input channel (1 on the object, 0 on the background);
    coordinates are (x, y, z) in the canonical frame, z up, front +x.
    """

    def __init__(self, feat_channels: int = 16, n_types: int = 5,
                 widths: Sequence[int] = (16, 32, 64)):
        super().__init__()
        widths = check_widths(widths)
        n_types = check_positive_int(n_types, "n_types")
        feat_channels = check_positive_int(feat_channels, "feat_channels")
        self.feat_channels, self.n_types, self.widths = feat_channels, n_types, widths
        self.down = nn.ModuleList()
        c_in = 4
        for w in widths:
            self.down.append(ConvBlock2d(c_in, w))
            c_in = w
        levels = list(reversed(range(len(widths) - 1)))  # coarse to fine
        self.lateral = nn.ModuleList(nn.Conv2d(widths[i + 1], widths[i], 1) for i in levels)
        self.up = nn.ModuleList(ConvBlock2d(widths[i], widths[i]) for i in levels)
        self.feat_head = nn.Conv2d(widths[0], feat_channels, 1)
        self.coord_head = nn.Conv2d(widths[0], 3 * n_types, 1)
        self.prob_head = nn.Conv2d(widths[0], n_types, 1)

    @torch.no_grad()
    def reset_type_head(self) -> None:
        """Zero the probability head's weights and bias: ``P^g = 1 / G`` at every pixel, and
        the softmax's gradient the same for every type (the type schedule's second part,
        :mod:`mva_tutorial.training.run_config`)."""
        self.prob_head.weight.zero_()
        self.prob_head.bias.zero_()

    def forward(self, rgb: torch.Tensor, mask: torch.Tensor) -> dict[str, torch.Tensor]:
        sizes = check_shape(rgb, "rgb", ("N", 3, "H", "W"))
        check_shape(mask, "mask", ("N", 1, "H", "W"), sizes)
        check_floating(rgb, "rgb")
        check_finite(rgb, "rgb")
        n, _, h, w = rgb.shape
        factor = 2 ** (len(self.widths) - 1)
        if h % factor or w % factor:
            raise ValueError(f"image size {h}x{w} must be divisible by {factor} for a UNet2D with "
                             f"{len(self.widths)} levels; resize the images or use fewer widths")
        x = torch.cat([rgb, as_float_mask(mask, rgb)], dim=1)  # (N, 4, H, W)
        skips = []
        for i, block in enumerate(self.down):
            if i > 0:
                x = F.max_pool2d(x, 2)  # (N, c, H/2^i, W/2^i)
            x = block(x)
            skips.append(x)
        for lateral, block, skip in zip(self.lateral, self.up, reversed(skips[:-1])):
            x = F.interpolate(lateral(x), size=skip.shape[-2:], mode="bilinear",
                              align_corners=False)  # (N, w_i, 2h, 2w)
            x = block(x + skip)
        g = self.n_types
        coords = 0.5 * torch.tanh(self.coord_head(x)).view(n, g, 3, h, w)  # (N, G, 3, H, W)
        probs = torch.softmax(self.prob_head(x), dim=1)  # (N, G, H, W)
        return {"feats": self.feat_head(x), "coords": coords, "probs": probs}
