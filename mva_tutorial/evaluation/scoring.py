"""The metrics of one evaluation: per-object IoU and the novel views' L1 x100 / PSNR / SSIM.

:func:`batch_metrics` scores one collated batch; :func:`evaluate_model` one model over a
dataset; :func:`evaluate_methods` several models on the same objects with each number of input
views, sharing the batches. Everything here works in the current process;
:mod:`mva_tutorial.evaluation.workers` spreads :func:`evaluate_methods` over processes.
"""

from __future__ import annotations

import time
from collections import defaultdict
from collections.abc import Callable, Sequence

import numpy as np
import torch

from ..data.config import INPUT_VIEWS
from ..ops.frustum import CornerCache
from ..ops.metrics import batches, iou
from ..progress import progress_on

__all__ = ["batch_metrics", "check_compatible", "DEFAULT_VIEWS", "evaluate_methods",
           "evaluate_model", "format_means"]

DEFAULT_VIEWS = tuple(range(1, len(INPUT_VIEWS) + 1))  # 1 to 5: every input view count


def batch_metrics(model, batch: dict, image_metrics: bool, n_views: int | None = None,
                  corner_cache: CornerCache | None = None) -> dict:
    """IoU (at ``model.threshold``) and, with ``image_metrics``, L1 x100 / PSNR / SSIM of the
    novel views, for one collated batch, using its first ``n_views`` input views (all: None).

    ``batch`` holds ``rgb (B, K, 3, H, W)``, ``mask (B, K, 1, H, W)``, ``occupancy (B, R, R,
    R)``, ``K``, ``novel_cam2world`` and ``novel_rgb (B, V, 3, H, W)``, ``category`` and
    ``object_id``. Returns ``{metric: list of B floats}`` with ``category`` and ``object_id``.
    ``corner_cache``: the renderer's :class:`~mva_tutorial.ops.frustum.CornerCache`, for a
    caller that scores the same batch again (several models or view counts).
    """
    from skimage.metrics import peak_signal_noise_ratio, structural_similarity

    rgb, mask = batch["rgb"], batch["mask"]
    if n_views is not None:
        rgb, mask = rgb[:, :n_views], mask[:, :n_views]
    out = model(rgb, mask)
    probs = torch.sigmoid(out["occupancy_logits"][:, 0])
    res = defaultdict(list)
    res["iou"] += iou(probs >= model.threshold, batch["occupancy"]).tolist()
    res["category"] += list(batch["category"])
    res["object_id"] += list(batch["object_id"])
    if not image_metrics:
        return res
    views = model.render(out["volume"], batch["K"], batch["novel_cam2world"],
                         corner_cache=corner_cache).clamp(0, 1)
    gt = batch["novel_rgb"]
    res["l1x100"] += (100 * (views - gt).abs().mean((1, 2, 3, 4))).tolist()
    v, g = views.cpu().numpy(), gt.cpu().numpy()  # (B, V, 3, H, W)
    for i in range(v.shape[0]):
        res["psnr"].append(float(np.mean([peak_signal_noise_ratio(g[i, j], v[i, j],
                                                                  data_range=1.0)
                                          for j in range(v.shape[1])])))
        res["ssim"].append(float(np.mean([structural_similarity(
            g[i, j], v[i, j], channel_axis=0, data_range=1.0) for j in range(v.shape[1])])))
    return res


@torch.no_grad()
def evaluate_model(model, dataset, device="cpu", batch_size: int = 4, limit=None,
                   image_metrics: bool = True) -> dict:
    """Per-object IoU at the model's threshold and L1 x100 / PSNR / SSIM over the novel views.

    Returns a dict of lists (one entry per object) and ``category``.
    """
    model.eval()
    res = defaultdict(list)
    for batch in batches(dataset, batch_size, device, limit):
        for key, v in batch_metrics(model, batch, image_metrics).items():
            res[key] += v
    return dict(res)


def check_compatible(model, batch: dict, name: str) -> None:
    """``ValueError`` when ``model`` (called ``name``) works on another image size or grid
    resolution than ``batch`` holds."""
    c = model.config
    h, r = batch["rgb"].shape[-1], batch["occupancy"].shape[-1]
    if h != c.image_size or r != c.resolution:
        raise ValueError(f"{name}: the model works on {c.image_size}^2 images and a "
                         f"{c.resolution}^3 grid but the dataset has {h}^2 and {r}^3; evaluate "
                         "it on the dataset config it was trained on (--config)")


def format_means(name: str, n_views: int, res: dict, image_metrics: bool) -> str:
    """One progress line: ``name``'s mean metrics with ``n_views`` views over the lists in
    ``res``."""
    msg = f"  {name} views={n_views}: IoU {np.mean(res['iou']):.3f}"
    if image_metrics:
        msg += (f"  L1x100 {np.mean(res['l1x100']):.2f}  PSNR {np.mean(res['psnr']):.2f}  "
                f"SSIM {np.mean(res['ssim']):.3f}")
    return msg


@torch.no_grad()
def evaluate_methods(models: dict, dataset, views: Sequence[int] = DEFAULT_VIEWS,
                     indices=None, device="cpu", batch_size: int = 4,
                     image_metrics: bool = True, verbose: bool = True,
                     on_batch: Callable[[int], None] | None = None) -> dict:
    """Evaluate every model on the same objects with the first ``k`` input views, k in ``views``.

    ``on_batch(n)``, when given, is called after each batch with its number of objects (the
    worker processes report their progress to the parent's bar through it).

    ``dataset`` must hold at least ``max(views)`` input views per item (views ``"first"``), so
    that ``k`` views are views 0..k-1, exactly ``MVADataset(n_views=k)``. Batches are built once
    and shared by all models and view counts.

    Returns ``{method: {k: evaluate_model-style dict of per-object lists}}``.
    """
    views = sorted({int(k) for k in views})
    if not views or views[0] < 1 or views[-1] > dataset.n_views:
        raise ValueError(f"views must lie in 1..{dataset.n_views} (the dataset's n_views), "
                         f"got {views}")
    if dataset.views != "first":
        raise ValueError("evaluate_methods needs a dataset with views='first'")
    prepared = list(batches(dataset, batch_size, device, indices=indices))
    if not prepared:
        raise ValueError("no objects to evaluate (empty split or subset)")
    with torch.inference_mode():  # one corner cache: every batch's cameras' corners once
        return _evaluate_batches(models, prepared, views, image_metrics, verbose, on_batch,
                                 CornerCache())


def _evaluate_batches(models: dict, batches: list, views: list[int], image_metrics: bool,
                      verbose: bool, on_batch: Callable[[int], None] | None = None,
                      corner_cache: CornerCache | None = None) -> dict:
    """The loop of :func:`evaluate_methods` over prepared ``batches``."""
    from tqdm.auto import tqdm

    results = {}
    for name, model in models.items():
        model.eval()
        check_compatible(model, batches[0], name)
        t0 = time.time()
        results[name] = {}
        bar = tqdm(total=len(views) * len(batches), desc=f"evaluate {name}", unit="batch",
                   leave=False, disable=not progress_on(verbose))
        for k in views:
            res = defaultdict(list)
            bar.set_postfix(views=k)
            for batch in batches:
                metrics = batch_metrics(model, batch, image_metrics, k, corner_cache)
                for key, v in metrics.items():
                    res[key] += v
                bar.update()
                if on_batch is not None:
                    on_batch(len(metrics["iou"]))
            results[name][k] = dict(res)
            if verbose:
                bar.write(format_means(name, k, res, image_metrics))
        bar.close()
        if verbose:
            print(f"  {name}: {len(results[name][views[0]]['iou'])} objects in "
                  f"{time.time() - t0:.0f} s", flush=True)
    return results
