"""The whole model trained end to end with the student's own pieces (notebook 09).

:func:`train_whole_model` trains a fresh tiny :class:`~mva_tutorial.models.MultiViewAggregator`
on the joint objective, with two plug-in points: ``lift_fn`` replaces
:func:`~mva_tutorial.ops.splat.lift` (eqs. 3-4) inside the forward pass and ``loss_fn`` replaces
the package's joint objective. :func:`forward` is the model's forward pass with that lift;
:func:`occupancy_iou` scores a model on held-out objects. Nothing is written to disk.
"""

from __future__ import annotations

from collections.abc import Callable

import torch

from ..models import occupancy_loss
from ..models.methods import build_model, loss_weights
from ..ops.metrics import THRESHOLDS, iou
from ..ops.splat import aggregate, lift
from ..ops.symmetry import TYPES, coord_loss, spurious_loss

JOINT_TERMS = ("coord", "spurious", "vol", "view")
"""The four terms of the joint objective, in the order of the paper."""

LossFn = Callable[[dict, torch.Tensor, dict, dict], dict]


def forward(model, rgb: torch.Tensor, mask: torch.Tensor, lift_fn: Callable = lift) -> dict:
    """``model(rgb, mask)`` with ``lift_fn`` in place of :func:`splat.lift`.

    Args:
        model: a :class:`~mva_tutorial.models.MultiViewAggregator`.
        rgb: ``(B, K, 3, H, W)`` images; mask: ``(B, K, 1, H, W)`` foreground.
        lift_fn: ``(coords, probs, feats, masks, R, n_cont, types) -> (V_k, W_k)``.

    Returns:
        The model's dict: ``coords (B, K, G, 3, H, W)``, ``probs (B, K, G, H, W)``,
        ``feats``, ``V_bar``, ``W_bar``, ``volume (B, Cv, R, R, R)`` and
        ``occupancy_logits (B, 1, R, R, R)``. Coordinates and probabilities are detached
        before the splat when ``model.config.detach_coords`` (the default).
    """
    c = model.config
    b, k, _, h, w = rgb.shape
    m = mask.to(rgb.dtype)
    out = model.encoder(rgb.reshape(b * k, 3, h, w), m.reshape(b * k, 1, h, w))  # f_theta
    feats = out["feats"].reshape(b, k, -1, h, w)
    coords = out["coords"].reshape(b, k, -1, 3, h, w)
    probs = out["probs"].reshape(b, k, -1, h, w)
    c_s, p_s = (coords.detach(), probs.detach()) if c.detach_coords else (coords, probs)
    v_k, w_k = lift_fn(c_s, p_s, feats, m, c.resolution, c.n_cont, tuple(c.types))
    v_bar, w_bar = aggregate(v_k, w_k)
    volume = model.unet3d(torch.cat([v_bar, torch.log1p(w_bar)], dim=1))
    return {"coords": coords, "probs": probs, "feats": feats, "V_bar": v_bar, "W_bar": w_bar,
            "volume": volume, "occupancy_logits": model.occupancy_head(volume)}


def joint_objective(out: dict, views: torch.Tensor, batch: dict, weights: dict,
                    types=TYPES, n_cont: int = 16) -> dict:
    """The four terms and their weighted sum, as :class:`methods.TrainingLoss` computes them.

    ``out`` holds f_theta's ``coords (B, K, G, 3, H, W)`` and ``probs (B, K, G, H, W)`` and
    ``occupancy_logits (B, 1, R, R, R)``; ``views (B, V, 3, H, W)`` are the rendered novel
    views; ``batch`` is a collated batch of the dataset."""
    k = batch["rgb"].shape[1]
    coords, probs = out["coords"].flatten(0, 1), out["probs"].flatten(0, 1)
    mask = batch["mask"].flatten(0, 1)
    target = batch["nocs"].flatten(0, 1) - 0.5
    field = batch["distance_field"].repeat_interleave(k, dim=0)
    terms = {"coord": coord_loss(coords, probs, target, mask, types=types,
                                 min_coord_weight=1.0 / len(types)),
             "spurious": spurious_loss(coords, probs, field, mask, n=n_cont, types=types),
             "vol": occupancy_loss(out["occupancy_logits"], batch["occupancy"]),
             "view": (views - batch["novel_rgb"]).abs().mean()}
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
        out = forward(model, batch["rgb"], batch["mask"], lift_fn)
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
    scores = [float(iou(vp >= t, vg).mean()) for t in THRESHOLDS]
    best = float(THRESHOLDS[max(range(len(scores)), key=scores.__getitem__)])
    return best, float(iou(tp >= best, tg).mean())


def train_whole_model(train_items: list[dict], steps: int = 60, lift_fn: Callable = lift,
                      loss_fn: LossFn = joint_objective, batch_size: int = 4,
                      lr: float = 3e-3, seed: int = 0, weights: dict | None = None,
                      model=None):
    """Train a tiny model of ``ours`` end to end on ``train_items`` (dataset items).

    Each step draws ``batch_size`` objects, runs :func:`forward` with ``lift_fn``, renders
    the novel views and minimises ``loss_fn(out, views, batch, weights)["total"]`` with Adam.

    Returns:
        ``(model, history)``: history is a list of dicts, one per step, with the float value of
        every term ``loss_fn`` returned.
    """
    torch.manual_seed(seed)
    if model is None:
        model = build_model("ours", "tiny")
    weights = loss_weights("ours", weights)
    opt = torch.optim.Adam(model.parameters(), lr=lr)
    g = torch.Generator().manual_seed(seed)
    history = []
    model.train()
    for _ in range(steps):
        idx = torch.randperm(len(train_items), generator=g)[:batch_size].tolist()
        batch = _batch(train_items, idx)
        out = forward(model, batch["rgb"], batch["mask"], lift_fn)
        views = model.render(out["volume"], batch["K"], batch["novel_cam2world"])
        terms = loss_fn(out, views, batch, weights)
        opt.zero_grad()
        terms["total"].backward()
        opt.step()
        history.append({k: float(v.detach()) for k, v in terms.items()})
    return model.eval(), history
