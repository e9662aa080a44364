"""Does f_theta infer each object's symmetry? The committed costs of the types against the
shares the network gives them.

The paper's section 3.1 trains f_theta's probabilities ``P^g`` with a loss that is *linear* in
them: ``sum_g P^g c_g`` per pixel, ``c_g`` the distance term of L_c (equation 1) plus, through
L_s (equation 2), the spurious-point term of type g. Its minimum puts all the probability on
the cheapest type. So a trained network can be audited: commit each type in turn (``P^g = 1``
for that type, the network's own coordinates ``C^g``), measure what the objective would cost,
and see whether the probability went to the cheapest type.

Per object (its first ``n_views`` validation views) and type g this measures the *committed
cost* ``L_c(C^g) + w_s L_s(C^g)`` (``w_s`` the checkpoint's own weight of L_s) and the *share*,
the mean ``P^g`` over the foreground pixels. Three figures summarise it:

- **agreement**: categories whose largest-share type is their cheapest committed type (both
  from the category's mean over its objects);
- **distinct**: how many different largest-share types the categories use (1 means that the
  network predicts one type for everything: no inference);
- **mean regret**: the mean over objects of ``sum_g share_g cost_g - min_g cost_g``, what the
  object pays for not committing to its own cheapest type (0 when it does).

Command line (``python -m mva_tutorial types`` is the same)::

    python -m mva_tutorial types data_small/checkpoints/ours.pt [--split val] [--json]

The dataset is the checkpoint's own (the preset it was trained with); the test split is never
the default, so nothing here is tuned on it.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from collections.abc import Iterable, Sequence

import torch

from ..ops.input_checks import check_shape
from ..ops.symmetry import coord_loss, spurious_loss
from ..user_errors import run_command

__all__ = ["checkpoint_spurious_weight", "committed_costs", "cont_share_by_radius", "encode_types",
           "format_report", "plot_share_history", "plot_type_rows", "report_checkpoint",
           "share_history", "TypeReport"]


@torch.no_grad()
def encode_types(model, rgb: torch.Tensor, mask: torch.Tensor) -> dict[str, torch.Tensor]:
    """f_theta of ``model`` (in eval mode) on one object's ``rgb (K, 3, H, W)`` and
    ``mask (K, 1, H, W)``: ``{"coords": (K, G, 3, H, W), "probs": (K, G, H, W)}``."""
    sizes = check_shape(rgb, "rgb", ("K", 3, "H", "W"))
    check_shape(mask, "mask", ("K", 1, "H", "W"), sizes)
    model.eval()
    out = model.encoder(rgb, mask.to(rgb.dtype))
    return {"coords": out["coords"], "probs": out["probs"]}


@dataclasses.dataclass
class TypeReport:
    """The audit of one model on one split (:func:`type_report`).

    ``types`` the G types in the network's order; ``categories`` maps a category to
    ``{"objects": N, "cost": {type: mean committed cost}, "share": {type: mean share},
    "cheapest": type, "largest": type}``; ``regret`` maps each object id to its regret.
    """

    types: tuple[str, ...]
    spurious_weight: float
    categories: dict[str, dict]
    regret: dict[str, float]

    @property
    def agreement(self) -> int:
        """Categories whose largest-share type is their cheapest committed type."""
        return sum(c["cheapest"] == c["largest"] for c in self.categories.values())

    @property
    def distinct(self) -> int:
        """The number of different largest-share types over the categories."""
        return len({c["largest"] for c in self.categories.values()})

    @property
    def mean_regret(self) -> float:
        """Mean over the objects of ``sum_g share_g cost_g - min_g cost_g``."""
        return sum(self.regret.values()) / len(self.regret)

    def summary(self) -> dict:
        """The three figures and the sizes: a JSON-ready dict."""
        return {"agreement": self.agreement, "categories": len(self.categories),
                "distinct": self.distinct, "mean_regret": self.mean_regret,
                "objects": len(self.regret), "spurious_weight": self.spurious_weight}

    def to_dict(self) -> dict:
        return {"types": list(self.types), **self.summary(), "per_category": self.categories,
                "regret": self.regret}


@torch.no_grad()
def committed_costs(model, item: dict, n_views: int = 4, spurious_weight: float = 1.0,
                    n: int = 16) -> dict[str, torch.Tensor]:
    """One object's committed costs and shares.

    Args:
        model: a model with ``encoder`` and ``config.types`` (``ours``, ``ours_nosym``, ...).
        item: a dataset item with ``rgb (K, 3, H, W)``, ``mask (K, 1, H, W)``,
            ``nocs (K, 3, H, W)`` in ``[0, 1]`` and ``distance_field (1, S, S, S)``; its first
            ``n_views`` views are used.
        spurious_weight: ``w_s``, the weight of L_s in the cost.
        n: samples of the continuous rotation in L_s.

    Returns:
        ``{"coord": (G,), "spurious": (G,), "cost": (G,), "share": (G,)}`` (float64): L_c and
        L_s of each type's coordinates committed (``P^g = 1``), ``cost = coord + w_s *
        spurious`` and the mean ``P^g`` over the foreground pixels of all the views.

    ``ValueError`` when the views have no foreground pixel.
    """
    mask = item["mask"][:n_views]
    fg = mask[:, 0].bool()
    if not fg.any():
        raise ValueError(f"object {item.get('object_id', '?')} has no foreground pixel in its "
                         f"first {n_views} views: nothing to measure")
    pred = encode_types(model, item["rgb"][:n_views], mask)
    types = tuple(model.config.types)
    target = item["nocs"][:n_views].to(pred["coords"].dtype) - 0.5  # centred canonical
    k = mask.shape[0]
    field = item["distance_field"][None].expand(k, -1, -1, -1, -1)  # (K, 1, S, S, S)
    one = torch.ones_like(pred["probs"][:, :1])  # (K, 1, H, W): the type committed
    coord, spur = [], []
    for g, t in enumerate(types):
        c = pred["coords"][:, g:g + 1]  # (K, 1, 3, H, W)
        coord.append(float(coord_loss(c, one, target, mask, types=(t,))))
        spur.append(float(spurious_loss(c, one, field, mask, n=n, types=(t,))))
    coord_t, spur_t = torch.tensor(coord, dtype=torch.float64), torch.tensor(
        spur, dtype=torch.float64)
    share = pred["probs"].permute(1, 0, 2, 3)[:, fg].double().mean(1)  # (G,)
    return {"coord": coord_t, "spurious": spur_t, "cost": coord_t + spurious_weight * spur_t,
            "share": share}


def type_report(model, items: Iterable[dict], n_views: int = 4, spurious_weight: float = 1.0,
                n: int = 16) -> TypeReport:
    """Audit ``model`` on ``items`` (dataset items with ``category`` and ``object_id``; see
    :func:`committed_costs`): per category the mean committed cost and share of every type,
    its cheapest and its largest-share type; per object the regret."""
    types = tuple(model.config.types)
    per_cat: dict[str, list[dict]] = {}
    regret: dict[str, float] = {}
    for item in items:
        r = committed_costs(model, item, n_views, spurious_weight, n)
        per_cat.setdefault(item["category"], []).append(r)
        regret[str(item["object_id"])] = float((r["share"] * r["cost"]).sum() - r["cost"].min())
    if not per_cat:
        raise ValueError("no objects to measure")
    cats = {}
    for cat in sorted(per_cat):
        rows = per_cat[cat]
        cost = torch.stack([r["cost"] for r in rows]).mean(0)
        share = torch.stack([r["share"] for r in rows]).mean(0)
        cats[cat] = {"objects": len(rows), "cost": dict(zip(types, cost.tolist())),
                     "share": dict(zip(types, share.tolist())),
                     "cheapest": types[int(cost.argmin())], "largest": types[int(share.argmax())]}
    return TypeReport(types, float(spurious_weight), cats, regret)


def checkpoint_spurious_weight(ckpt: dict) -> float:
    """``w_s`` a checkpoint was trained with (its ``train_config`` weights), 1 by default."""
    weights = (ckpt.get("train_config") or {}).get("weights") or {}
    return float(weights.get("spurious", 1.0))


def format_report(report: TypeReport) -> str:
    """The report as the text the command prints: one row a category, then the figures."""
    short = {"identity": "ident", "reflect_y": "refl_y", "rot2_z": "rot2", "rot4_z": "rot4",
             "rot_cont_z": "circle", "reflect_xy": "refl_xy"}
    names = [short.get(t, t) for t in report.types]
    head = (f"{'category':<11}" + "".join(f"{n:>8}" for n in names) + "   "
            + "".join(f"{n:>8}" for n in names) + f"  {'cheapest':>9} {'largest':>9}")
    lines = [f"committed cost L_c + {report.spurious_weight:g} L_s (left) and mean share "
             "(right) of each type", head]
    for cat, c in report.categories.items():
        mark = "" if c["cheapest"] == c["largest"] else "  *"
        lines.append(f"{cat:<11}" + "".join(f"{c['cost'][t]:8.3f}" for t in report.types)
                     + "   " + "".join(f"{c['share'][t]:8.3f}" for t in report.types)
                     + f"  {short.get(c['cheapest'], c['cheapest']):>9}"
                     + f" {short.get(c['largest'], c['largest']):>9}{mark}")
    s = report.summary()
    lines.append(f"agreement {s['agreement']} of {s['categories']} categories  "
                 f"distinct {s['distinct']}  mean regret {s['mean_regret']:.4f}  "
                 f"({s['objects']} objects)")
    return "\n".join(lines)


def report_checkpoint(path, split: str = "val", n_views: int = 4) -> TypeReport:
    """:func:`type_report` of the checkpoint at ``path`` on ``split`` of its own dataset."""
    from ..data import MVADataset
    from ..models.pretrained import load_checkpoint
    from ..training.run_config import dataset_config

    model, ckpt = load_checkpoint(path)
    if not hasattr(model, "encoder") or not hasattr(model.config, "types"):
        raise ValueError(f"{path} holds a {ckpt['method']} model, which predicts no symmetry "
                         "types; pass ours, ours_nosym or ours_cont")
    config = (ckpt.get("train_config") or {}).get("config", "reduced")
    ds = MVADataset(split, n_views, 0, config=dataset_config(config))
    return type_report(model, (ds[i] for i in range(len(ds))), n_views,
                       checkpoint_spurious_weight(ckpt))


def plot_type_rows(model, item: dict, n_views: int = 4, size: float = 1.0):
    """The paper's per-type figure (its appendix, ``sym_pred``) for one object: one row a type,
    the predicted coordinates ``C^g`` of every input view as NOCS colours on the left and their
    probabilities ``P^g`` on the right; the first row holds the input images and the true NOCS.

    Args:
        model: a model with ``encoder`` and ``config.types``.
        item: a dataset item: ``rgb (K, 3, H, W)``, ``mask (K, 1, H, W)``,
            ``nocs (K, 3, H, W)``, ``category``; its first ``n_views`` views are drawn.

    Returns ``(fig, shares)``, ``shares`` the mean ``P^g`` over the drawn foreground pixels
    (``{type: share}``), also printed in the row labels.

    Convention: coordinates are centred canonical, drawn as ``C + 0.5`` (the NOCS colours);
    background white; probabilities on ``[0, 1]`` (magma).
    """
    import matplotlib.pyplot as plt
    import numpy as np

    k = min(int(n_views), item["rgb"].shape[0])
    if k < 1:
        raise ValueError(f"n_views must be >= 1, got {n_views}")
    mask = item["mask"][:k]
    pred = encode_types(model, item["rgb"][:k], mask)
    types = tuple(model.config.types)
    fg = mask[:, 0].bool()
    shares = pred["probs"].permute(1, 0, 2, 3)[:, fg].mean(1).tolist() if fg.any() else [0] * len(
        types)
    fig, axes = plt.subplots(1 + len(types), 2 * k, figsize=(size * 2 * k, size * (1 + len(types))),
                             squeeze=False)
    for v in range(k):
        m = fg[v].numpy()
        axes[0, v].imshow(item["rgb"][v].permute(1, 2, 0).numpy())
        axes[0, k + v].imshow(np.where(m[..., None], item["nocs"][v].permute(1, 2, 0).numpy(), 1))
        for g in range(len(types)):
            c = np.clip(pred["coords"][v, g].permute(1, 2, 0).numpy() + 0.5, 0, 1)
            axes[1 + g, v].imshow(np.where(m[..., None], c, 1.0))
            axes[1 + g, k + v].imshow(np.where(m, pred["probs"][v, g].numpy(), np.nan),
                                      cmap="magma", vmin=0, vmax=1)
    for ax in axes.flat:
        ax.set_xticks([])
        ax.set_yticks([])
    axes[0, 0].set_ylabel("inputs", fontsize=7)
    axes[0, k].set_ylabel("true NOCS", fontsize=7)
    for g, t in enumerate(types):
        axes[1 + g, 0].set_ylabel(f"{t}\nshare {shares[g]:.2f}", fontsize=7)
    axes[0, 0].set_title("coordinates C^g", fontsize=7, loc="left")
    axes[0, k].set_title("probabilities P^g", fontsize=7, loc="left")
    fig.suptitle(f"{item['category']}: one row a symmetry type", fontsize=8)
    fig.tight_layout()
    return fig, dict(zip(types, shares))


@torch.no_grad()
def cont_share_by_radius(model, items: Iterable[dict], n_views: int = 4, bins: int = 8,
                         sym: str = "rot_cont_z") -> dict[str, list]:
    """The probability of ``sym`` (the continuous rotation) against the distance from the z
    axis: every foreground pixel's ``P^sym`` binned by ``sqrt(x^2 + y^2)`` of its true centred
    coordinate (0 on the axis, about 0.7 at a corner of the cube).

    Returns ``{"radius": bin centres, "share": mean P per bin (NaN where empty), "pixels":
    counts per bin}``, lists of length ``bins`` over ``[0, sqrt(0.5)]``. The paper's appendix
    reports the continuous type near the objects' centres: the share falls with the radius.
    """
    types = tuple(model.config.types)
    if sym not in types:
        raise ValueError(f"sym must be one of the model's types {types}, got {sym!r}")
    g = types.index(sym)
    edges = torch.linspace(0.0, 0.5 ** 0.5, bins + 1, dtype=torch.float64)
    sums = torch.zeros(bins, dtype=torch.float64)
    counts = torch.zeros(bins, dtype=torch.float64)
    for item in items:
        mask = item["mask"][:n_views]
        fg = mask[:, 0].bool()
        if not fg.any():
            continue
        p = encode_types(model, item["rgb"][:n_views], mask)["probs"][:, g][fg].double()
        t = item["nocs"][:n_views].permute(0, 2, 3, 1)[fg].double() - 0.5  # (n, 3)
        idx = torch.bucketize(t[:, :2].norm(dim=1), edges[1:-1])  # (n,) in 0..bins-1
        sums += torch.bincount(idx, p, minlength=bins)
        counts += torch.bincount(idx, minlength=bins).double()
    share = torch.where(counts > 0, sums / counts.clamp_min(1), torch.full_like(sums, float("nan")))
    return {"radius": ((edges[1:] + edges[:-1]) / 2).tolist(), "share": share.tolist(),
            "pixels": counts.long().tolist()}


def share_history(log_path) -> dict:
    """The network's mean type shares over the warm-up steps of a training log (the
    ``type_shares`` of its warm-up records, :mod:`mva_tutorial.training.train`).

    Returns ``{"steps": [...], "shares": {type: [...]}, "compete": step or None}``, ``compete``
    the step at which the type schedule zeroed the probability head (its ``types_compete``
    event); ``ValueError`` for a log without type shares.
    """
    from pathlib import Path

    steps, shares, compete = [], {}, None
    for line in Path(log_path).read_text(encoding="utf-8").splitlines():
        rec = json.loads(line)
        if rec.get("event") == "types_compete":
            compete = rec["step"]
        if "type_shares" in rec:
            steps.append(rec["step"])
            for t, v in rec["type_shares"].items():
                shares.setdefault(t, []).append(v)
    if not steps:
        raise ValueError(f"{log_path} has no type shares: a warm-up of ours logs them")
    return {"steps": steps, "shares": shares, "compete": compete}


def plot_share_history(histories: dict, size: float = 3.2):
    """One panel a run (``name -> share_history(...)``): each type's mean share over the
    warm-up steps, the step where the types start to compete marked. Returns the figure."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(histories), figsize=(size * 1.4 * len(histories), size),
                             squeeze=False, sharey=True)
    for ax, (name, h) in zip(axes[0], histories.items()):
        for t, v in h["shares"].items():
            ax.plot(h["steps"], v, label=t)
        if h["compete"] is not None:
            ax.axvline(h["compete"], color="k", ls=":", lw=1)
            ax.text(h["compete"], 0.97, " types compete", fontsize=7, va="top")
        ax.set_title(name, fontsize=9)
        ax.set_xlabel("warm-up step")
        ax.set_ylim(0, 1)
    axes[0, 0].set_ylabel("mean P^g over the object pixels")
    axes[0, -1].legend(fontsize=7)
    fig.tight_layout()
    return fig


def main(argv: Sequence[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="mva-tutorial",
                                description=__doc__.split("\n\n")[0],
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    sub = p.add_subparsers(dest="command", required=True)
    t = sub.add_parser("types", help="committed cost and share of every type, per category")
    t.add_argument("checkpoint", help="a checkpoint of ours, ours_nosym or ours_cont")
    t.add_argument("--split", default="val", choices=["train", "val", "test"],
                   help="the objects to measure (default val)")
    t.add_argument("--views", type=int, default=4, help="input views per object (default 4)")
    t.add_argument("--json", action="store_true", help="print the report as JSON")
    args = p.parse_args(argv)

    def job() -> int:
        report = report_checkpoint(args.checkpoint, args.split, args.views)
        print(json.dumps(report.to_dict(), indent=1) if args.json else format_report(report))
        return 0

    return run_command("mva-tutorial types", job)
