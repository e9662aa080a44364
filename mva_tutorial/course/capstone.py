"""The whole model trained end to end with the student's own pieces (notebook 09).

:func:`train_whole_model` trains a fresh tiny :class:`~mva_tutorial.models.MultiViewAggregator`
on the joint objective, with two plug-in points: ``lift_fn`` replaces
:func:`~mva_tutorial.ops.splat.lift` (eqs. 3-4) inside the model's own forward pass
(``model(rgb, mask, lift_fn=...)``) and ``loss_fn`` replaces :func:`joint_objective`, the
package's joint objective (:func:`~mva_tutorial.models.methods.joint_terms`, the terms
training computes) with its weighted sum. :func:`occupancy_iou` scores a model on held-out
objects with the threshold chosen on validation. Nothing is written to disk.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from ..models.methods import build_model, joint_terms, loss_weights
from ..ops.metrics import THRESHOLDS, best_threshold, iou
from ..ops.splat import lift
from ..ops.symmetry import TYPES
from ..training.trainer import Trainer

__all__ = ["joint_objective", "JOINT_TERMS", "occupancy_iou", "occupancy_probs",
           "train_whole_model"]

JOINT_TERMS = ("coord", "spurious", "vol", "view")
"""The four terms of the joint objective, in the order of the paper."""

LossFn = Callable[[dict, torch.Tensor, dict, dict], dict]


def joint_objective(out: dict, views: torch.Tensor, batch: dict, weights: dict,
                    types=TYPES, n_cont: int = 16) -> dict:
    """The four terms of :func:`~mva_tutorial.models.methods.joint_terms` (what training
    computes) and ``total``, their sum weighted by ``weights``.

    ``out`` holds f_theta's ``coords (B, K, G, 3, H, W)`` and ``probs (B, K, G, H, W)`` and
    ``occupancy_logits (B, 1, R, R, R)``; ``views (B, V, 3, H, W)`` are the rendered novel
    views; ``batch`` is a collated batch of the dataset."""
    terms = joint_terms(out, views, batch, types, n_cont)
    terms["total"] = sum(float(weights[t]) * terms[t] for t in JOINT_TERMS)
    return terms


def _batch(items: list[dict], idx: list[int]) -> dict:
    return torch.utils.data.default_collate([items[i] for i in idx])


@torch.no_grad()
def occupancy_probs(model, items: list[dict], lift_fn: Callable = lift) -> torch.Tensor:
    """Occupancy probabilities ``(N, R, R, R)`` of the model for the ``N`` dataset items."""
    model.eval()
    probs = []
    for i in range(0, len(items), 4):
        batch = _batch(items, list(range(i, min(i + 4, len(items)))))
        out = model(batch["rgb"], batch["mask"], lift_fn=lift_fn)
        probs.append(torch.sigmoid(out["occupancy_logits"][:, 0]))
    return torch.cat(probs)


def occupancy_iou(model, val_items: list[dict], test_items: list[dict],
                  lift_fn: Callable = lift) -> tuple[float, float]:
    """``(threshold, mean test IoU)``: the threshold of :data:`~mva_tutorial.ops.metrics.THRESHOLDS`
    with the best mean IoU on ``val_items``, and the mean IoU on ``test_items`` at it."""
    vp, tp = occupancy_probs(model, val_items, lift_fn), occupancy_probs(model, test_items,
                                                                         lift_fn)
    vg = torch.stack([it["occupancy"] for it in val_items])
    tg = torch.stack([it["occupancy"] for it in test_items])
    best, _ = best_threshold(vp, vg, THRESHOLDS)
    return best, float(iou(tp >= best, tg).mean())


def train_whole_model(train_items: list[dict], steps: int = 60, lift_fn: Callable = lift,
                      loss_fn: LossFn = joint_objective, batch_size: int = 4,
                      lr: float = 3e-3, seed: int = 0, weights: dict | None = None,
                      model=None):
    """Train a tiny model of ``ours`` end to end on ``train_items`` (dataset items).

    Each step draws ``batch_size`` objects, runs the model with ``lift_fn``, renders
    the novel views and minimises ``loss_fn(out, views, batch, weights)["total"]`` with Adam.

    Returns:
        ``(model, history)``: history is a list of dicts, one per step, with the float value of
        every term ``loss_fn`` returned.
    """
    torch.manual_seed(seed)
    if model is None:
        model = build_model("ours", "tiny")
    weights = loss_weights("ours", weights)
    g = torch.Generator().manual_seed(seed)

    def objective(batch: dict) -> dict:
        out = model(batch["rgb"], batch["mask"], lift_fn=lift_fn)
        views = model.render(out["volume"], batch["K"], batch["novel_cam2world"])
        return loss_fn(out, views, batch, weights)

    model.train()
    trainer = Trainer(torch.optim.Adam(model.parameters(), lr=lr), minimise="total")
    history = trainer.fit(
        lambda: _batch(train_items,
                       torch.randperm(len(train_items), generator=g)[:batch_size].tolist()),
        objective, steps, desc="train the whole model")
    return model.eval(), history
