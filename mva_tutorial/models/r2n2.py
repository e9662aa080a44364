"""The 3D-R2N2 baseline (Choy et al. 2016; the paper's section 4) at reduced scale, in one file.

A 2D encoder turns every view into a code on a coarse grid; a 3D convolutional GRU reads the
views one after the other, in the order given, and updates a ``4^3 x 64`` state; 3D
deconvolutions decode the last state to occupancy logits at ``32^3``, and separate learned
up-convolutions decode it to a ``32^3 x Cv`` feature grid that the shared renderer reads::

    images (B,K,3,H,W) + masks
      --ViewEncoder (strided convs, fc)--> codes x_k (B,K,Cx,4,4,4)
      --ConvGRU3d: h_k = GRU(x_k, h_{k-1}), h_0 = 0, k = 1..K in order--> state (B,Cs,4,4,4)
      --deconvs 4->8->16->32--> occupancy_logits (B,1,R,R,R)              (L_vol)
      --deconvs 4->8->16->32--> volume (B,Cv,R,R,R) --renderer--> images   (L_vs)

Unlike our view average, the result depends on the order of the views (the evaluation measures
how much). The encoder's output is reshaped into the grid by a fully connected layer, as in
R2N2, whose encoder ends in a fully connected layer; R2N2's state is 4^3 x 128 and its input
images 127 x 127: this is the reduced scale (DESIGN.md section 7).

Convention: volumes are ``(B, C, R, R, R)`` indexed ``[b, c, i, j, k]`` = (x, y, z) of the
canonical frame (DESIGN.md section 1); the network never sees a camera, so it must learn the
canonical frame from the images alone, as ours does.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import torch
import torch.nn.functional as F
from torch import nn

from ..ops.input_checks import as_float_mask, check_shape
from .base import ConfigIO, VolumeModel, check_views
from .unet2d import group_norm_groups

__all__ = ["ConvGRU3d", "gru_reference", "R2N2Config", "R2N2Model", "ViewEncoder"]


@dataclass
class R2N2Config(ConfigIO):
    """Hyper-parameters of :class:`R2N2Model`; renderer fields as in ours."""

    resolution: int = 32  # R, the output grid
    state_grid: int = 4  # S, the GRU grid (S^3 cells)
    state_channels: int = 64  # Cs
    input_channels: int = 16  # Cx, the code of one view per GRU cell
    encoder_widths: tuple[int, ...] = (16, 32, 64, 128)  # one stride-2 stage each
    decoder_widths: tuple[int, ...] = (32, 16, 8)  # one x2 deconvolution each: S * 2^n = R
    volume_channels: int = 16  # Cv
    image_size: int = 64
    ray_grid: int = 32
    depth_samples: int = 32
    near: float = 2.0 - 0.75
    far: float = 2.0 + 0.75
    threshold: float = 0.5
    score_width: int = 8
    decoder_width: int = 32  # the renderer's 2D decoder
    occlusion: str = "ray"  # the renderer's occlusion network: "ray" or "local"

    tuple_fields = ("encoder_widths", "decoder_widths")
    int_fields = ("resolution", "state_grid", "state_channels", "input_channels",
                   "volume_channels", "image_size", "ray_grid", "depth_samples", "score_width",
                   "decoder_width")

    def __post_init__(self):
        self.check_fields()
        if self.state_grid * 2 ** len(self.decoder_widths) != self.resolution:
            raise ValueError(f"state_grid * 2 ** len(decoder_widths) must equal resolution; got "
                             f"{self.state_grid} * 2 ** {len(self.decoder_widths)} != "
                             f"{self.resolution}")

    @classmethod
    def tiny(cls, **overrides) -> R2N2Config:
        """Grid 16^3 from a 4^3 x 16 state, images 32, renderer as ``ModelConfig.tiny()``."""
        kw = dict(resolution=16, state_channels=16, input_channels=8, encoder_widths=(8, 16, 32),
                  decoder_widths=(16, 8), volume_channels=8, image_size=32, ray_grid=16,
                  depth_samples=16, score_width=4, decoder_width=8)
        kw.update(overrides)
        return cls(**kw)


class ViewEncoder(nn.Module):
    """``rgb (N, 3, H, W)``, ``mask (N, 1, H, W) -> code (N, Cx, S, S, S)``.

    Per width a stride-2 ``3x3`` convolution and a ``3x3`` convolution (GroupNorm, ReLU), an
    average pool to ``4 x 4``, and a fully connected layer to the ``Cx S^3`` code.
    """

    def __init__(self, widths: Sequence[int], input_channels: int, grid: int):
        super().__init__()
        layers, c_in = [], 4
        for w in widths:
            layers += [nn.Conv2d(c_in, w, 3, 2, 1, bias=False),
                       nn.GroupNorm(group_norm_groups(w), w),
                       nn.ReLU(inplace=True), nn.Conv2d(w, w, 3, 1, 1, bias=False),
                       nn.GroupNorm(group_norm_groups(w), w), nn.ReLU(inplace=True)]
            c_in = w
        self.convs = nn.Sequential(*layers)
        self.pool = nn.AdaptiveAvgPool2d(4)
        self.fc = nn.Linear(c_in * 16, input_channels * grid ** 3)
        self.shape = (input_channels, grid, grid, grid)

    def forward(self, rgb: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
        x = torch.cat([rgb, as_float_mask(mask, rgb)], dim=1)  # (N, 4, H, W)
        x = self.pool(self.convs(x)).flatten(1)  # (N, C * 16)
        return F.relu(self.fc(x)).view(-1, *self.shape)  # (N, Cx, S, S, S)


class ConvGRU3d(nn.Module):
    """One step of a 3D convolutional GRU with ``3x3x3`` gates (R2N2's 3D-GRU).

    ``x (B, Cx, S, S, S)``, ``h (B, Cs, S, S, S) -> h' (B, Cs, S, S, S)``::

        z, r = sigmoid(conv([x; h]))   (update and reset gates)
        c    = tanh(conv_x(x) + conv_h(r * h))
        h'   = (1 - z) * h + z * c
    """

    def __init__(self, input_channels: int, state_channels: int):
        super().__init__()
        self.gates = nn.Conv3d(input_channels + state_channels, 2 * state_channels, 3, padding=1)
        self.cand_x = nn.Conv3d(input_channels, state_channels, 3, padding=1)
        self.cand_h = nn.Conv3d(state_channels, state_channels, 3, padding=1, bias=False)

    def forward(self, x: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
        z, r = torch.sigmoid(self.gates(torch.cat([x, h], dim=1))).chunk(2, dim=1)
        c = torch.tanh(self.cand_x(x) + self.cand_h(r * h))
        return (1 - z) * h + z * c


def gru_reference(cell: ConvGRU3d, x: torch.Tensor, h: torch.Tensor) -> torch.Tensor:
    """The GRU step written out with ``F.conv3d`` and separate gate weights (for the tests)."""
    cs = h.shape[1]
    wz, wr = cell.gates.weight[:cs], cell.gates.weight[cs:]
    bz, br = cell.gates.bias[:cs], cell.gates.bias[cs:]
    xh = torch.cat([x, h], dim=1)
    z = torch.sigmoid(F.conv3d(xh, wz, bz, padding=1))
    r = torch.sigmoid(F.conv3d(xh, wr, br, padding=1))
    c = torch.tanh(F.conv3d(x, cell.cand_x.weight, cell.cand_x.bias, padding=1)
                   + F.conv3d(r * h, cell.cand_h.weight, padding=1))
    return z * c + (1 - z) * h


def _upsampler(in_channels: int, widths: Sequence[int], out_channels: int) -> nn.Sequential:
    """``(B, Cin, S, S, S) -> (B, Cout, S 2^n, ...)``: n = len(widths) x2 deconvolutions
    (``4x4x4``, stride 2, GroupNorm, ReLU), then a linear ``1x1x1`` convolution."""
    layers, c_in = [], in_channels
    for w in widths:
        layers += [nn.ConvTranspose3d(c_in, w, 4, stride=2, padding=1, bias=False),
                   nn.GroupNorm(group_norm_groups(w), w), nn.ReLU(inplace=True)]
        c_in = w
    return nn.Sequential(*layers, nn.Conv3d(c_in, out_channels, 1))


class R2N2Model(VolumeModel):
    """3D-R2N2: a recurrent, order-dependent fusion of the views on a coarse grid.

    Same interface as :class:`~mva_tutorial.models.MultiViewAggregator` (``render``,
    ``predict_occupancy``, ``predict_voxels``, ``synthesize``, ``threshold``, ``config``).
    """

    config_class = R2N2Config

    def __init__(self, config: R2N2Config | None = None):
        super().__init__(config)
        c = self.config
        self.encoder = ViewEncoder(c.encoder_widths, c.input_channels, c.state_grid)
        self.gru = ConvGRU3d(c.input_channels, c.state_channels)
        self.occupancy_decoder = _upsampler(c.state_channels, c.decoder_widths, 1)
        self.volume_decoder = _upsampler(c.state_channels, c.decoder_widths, c.volume_channels)

    def forward(self, rgb: torch.Tensor, mask: torch.Tensor,
                view_mask: torch.Tensor | None = None) -> dict[str, torch.Tensor]:
        """Fuse K >= 1 views of each of B objects, in the order of the K axis.

        Args:
            rgb: ``(B, K, 3, H, W)`` images in ``[0, 1]``.
            mask: ``(B, K, 1, H, W)`` foreground masks, bool or float.
            view_mask: optional ``(B, K)``; a view where it is false (0) leaves the state
                unchanged (a float in between blends the update).

        Returns:
            A dict: ``codes (B, K, Cx, S, S, S)``, ``states (B, K, Cs, S, S, S)`` (the state
            after each view), ``state (B, Cs, S, S, S)`` (the last), ``volume (B, Cv, R, R, R)``
            and ``occupancy_logits (B, 1, R, R, R)``.
        """
        c = self.config
        sizes = check_views(rgb, mask, view_mask, like=next(self.parameters()),
                            image_size=self.config.image_size)
        b, k, h, w = sizes["B"], sizes["K"], sizes["H"], sizes["W"]
        codes = self.encoder(rgb.reshape(b * k, 3, h, w), mask.reshape(b * k, 1, h, w))
        codes = codes.view(b, k, *codes.shape[1:])  # (B, K, Cx, S, S, S)
        s = c.state_grid
        state = codes.new_zeros(b, c.state_channels, s, s, s)  # h_0
        vm = None if view_mask is None else as_float_mask(view_mask, rgb)
        states = []
        for i in range(k):  # in order: the fusion is recurrent over the views
            new = self.gru(codes[:, i], state)
            if vm is not None:
                a = vm[:, i, None, None, None, None]
                new = a * new + (1 - a) * state
            state = new
            states.append(state)
        volume = self.volume_decoder(state)  # (B, Cv, R, R, R)
        logits = self.occupancy_decoder(state)  # (B, 1, R, R, R)
        check_shape(volume, "volume", (b, c.volume_channels, c.resolution, c.resolution,
                                       c.resolution))
        return {"codes": codes, "states": torch.stack(states, 1), "state": state,
                "volume": volume, "occupancy_logits": logits}
