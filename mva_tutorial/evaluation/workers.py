"""The evaluation on both CPU cores: the objects split between worker processes.

Two OpenMP threads on two cores shared with anything else run the evaluation several times
slower than one (every parallel region ends in a barrier that waits for a descheduled
thread), so :func:`mva_tutorial.evaluation.evaluate.reproduce_tables` evaluates with one thread. To
use the second core anyway, :func:`evaluate_methods_parallel` splits the objects into
``workers`` contiguous parts whose boundaries fall on batch boundaries, evaluates each part
in its own process (one thread each, spawned, so no OpenMP state is forked) and concatenates
the per-object lists in the original order. The workers start with glibc's huge-page tunable
(:func:`mva_tutorial.evaluation.allocator.large_pages_for_children`), which spares them most of the
page faults of their large, short-lived tensors. Every batch is the one the serial evaluation
would build, evaluated by the same code with one thread, so the per-object numbers are those
of the serial run.
"""

from __future__ import annotations

import multiprocessing
import time
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor

import torch

from ..data import MVADataset
from ..progress import progress_on
from .allocator import large_pages_for_children
from .scoring import evaluate_methods, format_means

__all__ = ["evaluate_methods_parallel", "split_batches"]


def split_batches(indices: Sequence[int], batch_size: int, parts: int) -> list[list[int]]:
    """``indices`` cut into at most ``parts`` contiguous runs of whole batches (the last batch
    may be short), as even as possible; empty runs are dropped.

    >>> split_batches(range(10), 4, 2)
    [[0, 1, 2, 3, 4, 5, 6, 7], [8, 9]]
    >>> split_batches([], 4, 2)
    []
    """
    idx = list(indices)
    n_batches = -(-len(idx) // batch_size)
    parts = max(1, min(parts, n_batches))
    out, start = [], 0
    for p in range(parts):
        n = n_batches // parts + (p < n_batches % parts)
        out.append(idx[start * batch_size:(start + n) * batch_size])
        start += n
    return [o for o in out if o]


_PROGRESS = None  # in a worker: the queue its finished objects are reported on


def _init_worker(queue) -> None:
    global _PROGRESS
    _PROGRESS = queue


def _evaluate_part(models: dict, dataset_args: tuple, views, indices, device, batch_size,
                   image_metrics) -> dict:
    torch.set_num_threads(1)
    split, n_views, n_novel, config, *rest = dataset_args
    root = rest[0] if rest else None
    dataset = MVADataset(split, n_views=n_views, n_novel=n_novel, config=config, root=root,
                         build=False)
    report = _PROGRESS.put if _PROGRESS is not None else None
    return evaluate_methods(models, dataset, views, indices, device, batch_size, image_metrics,
                            verbose=False, on_batch=report)


def _gather(futures, queue, bar, total: int) -> list:
    """The futures' results in order, advancing ``bar`` by the objects the workers report
    (``total`` in all). A worker's reports travel on their own queue, behind its result: once
    every future is done the rest of the reports are waited for (up to 10 s each), so the bar
    ends at ``total``."""
    import queue as queue_mod
    from concurrent.futures import FIRST_EXCEPTION, wait

    seen = 0
    pending = set(futures)
    while pending:
        _, pending = wait(pending, timeout=0.5, return_when=FIRST_EXCEPTION)
        if any(f.done() and f.exception() is not None for f in futures):
            break
        seen += _drain(queue, bar)
    seen += _drain(queue, bar)
    failed = any(f.exception() is not None for f in futures if f.done())
    while not failed and seen < total:
        try:
            n = queue.get(timeout=10)
        except queue_mod.Empty:
            break
        bar.update(n)
        seen += n
    return [f.result() for f in futures]  # the first error, raised here


def _drain(queue, bar) -> int:
    """Advance ``bar`` by every report already on ``queue``; the objects counted."""
    import queue as queue_mod

    seen = 0
    while True:
        try:
            n = queue.get_nowait()
        except queue_mod.Empty:
            return seen
        bar.update(n)
        seen += n


def evaluate_methods_parallel(models: dict, dataset_args: tuple, views: Sequence[int],
                              indices: Sequence[int], device="cpu", batch_size: int = 4,
                              image_metrics: bool = True, workers: int = 2,
                              verbose: bool = True) -> dict:
    """:func:`~mva_tutorial.evaluation.scoring.evaluate_methods` over ``workers`` processes.

    Args:
        dataset_args: ``(split, n_views, n_novel, config)`` or ``(..., root)`` of the
            :class:`~mva_tutorial.data.MVADataset` (each worker opens it; the dataset must be
            built).
        indices: the objects, in order; the other arguments as ``evaluate_methods``.

    Returns the same ``{method: {k: {metric: per-object list}}}``, objects in ``indices``
    order.
    """
    from tqdm.auto import tqdm

    views = sorted({int(k) for k in views})
    parts = split_batches(indices, batch_size, workers)
    t0 = time.time()
    ctx = multiprocessing.get_context("spawn")
    queue = ctx.Queue()
    total = len(models) * len(views) * len(indices)
    bar = tqdm(total=total, unit="object",
               desc=f"evaluate {len(models)} methods x {len(views)} view counts", leave=False,
               disable=not progress_on(verbose))
    try:
        with large_pages_for_children(), ProcessPoolExecutor(
                len(parts), mp_context=ctx, initializer=_init_worker,
                initargs=(queue,)) as pool:
            futures = [pool.submit(_evaluate_part, models, tuple(dataset_args), views, p,
                                   device, batch_size, image_metrics) for p in parts]
            pieces = _gather(futures, queue, bar, total)
    finally:
        bar.close()
    results: dict = {}
    for name in models:
        results[name] = {}
        for k in views:
            merged: dict = {}
            for piece in pieces:
                for key, v in piece[name][k].items():
                    merged.setdefault(key, []).extend(v)
            results[name][k] = merged
            if verbose:
                print(format_means(name, k, merged, image_metrics), flush=True)
    if verbose:
        print(f"  {len(models)} methods x {len(indices)} objects in {time.time() - t0:.0f} s "
              f"({len(parts)} worker processes, 1 thread each)", flush=True)
    return results
