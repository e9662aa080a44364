"""Evaluation: voxel IoU at a validation-chosen threshold, novel-view L1, PSNR and SSIM.

    python -m mva_tutorial evaluate --methods ours,ours_nosym,dnp,r2n2 --views 1,2,3,4,5 \\
        --split test --out results/

Every method is evaluated at the binarisation threshold it chose on the **validation** split
(stored in its checkpoint by ``train``; the paper reports each method at its best threshold,
and choosing it on test would tune on the test data). L1 is the mean absolute error (x100, as
the paper) of the 5 rendered novel views; PSNR and SSIM come from scikit-image. Writes
``iou.csv``, ``l1.csv``, ``psnr.csv``, ``ssim.csv`` (``method,views,category,<metric>``, 13
categories and ``mean``), ``order_sensitivity.csv`` (the same objects with shuffled view
orders), ``tables.md`` (the paper's Tables 1 and 2 with its own numbers beside ours, the means
against the number of views) and ``iou_vs_views.png``, ``l1_vs_views.png`` (the paper's
Figure 4). A method without a checkpoint is skipped with one line saying how to train it; its
table rows show ``-``. ``--checkpoints DIR`` and ``--config tiny`` evaluate other checkpoints
on the data of another preset (the tests do; ``--config`` names the presets of
``python -m mva_tutorial train``: ``reduced``, its alias ``small``, and ``tiny``);
``--per-category N`` / ``--limit N`` a subset.

This module is the job: it loads (or retrains) the checkpoints, runs the measurement of
:mod:`mva_tutorial.evaluation` and writes its results; the metric functions the notebooks use
(:func:`evaluate_model`, :func:`evaluate_methods`, :func:`iou`, ...) are importable from here.
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from collections.abc import Sequence
from pathlib import Path

import torch

# the metrics notebooks 05, 06 and 08 use from here (they live in metrics):
from ..data.sources import parse_data, prepare_data
from ..models.methods import method_spec
from ..models.pretrained import check_device, load_checkpoint, train_command
from ..paths import checkpoint_dir
from ..progress import add_quiet_argument
from ..training.run_config import TrainConfig, dataset_config, preset, preset_names
from ..training.run_records import run_records
from ..user_errors import run_command
from . import DEFAULT_VIEWS, evaluate_split, write_results

__all__ = ["DEFAULT_METHODS", "load_models", "main", "reproduce_tables"]

DEFAULT_METHODS = ("ours", "ours_nosym", "ours_cont", "dnp", "r2n2")



def load_models(methods: Sequence[str] = DEFAULT_METHODS, checkpoints=None, device="cpu",
                verbose: bool = True) -> tuple[dict, list[str]]:
    """Load ``<checkpoints>/<method>.pt`` for every method that has one.

    A missing checkpoint is skipped with one printed line saying how to train it, never an
    error. Returns ``(models, missing)``; ``checkpoints`` defaults to ``data_small/checkpoints``.
    """
    folder = Path(checkpoints) if checkpoints is not None else checkpoint_dir()
    default = folder.resolve() == checkpoint_dir().resolve()
    shown = "data_small/checkpoints" if default else str(folder)
    models, missing = {}, []
    for m in methods:
        method_spec(m)  # ValueError for an unknown method
        path = folder / f"{m}.pt"
        if not path.exists():
            missing.append(m)
            if verbose:
                print(f"{m}: no shipped checkpoint (train it with: {train_command(m, shown)})")
            continue
        models[m] = load_checkpoint(path, device)[0]
    return models, missing


def _train_all(methods: Sequence[str], folder: Path, run_config: str, device: str) -> None:
    """Retrain every method of ``methods`` at the preset ``run_config`` into ``folder``."""
    from ..training import train as T  # imported only when the job retrains

    run = preset(run_config)
    for m in methods:
        warm, joint = run.steps_of(m)
        warm = warm if method_spec(m).warmup_class is not None else 0  # 3D-R2N2 has none
        print(f"training {m} ({run.name}: {warm} warm-up and {joint} joint steps) into "
              f"{folder}", flush=True)
        T.train(TrainConfig.from_preset(run, method=m), folder, device,
                overwrite=True)  # --train asks to retrain every method


def reproduce_tables(out_dir="results", train: bool = False,
                     methods: Sequence[str] = DEFAULT_METHODS,
                     views: Sequence[int] = DEFAULT_VIEWS, limit: int | None = None,
                     checkpoints=None, config: str = "small", split: str = "test",
                     device: str = "cpu", per_category: int | None = None,
                     order_per_category: int = 2, n_orders: int = 3,
                     train_config: str = "reduced", threads: int | None = 1,
                     verbose: bool = True, workers: int = 2, data: str = "procedural") -> dict:
    """The evaluation of ``python -m mva_tutorial reproduce``: every method with a checkpoint in
    ``checkpoints`` on ``split`` with each number of views, written to ``out_dir``.

    Args:
        config: the preset (``reduced``, ``small``, ``tiny``) or dataset whose data is
            evaluated.
        train: first retrain every method (``train.train`` at ``train_config``) into
            ``checkpoints``.
        limit, per_category: evaluate a subset (the first ``per_category`` objects of each
            category, then at most ``limit``); default the whole split.
        order_per_category: objects per category of the view-order test (0: skip it), with
            ``n_orders`` random orders of 4 views
            (:func:`~mva_tutorial.evaluation.view_order.order_sensitivity`).
        threads: torch CPU threads for the evaluation (restored afterwards; None: leave them).
            One by default: on a shared 2-core machine two threads oversubscribe the cores and
            run the evaluation several times slower.
        workers: processes that share the objects on the CPU (one thread each; 1: in this
            process), :mod:`mva_tutorial.evaluation.workers`. Two by default: both cores, with the
            same per-object numbers as one process.
        data: ``procedural`` (default) or ``shapenet:PATH[:SYNSETS]``
            (:mod:`mva_tutorial.data.sources`): the objects evaluated, at ``config``'s size.

    Returns the JSON-serialisable summary of
    :meth:`~mva_tutorial.evaluation.results.EvaluationResults.summary`: ``evaluated``,
    ``missing``, ``objects``, ``mean_iou`` / ``mean_l1x100`` (``{method: {views: value}}``),
    ``order_sensitivity``, ``files``, ``seconds``, ...
    """
    t0 = time.time()
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    dataset = dataset_config(config).name  # a preset name or alias means its dataset
    folder = Path(checkpoints) if checkpoints is not None else checkpoint_dir()
    if train:
        _train_all(methods, folder, train_config, device)
    models, missing = load_models(methods, folder, device, verbose)
    root = None if parse_data(data).kind == "procedural" else prepare_data(data, dataset)
    before = torch.get_num_threads()
    if threads is not None:
        torch.set_num_threads(threads)
    try:
        results = evaluate_split(models, methods, views, split, dataset, device, per_category,
                                 limit, order_per_category, n_orders,
                                 workers=workers if device == "cpu" else 1, verbose=verbose,
                                 root=root)
    finally:
        torch.set_num_threads(before)
    results.missing, results.checkpoints = list(missing), folder
    results.training = run_records(folder, [m for m in methods if m in models])
    files = write_results(out, results, verbose)
    return results.summary(files, round(time.time() - t0, 1))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m mva_tutorial evaluate", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--methods", default=",".join(DEFAULT_METHODS))
    p.add_argument("--views", default=",".join(map(str, DEFAULT_VIEWS)))
    p.add_argument("--split", default="test", choices=["val", "test"])
    p.add_argument("--out", default="results")
    p.add_argument("--device", default="cpu")
    p.add_argument("--checkpoints", default=None, help="default: data_small/checkpoints")
    p.add_argument("--config", default="reduced", choices=preset_names(),
                   help="the preset whose dataset is evaluated: reduced (default; its alias "
                        "small) or tiny, as in python -m mva_tutorial train --config")
    p.add_argument("--data", default="procedural",
                   help="the objects: procedural (default) or shapenet:PATH[:SYNSETS] "
                        "(mva_tutorial.data.sources), at --config's image size and grid")
    p.add_argument("--limit", type=int, default=None, help="at most this many objects")
    p.add_argument("--per-category", type=int, default=None,
                   help="only the first N objects of each category")
    p.add_argument("--orders", type=int, default=3, help="random view orders per object")
    p.add_argument("--order-per-category", type=int, default=2,
                   help="objects per category of the view-order test (0: skip)")
    p.add_argument("--threads", type=int, default=1, help="torch CPU threads (default 1)")
    add_quiet_argument(p)
    args = p.parse_args(argv)
    try:
        views = [int(v) for v in args.views.split(",")]
    except ValueError:
        p.error(f"--views must be comma-separated ints, got {args.views!r}")
    if not views or any(not 1 <= k <= max(DEFAULT_VIEWS) for k in views):
        p.error(f"--views must lie in 1..{max(DEFAULT_VIEWS)} (the input views of a dataset "
                f"item), got {views}")
    for name in ("limit", "per_category", "threads"):
        value = getattr(args, name)
        if value is not None and value < 1:
            p.error(f"--{name.replace('_', '-')} must be >= 1, got {value}")
    if args.orders < 1 or args.order_per_category < 0:
        p.error("--orders must be >= 1 and --order-per-category >= 0")
    methods = [m for m in args.methods.split(",") if m]
    if not methods:
        p.error("--methods is empty; name at least one of " + ",".join(DEFAULT_METHODS))
    if args.checkpoints is not None and not Path(args.checkpoints).is_dir():
        p.error(f"--checkpoints {args.checkpoints} is not a folder")
    return run_command("mva-tutorial evaluate", _main, args, views, methods)


def _main(args, views: list[int], methods: list[str]) -> int:
    from ..files import atomic_write_text

    for m in methods:
        method_spec(m)  # ValueError naming the known methods, before anything runs
    check_device(args.device)
    dataset_config(args.config)  # an unknown config, before --out is made
    parse_data(args.data)  # a malformed --data, too
    folder = Path(args.checkpoints) if args.checkpoints is not None else checkpoint_dir()
    if not any((folder / f"{m}.pt").exists() for m in methods):
        print(f"mva-tutorial evaluate: error: no checkpoint of {', '.join(methods)} in {folder}; "
              f"train one with: {train_command(methods[0])}", file=sys.stderr)
        return 1
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    try:  # fail now, not after minutes of evaluation
        tempfile.TemporaryFile(dir=out).close()
    except OSError as e:
        raise PermissionError(f"cannot write to --out {out} ({e.strerror})") from e
    summary = reproduce_tables(args.out, methods=methods,
                               views=views, limit=args.limit, checkpoints=args.checkpoints,
                               config=args.config, split=args.split, device=args.device,
                               per_category=args.per_category,
                               order_per_category=args.order_per_category,
                               n_orders=args.orders, threads=args.threads, data=args.data)
    atomic_write_text(out / "summary_evaluate.json", json.dumps(summary, indent=1))
    print(f"wrote {len(summary['files'])} files to {args.out} in {summary['seconds']} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
