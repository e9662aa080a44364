"""Looking inside a trained model: per-type probability maps and predicted coordinates.

The appendix figure of the paper shows, for input images, which symmetry type the coordinate
network believes each pixel has; :func:`plot_type_maps` draws it with the coordinate of the
most probable type as a NOCS colour next to the ground-truth NOCS.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import torch

from ._validate import check_shape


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
