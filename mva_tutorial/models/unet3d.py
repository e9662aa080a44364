"""h_psi: the 3D UNet that refines the view-averaged feature grid into the aggregate V.

The paper's section 3.2: the averaged features ``V_bar (B, Cf, R, R, R)`` and the total splat
weight ``W_bar (B, 1, R, R, R)`` (how much evidence each cell received) are concatenated and
passed through a 3D UNet, giving the aggregate ``V (B, Cv, R, R, R)`` that the occupancy head
and the renderer read.

Small on purpose: two downsamplings (32^3 -> 16^3 -> 8^3 at the default grid) with widths
16 / 32 / 64. Tensors run in ``torch.channels_last_3d`` memory format, which makes CPU 3D
convolutions two to three times faster; the values do not depend on the memory format.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from torch import nn

from ..ops.input_checks import check_finite, check_floating, check_shape
from .unet2d import check_widths, group_norm_groups

__all__ = ["ConvBlock3d"]


class ConvBlock3d(nn.Sequential):
    """``n_convs`` x (``3x3x3 conv -> GroupNorm -> ReLU``): ``(B, Cin, ...) -> (B, Cout, ...)``."""

    def __init__(self, in_channels: int, out_channels: int, n_convs: int = 2):
        layers: list[nn.Module] = []
        for i in range(n_convs):
            layers += [
                nn.Conv3d(in_channels if i == 0 else out_channels, out_channels, 3, padding=1,
                          bias=False),
                nn.GroupNorm(group_norm_groups(out_channels), out_channels),
                nn.ReLU(inplace=True),
            ]
        super().__init__(*layers)


class UNet3D(nn.Module):
    """h_psi: ``(B, Cin, R, R, R) -> (B, Cout, R, R, R)``.

    Args:
        in_channels: Cin, ``Cf + 1`` for ``[V_bar; log(1 + W_bar)]``.
        out_channels: Cv, the channels of the aggregate V.
        widths: channels per level, finest first; R must be divisible by
            ``2 ** (len(widths) - 1)``.

    The finest level holds 8 times as many cells as the next, so it dominates the cost: it
    has one convolution on the way down and one (linear, giving the output) on the way up.
    Coarser levels have two ``conv -> GroupNorm -> ReLU`` layers each way. Skips are additive
    (the coarser features are projected by a 1x1 convolution, upsampled by 2 with nearest
    neighbours and added), which costs a third of a concatenation at the finest level.

    Convention: volumes are indexed ``[b, c, i, j, k]`` = (x, y, z) (DESIGN.md section 1); the
    network is a plain convolutional one, so it treats the three axes alike.
    """

    def __init__(self, in_channels: int, out_channels: int = 16,
                 widths: Sequence[int] = (16, 32, 64)):
        super().__init__()
        widths = check_widths(widths)
        self.widths = widths
        self.down = nn.ModuleList()
        c_in = in_channels
        for i, w in enumerate(widths):
            self.down.append(ConvBlock3d(c_in, w, 1 if i == 0 else 2))
            c_in = w
        levels = list(reversed(range(len(widths) - 1)))  # coarse to fine
        self.lateral = nn.ModuleList(nn.Conv3d(widths[i + 1], widths[i], 1) for i in levels)
        self.up = nn.ModuleList(ConvBlock3d(widths[i], widths[i], 2) for i in levels if i > 0)
        self.out = nn.Conv3d(widths[0], out_channels, 3, padding=1)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        check_shape(x, "x", ("B", None, "R", "R", "R"))
        check_floating(x, "x")
        check_finite(x, "x")
        r = x.shape[-1]
        factor = 2 ** (len(self.widths) - 1)
        if r % factor:
            raise ValueError(f"grid resolution {r} must be divisible by {factor} for a UNet3D "
                             f"with {len(self.widths)} levels")
        x = x.contiguous(memory_format=torch.channels_last_3d)
        skips = []
        for i, block in enumerate(self.down):
            if i > 0:
                x = F.max_pool3d(x, 2)  # (B, w_i, R/2^i, R/2^i, R/2^i)
            x = block(x)
            skips.append(x)
        blocks = [*self.up, nn.Identity()]  # the finest level: only the output convolution
        for lateral, block, skip in zip(self.lateral, blocks, reversed(skips[:-1])):
            x = F.interpolate(lateral(x), scale_factor=2, mode="nearest")  # (B, w_i, 2r, 2r, 2r)
            x = block(x + skip)
        return self.out(x)  # (B, Cout, R, R, R)
