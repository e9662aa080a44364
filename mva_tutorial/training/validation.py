"""The validation figures logged during training (:mod:`mva_tutorial.training.train`): the joint
stage's IoU and L1, the warm-up's per-pixel terms, on the first objects of the validation
split. The same batching and IoU as the evaluation (:mod:`mva_tutorial.ops.metrics`), so the logged
figures equal :func:`mva_tutorial.evaluation.evaluate.evaluate_model` on the same objects.
"""

from __future__ import annotations

import torch

from ..ops.metrics import batches, iou

__all__ = ["validate", "validate_warmup"]


@torch.no_grad()
def validate(model, dataset, device, n_objects: int, batch_size: int = 4) -> dict:
    """Mean voxel IoU at the model's threshold and L1 (x100) of the novel views over the first
    ``n_objects`` of ``dataset``: ``{"val_iou", "val_l1x100"}``. Leaves the model in train mode."""
    model.eval()
    ious, l1s = [], []
    for batch in batches(dataset, batch_size, device, limit=n_objects):
        out = model(batch["rgb"], batch["mask"])
        probs = torch.sigmoid(out["occupancy_logits"][:, 0])
        ious += iou(probs >= model.threshold, batch["occupancy"]).tolist()
        views = model.render(out["volume"], batch["K"], batch["novel_cam2world"])
        l1s += (100 * (views - batch["novel_rgb"]).abs().mean((1, 2, 3, 4))).tolist()
    model.train()
    return {"val_iou": sum(ious) / len(ious), "val_l1x100": sum(l1s) / len(l1s)}


@torch.no_grad()
def validate_warmup(warm, dataset, device, n_objects: int, batch_size: int = 4) -> dict:
    """Mean of the warm-up terms (e.g. L_c, L_s) over the first ``n_objects`` of ``dataset``,
    weighted by batch size: ``{"val_<term>": value}``."""
    warm.eval()
    sums: dict[str, float] = {}
    count = 0
    for batch in batches(dataset, batch_size, device, limit=n_objects):
        n = len(batch["category"])
        count += n
        for name, value in warm(batch).items():
            sums[name] = sums.get(name, 0.0) + float(value) * n
    warm.train()
    return {f"val_{name}": value / count for name, value in sums.items()}
