"""The evaluation's primitives: voxel IoU, per-category means, batching a dataset, the
threshold chosen on the validation split, a per-category subset.

``train``, ``evaluate``, ``view_order``, ``ceiling``, the checks and the notebooks import them
from here.

>>> pred = torch.zeros(1, 2, 2, 2, dtype=torch.bool); pred[0, 0] = True
>>> round(float(iou(pred, torch.ones(1, 2, 2, 2, dtype=torch.bool))[0]), 2)
0.5
>>> per_category([1.0, 0.0, 0.5], ["car", "car", "lamp"])
{'car': 0.5, 'lamp': 0.5, 'mean': 0.5}
"""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import torch

from .input_checks import check_shape

__all__ = ["batches", "best_threshold", "choose_threshold", "iou", "occupancy_probs",
           "per_category", "subset_indices", "THRESHOLDS"]

THRESHOLDS = tuple(np.round(np.arange(0.05, 0.96, 0.05), 2).tolist())


def iou(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    """Per-object voxel IoU of bool grids ``(B, R, R, R)`` -> ``(B,)`` (1 where both are empty)."""
    sizes = check_shape(pred, "pred", ("B", "R", "R", "R"))
    check_shape(target, "target", (sizes["B"], "R", "R", "R"), sizes)
    p, t = pred.bool().flatten(1), target.bool().flatten(1)
    inter, union = (p & t).sum(1).float(), (p | t).sum(1).float()
    return torch.where(union > 0, inter / union.clamp_min(1), torch.ones_like(union))


def batches(dataset, batch_size: int, device, limit: int | None = None, indices=None):
    """Collated batches of ``dataset`` (the objects ``indices``, all by default, then at most
    ``limit``), moved to ``device``: dicts of ``(B, ...)`` tensors and lists."""
    idx = list(range(len(dataset))) if indices is None else list(indices)
    if limit is not None:
        idx = idx[:limit]
    for s in range(0, len(idx), batch_size):
        items = [dataset[i] for i in idx[s:s + batch_size]]
        batch = torch.utils.data.default_collate(items)
        yield {k: v.to(device) if isinstance(v, torch.Tensor) else v for k, v in batch.items()}


@torch.no_grad()
def occupancy_probs(model, dataset, device="cpu", batch_size: int = 8, limit=None):
    """``(probs (N, R, R, R), gt (N, R, R, R) bool, categories list)`` over a dataset."""
    model.eval()
    probs, gts, cats = [], [], []
    for batch in batches(dataset, batch_size, device, limit):
        probs.append(model.predict_occupancy(batch["rgb"], batch["mask"]).cpu())
        gts.append(batch["occupancy"].cpu())
        cats += batch["category"]
    return torch.cat(probs), torch.cat(gts), cats


def choose_threshold(model, val_set, device="cpu", thresholds=THRESHOLDS) -> tuple[float, float]:
    """The binarisation threshold with the best mean IoU on ``val_set`` (never the test split).

    Returns ``(threshold, mean IoU at it)``.
    """
    probs, gts, _ = occupancy_probs(model, val_set, device)
    return best_threshold(probs, gts, thresholds)


def best_threshold(probs: torch.Tensor, gts: torch.Tensor, thresholds=THRESHOLDS
                   ) -> tuple[float, float]:
    """The threshold of ``thresholds`` with the best mean IoU of ``probs (N, R, R, R) >= t``
    against ``gts (N, R, R, R)`` bool (the first on a tie), and that mean IoU.

    >>> g = torch.zeros(1, 2, 2, 2, dtype=torch.bool); g[0, 0] = True
    >>> p = torch.full((1, 2, 2, 2), 0.2); p[0, 0] = 0.6
    >>> best_threshold(p, g, (0.1, 0.5))
    (0.5, 1.0)
    """
    scores = [float(iou(probs >= t, gts).mean()) for t in thresholds]
    best = int(np.argmax(scores))
    return float(thresholds[best]), scores[best]


def per_category(values, categories) -> dict[str, float]:
    """Mean of ``values`` per category plus ``"mean"``: the mean over categories (the paper's
    convention: every category counts once, whatever its number of objects)."""
    groups = defaultdict(list)
    for v, c in zip(values, categories):
        groups[c].append(float(v))
    out = {c: float(np.mean(v)) for c, v in sorted(groups.items())}
    out["mean"] = float(np.mean(list(out.values())))
    return out


def subset_indices(dataset, per_category: int | None = None, limit: int | None = None) -> list:
    """Indices of ``dataset``: the first ``per_category`` objects of every category (all: None),
    then at most ``limit`` of them (in dataset order)."""
    if per_category is not None and per_category < 1:
        raise ValueError(f"per_category must be >= 1 or None, got {per_category}")
    seen: dict[str, int] = defaultdict(int)
    out = []
    for i, e in enumerate(dataset.entries):
        if per_category is None or seen[e["category"]] < per_category:
            seen[e["category"]] += 1
            out.append(i)
    return out if limit is None else out[:limit]
