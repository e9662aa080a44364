"""Every model on the objects of one split: :func:`evaluate_split`, the measurement of
:func:`mva_tutorial.evaluation.evaluate.reproduce_tables` (the metrics with each number of views, in
this process or in worker processes, and the view-order test) as an
:class:`~mva_tutorial.evaluation.results.EvaluationResults`.
"""

from __future__ import annotations

import os
from collections.abc import Sequence

from ..data import NOVEL_VIEWS, MVADataset
from ..ops.metrics import subset_indices
from .results import EvaluationResults
from .scoring import DEFAULT_VIEWS, evaluate_methods
from .view_order import order_sensitivity
from .workers import evaluate_methods_parallel

__all__ = ["evaluate_split"]


def evaluate_split(models: dict, methods: Sequence[str] | None = None,
                   views: Sequence[int] = DEFAULT_VIEWS, split: str = "test",
                   config: str = "small", device: str = "cpu", per_category: int | None = None,
                   limit: int | None = None, order_per_category: int = 2, n_orders: int = 3,
                   workers: int = 1, verbose: bool = True,
                   root: str | os.PathLike | None = None) -> EvaluationResults:
    """Evaluate ``models`` (``{method: model}``) on ``split`` of the ``config`` dataset.

    Args:
        methods: the table rows (default: the keys of ``models``).
        views: the numbers of input views (the first ``k`` views of every object).
        per_category, limit: a subset (the first ``per_category`` objects of each category,
            then at most ``limit``); default the whole split.
        order_per_category: objects per category of the view-order test (0: skip it), with
            ``n_orders`` random orders of 4 views
            (:func:`~mva_tutorial.evaluation.view_order.order_sensitivity`).
        workers: processes that share the objects (1: this process;
            :func:`~mva_tutorial.evaluation.workers.evaluate_methods_parallel`).
        root: a built dataset's folder (a ShapeNet tree's renders,
            :func:`mva_tutorial.data.sources.prepare_data`); default: the procedural
            ``config`` dataset of the cache, built if missing.

    Returns the :class:`EvaluationResults` (``missing`` and ``checkpoints`` left empty).
    """
    views = sorted({int(k) for k in views})
    n_novel = len(NOVEL_VIEWS)
    dataset = MVADataset(split, n_views=max(views), n_novel=n_novel, config=config, root=root,
                         build=root is None)
    idx = subset_indices(dataset, per_category, limit)
    if not models:
        metrics = {}
    elif workers > 1:
        metrics = evaluate_methods_parallel(models, (split, max(views), n_novel, config, root),
                                            views, idx, device, workers=workers, verbose=verbose)
    else:
        metrics = evaluate_methods(models, dataset, views, idx, device, verbose=verbose)
    order = {}
    if order_per_category > 0 and models:
        o_idx = subset_indices(dataset, order_per_category, limit)
        for m, model in models.items():
            order[m] = order_sensitivity(model, dataset, min(4, dataset.n_views), n_orders,
                                         o_idx, device)
            if verbose:
                print(f"  {m} view order: mean |dIoU| {order[m]['mean_abs']:.2e}, max "
                      f"{order[m]['max_abs']:.2e} ({order[m]['objects']} objects x "
                      f"{order[m]['orders']} orders)", flush=True)
    return EvaluationResults(metrics, list(methods if methods is not None else models), views,
                             split, config, len(idx), len(dataset),
                             subset=per_category is not None or limit is not None, order=order)
