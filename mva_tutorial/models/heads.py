"""The occupancy head on the aggregate V, and its loss L_vol.

The paper's volumetric reconstruction: a small 3D CNN reads the aggregate
``V (B, Cv, R, R, R)`` and predicts, per cell, the logit of the cell being occupied (DESIGN.md
section 1: the cell centre is inside the shape or the surface crosses the cell). It is trained
with binary cross-entropy against the ground-truth occupancy ``(B, R, R, R)``.
"""

from __future__ import annotations

import torch
import torch.nn.functional as F
from torch import nn

from ..ops.input_checks import as_float_mask, check_finite, check_floating, check_shape


class OccupancyHead(nn.Module):
    """Two-layer 3D CNN: ``V (B, Cv, R, R, R) -> logits (B, 1, R, R, R)``.

    A ``3x3x3`` convolution with ReLU, then a ``1x1x1`` convolution to one logit per cell.
    """

    def __init__(self, in_channels: int = 16, hidden: int = 16):
        super().__init__()
        self.net = nn.Sequential(
            nn.Conv3d(in_channels, hidden, 3, padding=1),
            nn.ReLU(inplace=True),
            nn.Conv3d(hidden, 1, 1),
        )

    def forward(self, volume: torch.Tensor) -> torch.Tensor:
        check_shape(volume, "volume", ("B", None, "R", "R", "R"))
        check_floating(volume, "volume")
        return self.net(volume.contiguous(memory_format=torch.channels_last_3d))


def occupancy_loss(logits: torch.Tensor, target: torch.Tensor,
                   pos_weight: float | None = None) -> torch.Tensor:
    """L_vol: mean binary cross-entropy of ``logits (B, 1, R, R, R)`` against ``target``.

    Args:
        logits: ``(B, 1, R, R, R)`` occupancy logits (the head's output).
        target: ``(B, R, R, R)`` or ``(B, 1, R, R, R)`` ground-truth occupancy, bool or float.
        pos_weight: optional weight of the occupied cells (they are the minority).

    Returns:
        A scalar tensor.
    """
    sizes = check_shape(logits, "logits", ("B", 1, "R", "R", "R"))
    check_floating(logits, "logits")
    if target.dim() == 4:
        target = target[:, None]
    check_shape(target, "target", ("B", 1, "R", "R", "R"), sizes)
    t = as_float_mask(target, logits)
    check_finite(t, "target")
    pw = None if pos_weight is None else torch.tensor(pos_weight, dtype=logits.dtype,
                                                       device=logits.device)
    return F.binary_cross_entropy_with_logits(logits, t, pos_weight=pw)
