"""Small live experiments of notebooks 05 and 07, on ground-truth lifting (no learned f_theta).

With the dataset's NOCS as the "perfect" coordinate network, the splat gives the view-averaged
colours ``V_bar (3, R, R, R)`` and evidence ``W_bar`` of the surface cells seen; these are the
inputs the 3D UNet h_psi refines. Two experiments train only the later stages on them, on
the package's one loop (:class:`~mva_tutorial.training.trainer.Trainer`):

- :func:`train_refinement`: h_psi + the occupancy head learn to turn the splat into a filled
  occupancy grid (IoU far above thresholding the raw evidence);
- :func:`train_renderer`: the DeepVoxels-style renderer learns to render novel views of the
  ground-truth coloured volume (its L1 falls within a minute).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence

import torch
from torch import nn

from ..models import OccupancyHead, UNet3D, VolumeRenderer, occupancy_loss
from ..ops.coverage import EVIDENCE_EPS, ground_truth_lift
from ..ops.metrics import iou
from ..ops.splat import aggregate
from .trainer import Trainer

__all__ = ["ground_truth_volumes", "raw_splat_iou", "refined_iou", "Refiner", "train_refinement",
           "train_renderer"]


def ground_truth_volumes(items: Sequence[Mapping], n_views: int = 4,
                         use_symmetry: bool = False) -> dict[str, torch.Tensor]:
    """Stack the ground-truth-lifted inputs of several dataset items.

    Returns ``inputs (N, 4, R, R, R)`` = ``[V_bar (RGB); log(1 + W_bar)]`` (the refinement
    input, as in :class:`mva_tutorial.models.MultiViewAggregator`), ``W_bar (N, R, R, R)`` and
    ``occupancy (N, R, R, R)`` bool.
    """
    if len(items) == 0:
        raise ValueError("items is empty; pass MVADataset items")
    xs, ws, occ = [], [], []
    for item in items:
        sub = {k: (v[:n_views] if k in ("nocs", "rgb", "mask") else v) for k, v in item.items()}
        v_k, w_k = ground_truth_lift(sub, use_symmetry)
        v_bar, w_bar = aggregate(v_k[None], w_k[None])  # (1, 3, R^3), (1, 1, R^3)
        xs.append(torch.cat([v_bar, torch.log1p(w_bar)], 1)[0])
        ws.append(w_bar[0, 0])
        occ.append(torch.as_tensor(item["occupancy"]).bool())
    return {"inputs": torch.stack(xs), "W_bar": torch.stack(ws), "occupancy": torch.stack(occ)}


def raw_splat_iou(w_bar: torch.Tensor, occupancy: torch.Tensor,
                  eps: float = EVIDENCE_EPS) -> torch.Tensor:
    """IoU ``(N,)`` of the unrefined splat: a cell counts as occupied where ``W_bar > eps``."""
    return iou(w_bar > eps, occupancy)


class Refiner(nn.Module):
    """h_psi and the occupancy head alone: ``(N, Cin, R, R, R) -> logits (N, 1, R, R, R)``."""

    def __init__(self, in_channels: int = 4, channels: int = 8, widths=(8, 16)):
        super().__init__()
        self.unet3d = UNet3D(in_channels, channels, widths)
        self.head = OccupancyHead(channels, channels)

    def forward(self, x: torch.Tensor) -> torch.Tensor:
        return self.head(self.unet3d(x))


def train_refinement(inputs: torch.Tensor, occupancy: torch.Tensor, steps: int = 150,
                     batch_size: int = 4, lr: float = 3e-3, seed: int = 0):
    """Train a small :class:`Refiner` with L_vol (BCE) on ground-truth-lifted volumes.

    Returns ``(model, losses)`` with the loss of every step.
    """
    torch.manual_seed(seed)
    model = Refiner(inputs.shape[1])
    g = torch.Generator().manual_seed(seed)
    trainer = Trainer(torch.optim.Adam(model.parameters(), lr=lr))
    history = trainer.fit(lambda: torch.randint(0, len(inputs), (batch_size,), generator=g),
                          lambda idx: {"vol": occupancy_loss(model(inputs[idx]), occupancy[idx])},
                          steps, desc="train the refiner")
    return model.eval(), [h["vol"] for h in history]


@torch.no_grad()
def refined_iou(model: nn.Module, inputs: torch.Tensor, occupancy: torch.Tensor,
                threshold: float = 0.5) -> torch.Tensor:
    """IoU ``(N,)`` of a refiner's occupancy at ``threshold``."""
    return iou(torch.sigmoid(model(inputs))[:, 0] >= threshold, occupancy)


def train_renderer(volumes: torch.Tensor, K: torch.Tensor, cam2world: torch.Tensor,
                   images: torch.Tensor, steps: int = 60, views_per_step: int = 2,
                   lr: float = 3e-3, seed: int = 0, **renderer_kw):
    """Train a fresh :class:`VolumeRenderer` to render ``volumes (N, C, R, R, R)`` from the
    cameras ``K (N, 3, 3)``, ``cam2world (N, V, 4, 4)`` as ``images (N, V, 3, H, W)`` (L1).

    Returns ``(renderer, losses)``.
    """
    torch.manual_seed(seed)
    n, v = cam2world.shape[:2]
    renderer = VolumeRenderer(volumes.shape[1], images.shape[-1], **renderer_kw)
    g = torch.Generator().manual_seed(seed)

    def views() -> torch.Tensor:  # (N, views_per_step) view indices
        return torch.randint(0, v, (n, views_per_step), generator=g)

    def l1(pick: torch.Tensor) -> dict:
        cams = torch.gather(cam2world, 1, pick[..., None, None].expand(-1, -1, 4, 4))
        target = torch.stack([images[i, pick[i]] for i in range(n)])
        out = renderer(volumes, K, cams)["rgb"]  # (N, views_per_step, 3, H, W)
        return {"view": (out - target).abs().mean()}

    trainer = Trainer(torch.optim.Adam(renderer.parameters(), lr=lr))
    history = trainer.fit(views, l1, steps, desc="train the renderer")
    return renderer.eval(), [h["view"] for h in history]
