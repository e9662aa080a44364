"""Equal compute budgets: each method's step counts for the shipped ``--config reduced`` run.

The budget is what ``ours`` spends: ``PRETRAIN_STEPS`` warm-up steps and the preset's joint
steps (5,000 and 2,000), priced in seconds by the median time of one training step of each
stage on this CPU (the fast path that ``train`` runs, the recipe's batch: 4 objects x K = 4
input views and 5 novel views, 64 x 64, 32^3, renderer on). Every other method gets the same
seconds: its warm-up and joint step counts keep the 5 : 2 ratio of ``ours`` and are scaled
by the ratio of the budget to its own cost, so a method whose steps are cheaper gets more of
them (3D-R2N2 has no warm-up: all its budget is joint steps). Counts are rounded to 50.

    python benchmarks/bench_budget.py [--steps 6] [--threads 2]

Prints the CPU capability, each method's seconds per step and its step counts, and ends with
the counts as ``{method: (warm-up steps, joint steps)}``, the form of
:data:`mva_tutorial.training.run_config.BUDGET_STEPS`. The data set must be built
(``python -m mva_tutorial data build --config small``).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import torch

from mva_tutorial import data
from mva_tutorial.models.methods import build_model, training_loss, warmup_loss
from mva_tutorial.training.fast_path import ThreadTuner, fast_step
from mva_tutorial.training.run_config import PRESETS

METHODS = ("ours", "ours_nosym", "ours_cont", "dnp", "r2n2")


def recipe_batch() -> dict:
    """Four training objects of four categories, K = 4 input views and 5 novel views."""
    if "train" not in data.built_splits(data.dataset_root("small")):
        raise SystemExit("the small dataset is not built: python -m mva_tutorial data build "
                         "--config small")
    ds = data.MVADataset("train", 4, 5, config="small", build=False)
    picks = [i * len(ds) // 4 for i in range(4)]
    return torch.utils.data.default_collate([ds[i] for i in picks])


def seconds_per_step(method: str, batch: dict, warmup: bool, steps: int, threads: int,
                     untimed: int = 2) -> float | None:
    """Median seconds of ``steps`` fast-path training steps of one stage (None: no such stage)."""
    torch.manual_seed(0)
    model = build_model(method)
    net = warmup_loss(method, model) if warmup else training_loss(method, model)
    if net is None:
        return None
    opt = torch.optim.Adam(net.parameters(), 1e-3)
    torch.set_num_threads(threads)
    tuner = ThreadTuner(candidates={threads})
    times = []
    for i in range(untimed + steps):
        t0 = time.perf_counter()
        with fast_step(batch, tuner):
            loss = sum(net(batch).values())
            opt.zero_grad()
            loss.backward()
            opt.step()
        if i >= untimed:
            times.append(time.perf_counter() - t0)
    tuner.restore()
    return statistics.median(times)


def budget_steps(cost: dict[str, tuple[float | None, float]], warm: int, joint: int,
                 reference: str = "ours", multiple: int = 50) -> dict[str, tuple[int, int]]:
    """Each method's ``(warm-up, joint)`` steps that cost what ``reference`` spends on
    ``warm`` and ``joint`` steps; ``cost[m] = (s per warm-up step or None, s per joint step)``.

    >>> budget_steps({"ours": (0.2, 1.0), "r2n2": (None, 0.5)}, 5000, 2000)
    {'ours': (5000, 2000), 'r2n2': (0, 6000)}
    """
    w_ref, j_ref = cost[reference]
    seconds = warm * w_ref + joint * j_ref

    def rounded(x: float) -> int:
        return int(multiple * round(x / multiple))

    out = {}
    for m, (w, j) in cost.items():
        if w is None:
            out[m] = (0, rounded(seconds / j))
        else:
            scale = seconds / (warm * w + joint * j)
            out[m] = (rounded(warm * scale), rounded(joint * scale))
    return out


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--steps", type=int, default=6)
    p.add_argument("--threads", type=int, default=2)
    args = p.parse_args()
    batch = recipe_batch()
    reduced = PRESETS["reduced"]
    print(f"CPU capability {torch.backends.cpu.get_cpu_capability()}, {os.cpu_count()} logical "
          f"CPUs, {args.threads} threads, torch {torch.__version__}; fast path, 4 objects x 4 "
          f"input views + 5 novel views, 64x64, 32^3; median of {args.steps} steps", flush=True)
    cost = {}
    for m in METHODS:
        w = seconds_per_step(m, batch, True, args.steps, args.threads)
        j = seconds_per_step(m, batch, False, args.steps, args.threads)
        cost[m] = (w, j)
        print(f"  {m:<11} warm-up {'-' if w is None else f'{w:.3f} s'}  joint {j:.3f} s",
              flush=True)
    steps = budget_steps(cost, reduced.pretrain_steps, reduced.steps)
    w_ref, j_ref = cost["ours"]
    total = reduced.pretrain_steps * w_ref + reduced.steps * j_ref
    print(f"budget: ours' {reduced.pretrain_steps} warm-up + {reduced.steps} joint steps = "
          f"{total / 60:.1f} min of steps on this CPU")
    for m, (nw, nj) in steps.items():
        w, j = cost[m]
        spent = nw * (w or 0.0) + nj * j
        print(f"  {m:<11} {nw:>6} warm-up  {nj:>6} joint  ({spent / 60:.1f} min)")
    print(steps)


if __name__ == "__main__":
    main()
