"""How far can the 3D stage go on a given lifting? ``python -m mva_tutorial ceiling``.

The full model is f_theta (lifting) followed by h_psi and the occupancy head (refinement).
To see which half limits the voxel IoU, this module trains the *same* refinement (a fresh
:class:`~mva_tutorial.models.UNet3D` of the model's widths and the occupancy head, L_vol
only) on fixed, pre-computed inputs ``[V_bar; log(1 + W_bar)]`` from different liftings of the
same objects:

- ``ground truth``: the dataset's NOCS as coordinates, RGB as features (notebook 05);
- ``ground truth + noise``: the same with Gaussian noise on every coordinate, which shows how
  the ceiling falls with the coordinate error (reported as the mean Euclidean error);
- ``ground truth, closure of g``: exact coordinates, but every pixel splatted over its whole
  closure under one type g, as a network that puts all its probability on g does: what the
  symmetrisation itself costs (the circle's closure loses the azimuth, the two mirrors'
  closure only which end is the front and which side is left);
- ``learned``: a trained model's own lifting (its coordinates, probabilities and features), as
  predicted or with all the probability forced onto one symmetry type.

The refinement is trained on the training split and scored on the validation split (never the
test split), at the thresholds :data:`THRESHOLDS`; docs/accuracy_gap.md quotes the table.

Convention: inputs are ``(N, C, R, R, R)`` volumes indexed ``[n, c, i, j, k]`` = (x, y, z), as
in DESIGN.md section 1; coordinates are centred canonical ones in ``[-0.5, 0.5]``.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Mapping, Sequence
from pathlib import Path

import torch

from ..models import occupancy_loss
from ..ops.metrics import iou
from ..ops.splat import aggregate, lift
from ..ops.symmetry import closure_size
from ..progress import progress_on
from ..training.live_training import Refiner, ground_truth_volumes

__all__ = ["closure_ground_truth_volumes", "fit_refiner", "model_volumes",
           "noisy_ground_truth_volumes", "threshold_ious", "THRESHOLDS"]

THRESHOLDS = (0.3, 0.35, 0.4, 0.5)


def _stack(v_bar: torch.Tensor, w_bar: torch.Tensor) -> torch.Tensor:
    """``[V_bar; log(1 + W_bar)]``: the input h_psi reads in the full model."""
    return torch.cat([v_bar, torch.log1p(w_bar)], dim=1)


def _check_items(items: Sequence[Mapping]) -> None:
    if len(items) == 0:
        raise ValueError("items is empty; pass MVADataset items")
    missing = {"rgb", "mask", "nocs", "occupancy", "symmetry"} - set(items[0])
    if missing:
        raise ValueError(f"items lack {sorted(missing)}; pass MVADataset items")


def noisy_ground_truth_volumes(items: Sequence[Mapping], noise: float = 0.0, n_views: int = 4,
                               seed: int = 0) -> dict[str, torch.Tensor]:
    """Ground-truth lifting (NOCS coordinates, RGB features) with coordinate noise.

    Args:
        items: dataset items with ``rgb (K, 3, H, W)``, ``mask (K, 1, H, W)``,
            ``nocs (K, 3, H, W)``, ``occupancy (R, R, R)`` and ``symmetry``; the first
            ``n_views`` views are used.
        noise: standard deviation of the Gaussian noise added to each coordinate component
            (the result is clamped to the unit cube); 0 gives notebook 05's lifting exactly
            (:func:`~mva_tutorial.training.live_training.ground_truth_volumes`, which lifts the
            noisy NOCS).
        seed: seed of the noise.

    Returns:
        ``inputs (N, 4, R, R, R)``, ``occupancy (N, R, R, R)`` bool and ``coord_error``, the
        mean Euclidean distance of the lifted foreground coordinates from the true ones.
    """
    _check_items(items)
    if not math.isfinite(noise) or noise < 0:
        raise ValueError(f"noise must be a finite standard deviation >= 0, got {noise}")
    g = torch.Generator().manual_seed(seed)
    noisy, err_sum, err_n = [], 0.0, 0
    for item in items:
        nocs, mask = item["nocs"][:n_views].float(), item["mask"][:n_views]
        shifted = (nocs + noise * torch.randn(nocs.shape, generator=g)).clamp(0.0, 1.0)
        fg = mask[:, 0].bool()
        err_sum += float((shifted - nocs).norm(dim=1)[fg].sum())
        err_n += int(fg.sum())
        noisy.append({**item, "nocs": shifted, "rgb": item["rgb"][:n_views], "mask": mask})
    vols = ground_truth_volumes(noisy, n_views=n_views)
    return {"inputs": vols["inputs"], "occupancy": vols["occupancy"],
            "coord_error": err_sum / max(1, err_n)}


@torch.no_grad()
def closure_ground_truth_volumes(items: Sequence[Mapping], sym: str,
                                 n_views: int = 4) -> dict[str, torch.Tensor]:
    """Ground-truth lifting with every pixel splatted over its closure under type ``sym``.

    Args:
        items: dataset items with ``rgb (K, 3, H, W)``, ``mask (K, 1, H, W)``,
            ``nocs (K, 3, H, W)`` and ``occupancy (R, R, R)``; the first ``n_views`` views.
        sym: a symmetry type (:data:`~mva_tutorial.ops.symmetry.KNOWN_TYPES`); ``"identity"``
            gives :func:`noisy_ground_truth_volumes` without noise.

    Returns:
        ``inputs (N, 4, R, R, R)`` = ``[V_bar (RGB); log(1 + W_bar)]`` and ``occupancy
        (N, R, R, R)`` bool.

    Convention: notebook 05's symmetric ground-truth lifting
    (:func:`~mva_tutorial.training.live_training.ground_truth_volumes` with ``use_symmetry``), every
    item given the type ``sym`` instead of the one it was built with.
    """
    _check_items(items)
    closure_size(sym)  # raises on an unknown type
    vols = ground_truth_volumes([{**item, "symmetry": sym} for item in items], n_views=n_views,
                                use_symmetry=True)
    return {"inputs": vols["inputs"], "occupancy": vols["occupancy"]}


@torch.no_grad()
def model_volumes(model, items: Sequence[Mapping], n_views: int = 4,
                  force_type: str | None = None, batch_size: int = 8) -> dict[str, torch.Tensor]:
    """A trained model's own lifting: ``[V_bar; log(1 + W_bar)]`` of ``items``.

    Args:
        model: a :class:`~mva_tutorial.models.MultiViewAggregator` (ours, ours_nosym).
        items: dataset items with ``rgb``, ``mask`` and ``occupancy``.
        force_type: None (the model's probabilities) or one of ``model.config.types``: every
            foreground pixel lifts with probability 1 on that type's coordinate and closure.

    Returns:
        ``inputs (N, Cf + 1, R, R, R)`` and ``occupancy (N, R, R, R)`` bool.
    """
    _check_items(items)
    c = model.config
    if force_type is not None and force_type not in c.types:
        raise ValueError(f"force_type must be one of the model's types {c.types}, got "
                         f"{force_type!r}")
    model.eval()
    xs, occ = [], []
    for s in range(0, len(items), batch_size):
        chunk = items[s:s + batch_size]
        rgb = torch.stack([it["rgb"][:n_views] for it in chunk]).float()  # (B, K, 3, H, W)
        mask = torch.stack([it["mask"][:n_views] for it in chunk]).to(rgb.dtype)
        out = model(rgb, mask)
        if force_type is None:
            xs.append(_stack(out["V_bar"], out["W_bar"]))
        else:
            probs = torch.zeros_like(out["probs"])  # (B, K, G, H, W)
            probs[:, :, c.types.index(force_type)] = 1.0
            v_k, w_k = lift(out["coords"], probs, out["feats"], mask, c.resolution,
                            n_cont=c.n_cont, types=c.types)
            xs.append(_stack(*aggregate(v_k, w_k)))
        occ += [torch.as_tensor(it["occupancy"]).bool() for it in chunk]
    return {"inputs": torch.cat(xs), "occupancy": torch.stack(occ)}


@torch.no_grad()
def threshold_ious(refiner, inputs: torch.Tensor, occupancy: torch.Tensor,
                   thresholds: Sequence[float] = THRESHOLDS,
                   batch_size: int = 8) -> dict[float, float]:
    """Mean IoU of ``refiner`` on ``inputs (N, C, R, R, R)`` at each threshold."""
    refiner.eval()
    p = torch.cat([torch.sigmoid(refiner(inputs[s:s + batch_size]))[:, 0]
                   for s in range(0, len(inputs), batch_size)])
    refiner.train()
    return {float(t): float(iou(p >= t, occupancy).mean()) for t in thresholds}


def fit_refiner(inputs: torch.Tensor, occupancy: torch.Tensor, steps: int = 2000,
                val: tuple[torch.Tensor, torch.Tensor] | None = None, eval_every: int = 500,
                widths: Sequence[int] = (16, 32, 64), channels: int = 16, lr: float = 1e-3,
                batch_size: int = 4, seed: int = 0, progress: bool = False):
    """Train a fresh :class:`~mva_tutorial.training.live_training.Refiner` (h_psi + occupancy head)
    on ``inputs (N, C, R, R, R)`` -> ``occupancy (N, R, R, R)`` with L_vol, Adam and the cosine
    decay of ``train`` (to 10 %).

    Returns ``(refiner, history)``: ``history`` holds ``{"step", "iou": {threshold: IoU}}``
    on ``val = (inputs, occupancy)`` every ``eval_every`` steps and at the end (empty without
    ``val``).
    """
    from tqdm.auto import tqdm

    from ..training.schedules import cosine_schedule
    from ..training.trainer import Trainer

    if inputs.ndim != 5 or occupancy.shape != (inputs.shape[0], *inputs.shape[2:]):
        raise ValueError(f"need inputs (N, C, R, R, R) and occupancy (N, R, R, R), got "
                         f"{tuple(inputs.shape)} and {tuple(occupancy.shape)}")
    if steps < 1:
        raise ValueError(f"steps must be >= 1, got {steps}")
    torch.manual_seed(seed)
    refiner = Refiner(inputs.shape[1], channels, tuple(widths))
    opt = torch.optim.Adam(refiner.parameters(), lr=lr)
    trainer = Trainer(opt, torch.optim.lr_scheduler.LambdaLR(opt, cosine_schedule(steps)))
    g = torch.Generator().manual_seed(seed)
    history = []

    def validate(loss, terms) -> None:
        step = trainer.steps_done
        if val is not None and (step % eval_every == 0 or step == steps):
            history.append({"step": step, "iou": threshold_ious(refiner, *val)})

    with tqdm(total=steps, desc="refiner", disable=not progress_on(progress)) as bar:
        trainer.fit(lambda: torch.randint(0, len(inputs), (batch_size,), generator=g),
                    lambda idx: {"vol": occupancy_loss(refiner(inputs[idx]), occupancy[idx])},
                    steps, record=False, bar=bar,
                    after_step=validate)
    return refiner.eval(), history


def _liftings(model_name: str) -> list[tuple[str, dict]]:
    """The conditions of the table: (label, how to build its volumes)."""
    rows = [("ground truth", {"noise": 0.0})]
    rows += [(f"ground truth + noise sd {s:g}", {"noise": s}) for s in (0.03, 0.06, 0.09)]
    rows += [(f"ground truth, closure of {t}", {"closure": t})
             for t in ("reflect_xy", "rot_cont_z")]
    rows += [(f"{model_name}, as predicted", {"model": None})]
    rows += [(f"{model_name}, all on {t}", {"model": t}) for t in ("reflect_y", "identity")]
    return rows


def _row_volumes(how: dict, model, train_items: list, val_items: list,
                 views: int) -> tuple[dict, dict, str]:
    """``(train volumes, validation volumes, the coordinate error's cell)`` of one row of
    :func:`_liftings`: a ground-truth closure, noisy ground truth or the model's lifting."""
    if "closure" in how:
        return (closure_ground_truth_volumes(train_items, how["closure"], views),
                closure_ground_truth_volumes(val_items, how["closure"], views),
                "0 (symmetrised)")
    if "noise" in how:
        va = noisy_ground_truth_volumes(val_items, how["noise"], views, seed=1)
        return (noisy_ground_truth_volumes(train_items, how["noise"], views, seed=0), va,
                f"{va['coord_error']:.3f}")
    return (model_volumes(model, train_items, views, how["model"]),
            model_volumes(model, val_items, views, how["model"]), "learned")


def main(argv=None) -> int:
    from .. import data
    from ..models.pretrained import load_checkpoint, load_pretrained

    p = argparse.ArgumentParser(prog="python -m mva_tutorial ceiling", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--model", default="ours", help="shipped checkpoint whose lifting to test")
    p.add_argument("--checkpoint", default=None,
                   help="a checkpoint file to test instead (e.g. a train --types run)")
    p.add_argument("--steps", type=int, default=2000)
    p.add_argument("--views", type=int, default=4)
    p.add_argument("--out", default=None, help="write the results as JSON lines here")
    p.add_argument("--only", default=None,
                   help="run only the rows whose label contains this text (e.g. 'closure')")
    args = p.parse_args(argv)
    rows = [r for r in _liftings(args.model) if args.only is None or args.only in r[0]]
    if not rows:
        p.error(f"--only {args.only!r} matches no row; the rows are: "
                + "; ".join(label for label, _ in _liftings(args.model)))
    torch.set_num_threads(min(2, torch.get_num_threads()))
    model = (load_pretrained(args.model) if args.checkpoint is None
             else load_checkpoint(args.checkpoint)[0]).float()
    train_set = data.MVADataset("train", args.views, 0, config="small")
    val_set = data.MVADataset("val", args.views, 0, config="small")
    train_items = [train_set[i] for i in range(len(train_set))]
    val_items = [val_set[i] for i in range(len(val_set))]
    out = Path(args.out) if args.out else None
    if out is not None:
        out.parent.mkdir(parents=True, exist_ok=True)
        tmp = out.with_suffix(out.suffix + ".part")
        tmp.write_text("")
    widths = model.config.unet3d_widths
    print(f"| lifting | coordinate error | best val IoU (threshold) | IoU at {THRESHOLDS} |")
    print("|---|---|---|---|")
    for label, how in rows:
        t0 = time.time()
        tr, va, err = _row_volumes(how, model, train_items, val_items, args.views)
        _, hist = fit_refiner(tr["inputs"], tr["occupancy"], args.steps,
                              val=(va["inputs"], va["occupancy"]), widths=widths,
                              channels=model.config.volume_channels)
        final = hist[-1]["iou"]
        best = max(final, key=final.get)
        print(f"| {label} | {err} | {final[best]:.3f} ({best:g}) | "
              + " ".join(f"{final[t]:.3f}" for t in THRESHOLDS) + " |", flush=True)
        if out is not None:
            with open(tmp, "a") as f:
                f.write(json.dumps({"lifting": label, "coord_error": err, "history": hist,
                                    "steps": args.steps, "views": args.views,
                                    "seconds": time.time() - t0}) + "\n")
    if out is not None:
        tmp.replace(out)  # nothing half written under the final name
    return 0


if __name__ == "__main__":
    sys.exit(main())
