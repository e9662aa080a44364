"""Looking inside a trained model: per-type probability maps, coordinates and their costs.

The appendix figure of the paper shows, for input images, which symmetry type the coordinate
network believes each pixel has; :func:`plot_type_maps` draws it with the coordinate of the
most probable type as a NOCS colour next to the ground-truth NOCS.
"""

from __future__ import annotations

import matplotlib.pyplot as plt
import numpy as np
import torch

from ..ops.input_checks import check_shape
from ..ops.symmetry import (
    closure,
    closure_size,
    coord_loss,
    min_closure_distance,
    nearest_in_closure,
    spurious_loss,
)
from .type_report import encode_types

__all__ = ["axis_errors", "plot_single_view_lifts", "plot_sym_pred", "plot_type_maps",
           "predict_types", "single_view_lift", "type_costs", "type_shares"]


@torch.no_grad()
def predict_types(model, rgb: torch.Tensor, mask: torch.Tensor) -> dict[str, torch.Tensor]:
    """Run f_theta on ``rgb (K, 3, H, W)``, ``mask (K, 1, H, W)`` of one object.

    Returns ``probs (K, G, H, W)``, ``coords (K, G, 3, H, W)``, ``best (K, H, W)`` (the most
    probable type per pixel, -1 on background) and ``best_coords (K, 3, H, W)`` (its
    coordinate, centred canonical).
    """
    out = encode_types(model, rgb, mask)  # shapes checked there
    probs, coords = out["probs"], out["coords"]
    best = probs.argmax(1)  # (K, H, W)
    idx = best[:, None, None].expand(-1, 1, 3, -1, -1)
    best_coords = torch.gather(coords, 1, idx)[:, 0]
    best = torch.where(mask[:, 0].bool(), best, torch.full_like(best, -1))
    return {"probs": probs, "coords": coords, "best": best, "best_coords": best_coords}


def type_shares(model, items, n_views: int = 4, by: str = "category"
                ) -> dict[str, dict[str, float]]:
    """Where the probability goes: per group of objects, the mean ``P^g`` over the foreground
    pixels.

    Args:
        model: a model with ``encoder`` and ``config.types`` (ours, ours_nosym).
        items: dataset items (dicts with ``rgb (K, 3, H, W)``, ``mask (K, 1, H, W)`` and the
            key named by ``by``); the first ``n_views`` views of each are used.
        by: ``"category"`` or ``"symmetry"`` (the symmetry each object was built with, which
            the dataset records for analysis only).

    Returns:
        ``{group: {type: share}}`` (the shares of one group sum to 1), plus the key
        ``"mean"``: the mean over the groups, each counting once.
    """
    if by not in ("category", "symmetry"):
        raise ValueError(f"by must be 'category' or 'symmetry', got {by!r}")
    types = tuple(model.config.types)
    acc: dict[str, list[torch.Tensor]] = {}
    for item in items:
        mask = item["mask"][:n_views]
        probs = predict_types(model, item["rgb"][:n_views], mask)["probs"]  # (K, G, H, W)
        fg = mask[:, 0].bool()
        if fg.any():
            acc.setdefault(item[by], []).append(probs.permute(1, 0, 2, 3)[:, fg].mean(1))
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


def plot_sym_pred(model, item: dict, n_views: int = 4, size: float = 1.1):
    """The paper's appendix figure ``sym_pred`` for one object: for each of the first ``n_views``
    input images, the predicted coordinate ``C^g`` (as a NOCS colour) and its probability
    ``P^g`` of every symmetry type ``g``, then the true NOCS.

    Args:
        model: a :class:`~mva_tutorial.models.MultiViewAggregator` (``ours``, ``ours_nosym``,
            ``--types ...``).
        item: a dataset item (:class:`~mva_tutorial.data.MVADataset`): ``rgb (K, 3, H, W)``,
            ``mask (K, 1, H, W)``, ``nocs (K, 3, H, W)``, ``category``.

    Returns ``(fig, prediction)`` with :func:`predict_types`'s dict. Convention: coordinates
    are centred canonical, drawn as ``C + 0.5`` (the NOCS colours), background white.
    """
    k = min(int(n_views), item["rgb"].shape[0])
    if k < 1:
        raise ValueError(f"n_views must be >= 1, got {n_views}")
    pred = predict_types(model, item["rgb"][:k], item["mask"][:k])
    types = model.config.types
    cols = 2 + 2 * len(types)
    fig, axes = plt.subplots(k, cols, figsize=(size * cols, size * k * 1.1), squeeze=False)
    for v in range(k):
        m = item["mask"][v, 0].numpy().astype(bool)
        panels = [(item["rgb"][v].permute(1, 2, 0).numpy(), "input", None)]
        for g, t in enumerate(types):
            c = np.clip(pred["coords"][v, g].permute(1, 2, 0).numpy() + 0.5, 0, 1)
            panels.append((np.where(m[..., None], c, 1.0), f"C[{t}]", None))
            panels.append((np.where(m, pred["probs"][v, g].numpy(), np.nan),
                           f"P[{t}]", "magma"))
        panels.append((np.where(m[..., None], item["nocs"][v].permute(1, 2, 0).numpy(), 1.0),
                       "true NOCS", None))
        for ax, (img, title, cmap) in zip(axes[v], panels):
            ax.imshow(img, cmap=cmap, vmin=0, vmax=1)
            if v == 0:
                ax.set_title(title, fontsize=6)
            ax.axis("off")
    fig.suptitle(f"{item['category']}: per-type coordinates and probabilities", fontsize=8)
    fig.tight_layout()
    return fig, pred


@torch.no_grad()
def single_view_lift(model, rgb: torch.Tensor, mask: torch.Tensor,
                     nocs: torch.Tensor | None = None, n: int = 12) -> dict:
    """The canonical points one view is lifted to: for every foreground pixel, the predicted
    coordinate of its most probable type (ours, ours_nosym) or the unprojection of its
    predicted depth through the predicted camera (DnP), and the closure the splat spreads it
    over (eq. 3).

    Args:
        rgb: ``(3, H, W)`` one image in ``[0, 1]``; mask: ``(1, H, W)``.
        nocs: optional ``(3, H, W)`` true NOCS (in ``[0, 1]``) of the view.
        n: points sampled on the circle of ``rot_cont_z``.

    Returns a dict: ``points (N, 3)`` centred canonical, N the foreground pixels; ``type (N,)``
    the index of each point's type in ``types``; ``closure (N, M, 3)`` (M = 1 for identity;
    for a pixel whose type has fewer than M closure points, the extra rows repeat the point);
    with ``nocs``, ``error (N,)`` the distance from the truth to the nearest closure point
    (what L_c measures). ``TypeError`` for a model without per-pixel coordinates (3D-R2N2).
    """
    sizes = check_shape(rgb, "rgb", (3, "H", "W"))
    check_shape(mask, "mask", (1, "H", "W"), sizes)
    model.eval()
    out = model(rgb[None, None], mask[None, None])
    if "coords" not in out:
        raise TypeError(f"{type(model).__name__} lifts no pixels to canonical coordinates "
                        "(3D-R2N2 aggregates implicitly); pass ours, ours_nosym or dnp")
    types = tuple(getattr(model, "types", None) or model.config.types)
    coords, probs = out["coords"][0, 0], out["probs"][0, 0]  # (G, 3, H, W), (G, H, W)
    m = mask[0].bool()
    best = probs.argmax(0)[m]  # (N,)
    pts = coords.permute(2, 3, 0, 1)[m]  # (N, G, 3)
    points = pts[torch.arange(len(best)), best]  # (N, 3)
    size = max(closure_size(t, n) for t in types)
    ring = points[:, None].repeat(1, size, 1)  # (N, M, 3)
    truth = None if nocs is None else nocs.permute(1, 2, 0)[m] - 0.5
    error = None if truth is None else torch.zeros(len(points))
    for g, t in enumerate(types):
        sel = best == g
        if sel.any():
            c = closure(points[sel], t, n)  # (N_g, M_g, 3)
            ring[sel, : c.shape[1]] = c
            if truth is not None:
                error[sel] = min_closure_distance(points[sel], truth[sel], t)
    return {"points": points, "type": best, "types": types, "closure": ring, "error": error}


def plot_single_view_lifts(models: dict, item: dict, view: int = 0, size: float = 2.4,
                           max_points: int = 600):
    """One input view lifted by each model of ``models`` (name -> model), beside the true NOCS
    of the same pixels, as 3D point clouds coloured by the true NOCS: each predicted point
    with its closure (what the splat receives), titled with the mean closure error (L_c's
    distance) and the types the pixels chose. Returns the figure."""
    from ..viz import plot_points_3d, set_axes_equal

    rgb, mask, nocs = item["rgb"][view], item["mask"][view], item["nocs"][view]
    m = mask[0].bool()
    truth = nocs.permute(1, 2, 0)[m] - 0.5  # (N, 3) centred
    colors = np.clip(truth.numpy() + 0.5, 0, 1)
    keep = np.random.default_rng(0).permutation(len(truth))[:max_points]
    lifts = {n: single_view_lift(mod, rgb, mask, nocs) for n, mod in models.items()}
    fig = plt.figure(figsize=(size * (len(lifts) + 2), size))
    ax0 = fig.add_subplot(1, len(lifts) + 2, 1)
    ax0.imshow(rgb.permute(1, 2, 0).numpy())
    ax0.set_title(f"input ({item['category']})", fontsize=8)
    ax0.axis("off")
    panels = [("ground truth (NOCS)", truth[keep][:, None], "")] + [
        (name, lift["closure"][keep], _type_summary(lift)) for name, lift in lifts.items()]
    for i, (name, pts, note) in enumerate(panels):
        ax = fig.add_subplot(1, len(lifts) + 2, i + 2, projection="3d")
        mm = pts.shape[1]
        plot_points_3d(ax, pts.reshape(-1, 3).numpy(), colors=np.repeat(colors[keep], mm, 0),
                       size=2.0 if mm == 1 else 0.6, alpha=0.6 if mm == 1 else 0.25)
        set_axes_equal(ax)
        ax.view_init(elev=20, azim=35)
        ax.set_title(name + note, fontsize=7)
    fig.tight_layout()
    return fig


def _type_summary(lift: dict) -> str:
    share = np.bincount(lift["type"].numpy(), minlength=len(lift["types"])) / len(lift["type"])
    top = int(share.argmax())
    return (f"\nclosure error {float(lift['error'].mean()):.3f}, "
            f"{share[top]:.0%} {lift['types'][top]}")

