"""Looking inside a trained model: per-type probability maps, coordinates and their costs.

The appendix figure of the paper shows, for input images, which symmetry type the coordinate
network believes each pixel has; :func:`plot_type_maps` draws it with the coordinate of the
most probable type as a NOCS colour next to the ground-truth NOCS.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import torch

from ._validate import check_shape
from .symmetry import coord_loss, nearest_in_closure, spurious_loss


@torch.no_grad()
def predict_types(model, rgb: torch.Tensor, mask: torch.Tensor) -> dict[str, torch.Tensor]:
    """Run f_theta on ``rgb (K, 3, H, W)``, ``mask (K, 1, H, W)`` of one object.

    Returns ``probs (K, G, H, W)``, ``coords (K, G, 3, H, W)``, ``best (K, H, W)`` (the most
    probable type per pixel, -1 on background) and ``best_coords (K, 3, H, W)`` (its
    coordinate, centred canonical).
    """
    sizes = check_shape(rgb, "rgb", ("K", 3, "H", "W"))
    check_shape(mask, "mask", ("K", 1, "H", "W"), sizes)
    model.eval()
    out = model.encoder(rgb, mask.to(rgb.dtype))
    probs, coords = out["probs"], out["coords"]
    best = probs.argmax(1)  # (K, H, W)
    idx = best[:, None, None].expand(-1, 1, 3, -1, -1)
    best_coords = torch.gather(coords, 1, idx)[:, 0]
    best = torch.where(mask[:, 0].bool(), best, torch.full_like(best, -1))
    return {"probs": probs, "coords": coords, "best": best, "best_coords": best_coords}


def type_shares(model, items, n_views: int = 4) -> dict[str, dict[str, float]]:
    """Where the probability goes: per category, the mean ``P^g`` over the foreground pixels.

    Args:
        model: a model with ``encoder`` and ``config.types`` (ours, ours_nosym).
        items: dataset items (dicts with ``rgb (K, 3, H, W)``, ``mask (K, 1, H, W)`` and
            ``category``); the first ``n_views`` views of each are used.

    Returns:
        ``{category: {type: share}}`` (the shares of one category sum to 1), plus the key
        ``"mean"``: the mean over the categories, each counting once.
    """
    types = tuple(model.config.types)
    acc: dict[str, list[torch.Tensor]] = {}
    for item in items:
        mask = item["mask"][:n_views]
        probs = predict_types(model, item["rgb"][:n_views], mask)["probs"]  # (K, G, H, W)
        fg = mask[:, 0].bool()
        if fg.any():
            acc.setdefault(item["category"], []).append(probs.permute(1, 0, 2, 3)[:, fg].mean(1))
    if not acc:
        raise ValueError("no foreground pixel in any item: nothing to measure")
    out = {c: dict(zip(types, torch.stack(v).mean(0).tolist())) for c, v in acc.items()}
    out["mean"] = {t: float(np.mean([out[c][t] for c in acc])) for t in types}
    return out


@torch.no_grad()
def type_costs(model, items, n_views: int = 4, n: int = 16) -> dict[str, dict[str, dict]]:
    """What each type's own prediction would cost: L_c and L_s per type, by built symmetry.

    For every type g the network predicts a coordinate C^g; this measures, over the foreground
    pixels, ``coord`` = L_c of C^g alone (``min_{x in g(C^g)} ||x - t||``) and ``spurious`` =
    L_s of C^g alone (``max_{x in g(C^g)} D(S, x)``), next to ``prob``, the mean ``P^g``. The
    softmax is trained towards the type with the smallest ``coord + spurious``, so this shows
    why it chose what it chose (docs/accuracy_gap.md: the symmetry trap).

    Args:
        model: a model with ``encoder`` and ``config.types`` (ours, ours_nosym).
        items: dataset items with ``rgb (K, 3, H, W)``, ``mask (K, 1, H, W)``,
            ``nocs (K, 3, H, W)``, ``distance_field (1, S, S, S)`` and ``symmetry`` (the built
            symmetry, used here for grouping only); the first ``n_views`` views are used.
        n: samples of the continuous rotation in L_s.

    Returns:
        ``{symmetry: {"coord": {type: value}, "spurious": {...}, "prob": {...}, "objects": N}}``,
        each value the mean over the group's objects of the per-object foreground mean.
    """
    types = tuple(model.config.types)
    acc: dict[str, list[torch.Tensor]] = {}
    for item in items:
        mask = item["mask"][:n_views]
        if not mask.any():
            continue
        pred = predict_types(model, item["rgb"][:n_views], mask)
        target = item["nocs"][:n_views].to(pred["coords"].dtype) - 0.5  # centred canonical
        k = mask.shape[0]
        field = item["distance_field"][None].expand(k, -1, -1, -1, -1)  # (K, 1, S, S, S)
        one = torch.ones_like(pred["probs"][:, :1])  # (K, 1, H, W): this type alone
        row = []
        for g, t in enumerate(types):
            c = pred["coords"][:, g:g + 1]  # (K, 1, 3, H, W)
            row.append([float(coord_loss(c, one, target, mask, types=(t,))),
                        float(spurious_loss(c, one, field, mask, n=n, types=(t,))),
                        float(pred["probs"][:, g][mask[:, 0].bool()].mean())])
        acc.setdefault(item["symmetry"], []).append(torch.tensor(row).T)  # (3, G)
    if not acc:
        raise ValueError("no foreground pixel in any item: nothing to measure")
    out = {}
    for sym, rows in acc.items():
        mean = torch.stack(rows).mean(0)  # (3, G)
        out[sym] = {name: dict(zip(types, mean[i].tolist()))
                    for i, name in enumerate(("coord", "spurious", "prob"))}
        out[sym]["objects"] = len(rows)
    return out


@torch.no_grad()
def axis_errors(model, items, sym: str, n_views: int = 4) -> dict[str, dict[str, list]]:
    """Which axis a type's coordinates get wrong: per category, mean ``|error|`` per axis.

    Each foreground pixel's coordinate of type ``sym`` is replaced by the point of its closure
    nearest to the truth (what L_c measures), and the absolute error of x, y and z is averaged.
    Beside it, ``zero`` is the error of predicting 0 on every axis (the mean ``|x|, |y|, |z|``
    of the truth): an axis whose error is close to ``zero`` is one the network does not know
    the sign of, e.g. the front-back axis x of a car seen from an angle where both ends look
    alike (docs/accuracy_gap.md: the symmetry trap).

    Args:
        model: a model with ``encoder`` and ``config.types`` (ours, ours_nosym).
        items: dataset items with ``rgb``, ``mask``, ``nocs`` and ``category``.
        sym: one of ``model.config.types``.

    Returns:
        ``{category: {"error": [ex, ey, ez], "zero": [|x|, |y|, |z|], "objects": N}}``, each the
        mean over the category's objects of the per-object foreground mean.
    """
    types = tuple(model.config.types)
    if sym not in types:
        raise ValueError(f"sym must be one of the model's types {types}, got {sym!r}")
    g = types.index(sym)
    acc: dict[str, list[torch.Tensor]] = {}
    for item in items:
        mask = item["mask"][:n_views]
        fg = mask[:, 0].bool()
        if not fg.any():
            continue
        pred = predict_types(model, item["rgb"][:n_views], mask)["coords"][:, g]  # (K, 3, H, W)
        target = item["nocs"][:n_views].to(pred.dtype) - 0.5
        p, t = pred.permute(0, 2, 3, 1)[fg], target.permute(0, 2, 3, 1)[fg]  # (n, 3)
        err = (nearest_in_closure(p, t, sym) - t).abs().mean(0)
        acc.setdefault(item["category"], []).append(torch.stack([err, t.abs().mean(0)]))
    if not acc:
        raise ValueError("no foreground pixel in any item: nothing to measure")
    out = {}
    for cat, rows in acc.items():
        mean = torch.stack(rows).mean(0)  # (2, 3)
        out[cat] = {"error": mean[0].tolist(), "zero": mean[1].tolist(), "objects": len(rows)}
    return out


def plot_type_maps(model, item: dict, view: int = 0, size: float = 1.6):
    """Input image, P^g for every type, the predicted coordinate and the true NOCS of one view.

    Returns ``(fig, prediction)`` where ``prediction`` is :func:`predict_types`'s dict.
    """
    pred = predict_types(model, item["rgb"], item["mask"])
    types = model.config.types
    m = item["mask"][view, 0].numpy().astype(bool)
    cols = 1 + len(types) + 2
    fig, axes = plt.subplots(1, cols, figsize=(size * cols, size * 1.15))
    axes[0].imshow(item["rgb"][view].permute(1, 2, 0).numpy())
    axes[0].set_title(f"{item['category']}\n(built {item['symmetry']})", fontsize=7)
    for g, t in enumerate(types):
        p = np.where(m, pred["probs"][view, g].numpy(), np.nan)
        axes[1 + g].imshow(p, vmin=0, vmax=1, cmap="magma")
        axes[1 + g].set_title(f"P[{t}]\nmean {np.nanmean(p):.2f}", fontsize=7)
    c = (pred["best_coords"][view].permute(1, 2, 0).numpy() + 0.5) * m[..., None]
    axes[-2].imshow(np.clip(c, 0, 1))
    axes[-2].set_title("predicted coord\n(most probable type)", fontsize=7)
    axes[-1].imshow(item["nocs"][view].permute(1, 2, 0).numpy())
    axes[-1].set_title("true NOCS", fontsize=7)
    for ax in axes:
        ax.axis("off")
    fig.tight_layout()
    return fig, pred
