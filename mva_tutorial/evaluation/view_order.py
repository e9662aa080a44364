"""Does the order of the input views matter? The view-order test of the evaluation.

A model that averages its views in a canonical frame (ours, ours_nosym, DnP) must give the same
prediction for any order of the same views, up to float rounding; a recurrent one (3D-R2N2)
need not. :func:`order_sensitivity` measures it, and ``python -m mva_tutorial evaluate`` writes
it to ``order_sensitivity.csv``.
"""

from __future__ import annotations

import math

import torch

from ..ops.metrics import batches, iou

__all__ = ["order_sensitivity", "view_orders"]


def view_orders(n_views: int, n_orders: int, seed: int = 0) -> list[list[int]]:
    """``n_orders`` distinct random orders of ``range(n_views)``, none the original one
    (fewer when fewer exist: with 2 views there is one)."""
    g = torch.Generator().manual_seed(seed)
    ident = list(range(n_views))
    possible = math.factorial(n_views) - 1
    out: list[list[int]] = []
    while len(out) < min(n_orders, possible):
        p = torch.randperm(n_views, generator=g).tolist()
        if p != ident and p not in out:
            out.append(p)
    return out


@torch.no_grad()
def order_sensitivity(model, dataset, n_views: int = 4, n_orders: int = 3, indices=None,
                      device="cpu", batch_size: int = 4, seed: int = 0) -> dict:
    """How much the IoU of each object moves when its input views come in another order.

    The same ``n_views`` views (views 0..n_views-1) of every object are fed in the original
    order and in ``n_orders`` random permutations (:func:`view_orders`). A view-averaging model
    (ours) gives the same prediction up to float rounding; a recurrent one (3D-R2N2) does not.

    Returns ``mean_abs`` and ``max_abs`` of ``|IoU(order) - IoU(original)|`` over objects and
    orders, ``mean_prob_change`` (mean absolute change of the occupancy probabilities),
    ``objects``, ``orders`` and the per-object ``iou`` in the original order.
    """
    if dataset.n_views < n_views:
        raise ValueError(f"the dataset has {dataset.n_views} views per item, need {n_views}")
    model.eval()
    orders = view_orders(n_views, n_orders, seed)
    diffs, prob_diffs, base_iou = [], [], []
    for batch in batches(dataset, batch_size, device, indices=indices):
        rgb, mask = batch["rgb"][:, :n_views], batch["mask"][:, :n_views]
        p0 = model.predict_occupancy(rgb, mask)
        i0 = iou(p0 >= model.threshold, batch["occupancy"])
        base_iou += i0.tolist()
        for order in orders:
            p = model.predict_occupancy(rgb[:, order], mask[:, order])
            diffs.append((iou(p >= model.threshold, batch["occupancy"]) - i0).abs())
            prob_diffs.append((p - p0).abs().flatten(1).mean(1))
    d = torch.cat(diffs) if diffs else torch.zeros(1)
    pd = torch.cat(prob_diffs) if prob_diffs else torch.zeros(1)
    return {"mean_abs": float(d.mean()), "max_abs": float(d.max()),
            "mean_prob_change": float(pd.mean()), "objects": len(base_iou),
            "orders": len(orders), "iou": base_iou}
