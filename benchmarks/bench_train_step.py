"""Seconds per training step at the default reduced config, on this machine.

4 objects x 4 views, 64 x 64 images, 32^3 grid, 16 feature channels, renderer on (5 novel views
per object, 32 x 32 rays, 32 depth samples), all four losses, Adam. Uses real batches of the
small dataset when it is built, else random tensors of the same shapes. Prints the median over
the timed steps and a per-part breakdown (forward pieces, backward).

    python benchmarks/bench_train_step.py [--steps 10] [--threads 2] [--method ours]

With ``--compare`` it times the fast path (:mod:`mva_tutorial.training.fast_path`, what ``train``
uses unless ``--no-fast``) and the plain eager path alternately, step by step, on the same batches
(two models with the same initial weights), for the joint step and for the warm-up step, and
ends with the line
``speedup joint X.XX warmup Y.YY (fast A.AAA s / plain B.BBB s; warm-up fast C.CCC s / plain
D.DDD s)`` (medians over the timed steps; the plain path runs with ``--threads``).
"""

from __future__ import annotations

import argparse
import os
import statistics
import time

import torch

from mva_tutorial.models.methods import build_model, training_loss, warmup_loss
from mva_tutorial.training.fast_path import ThreadTuner, fast_step


def random_batch(b=4, k=4, v=5, h=64, r=32):
    from mva_tutorial.ops.camera import intrinsics, sample_cameras

    g = torch.Generator().manual_seed(0)
    mask = torch.zeros(b, k, 1, h, h, dtype=torch.bool)
    mask[..., h // 4: 3 * h // 4, h // 4: 3 * h // 4] = True
    return {"rgb": torch.rand(b, k, 3, h, h, generator=g), "mask": mask,
            "nocs": torch.rand(b, k, 3, h, h, generator=g),
            "distance_field": torch.rand(b, 1, r, r, r, generator=g),
            "occupancy": torch.rand(b, r, r, r, generator=g) > 0.8,
            "K": torch.tensor(intrinsics(h), dtype=torch.float32).expand(b, 3, 3),
            "novel_cam2world": torch.tensor(sample_cameras(b * v, 0), dtype=torch.float32)
            .reshape(b, v, 4, 4),
            "novel_rgb": torch.rand(b, v, 3, h, h, generator=g)}


def real_batch():
    from mva_tutorial import data

    if "train" not in data.built_splits(data.dataset_root("small")):
        return None
    ds = data.MVADataset("train", 4, 5, config="small", build=False)
    # four objects of four different categories (the split is stored category by category),
    # so the share of foreground pixels is a typical one (thin aeroplanes alone have half of it)
    picks = [i * len(ds) // 4 for i in range(4)]
    return torch.utils.data.default_collate([ds[i] for i in picks])


def time_steps(method: str, batch: dict, steps: int, warmup: int = 2):
    """A fresh model of ``method`` (seed 0) and Adam; ``warmup`` untimed training steps on
    ``batch``, then ``steps`` timed ones. Returns ``(model, seconds of each timed step)``."""
    torch.manual_seed(0)
    model = build_model(method)
    net = training_loss(method, model)  # the method's own terms
    opt = torch.optim.Adam(model.parameters(), 1e-3)
    times = []
    for i in range(steps + warmup):
        t0 = time.perf_counter()
        loss = sum(net(batch).values())
        opt.zero_grad()
        loss.backward()
        opt.step()
        if i >= warmup:
            times.append(time.perf_counter() - t0)
    return model, times


def compare_stage(method: str, batch: dict, steps: int, threads: int, warmup: bool,
                  untimed: int = 2) -> tuple[list[float], list[float], ThreadTuner]:
    """Alternate one plain step (``threads`` threads) and one fast step
    (:func:`~mva_tutorial.training.fast_path.fast_step`: the batch checked once, the models' value
    checks off, the thread count of a :class:`~mva_tutorial.training.fast_path.ThreadTuner`) on
    ``batch``, each on its own model and Adam with the same initial weights; ``untimed`` steps of
    each first. Returns the seconds of the timed plain steps, of the timed fast steps, and the
    tuner."""
    nets = []
    for _ in range(2):
        torch.manual_seed(0)
        model = build_model(method)
        net = warmup_loss(method, model) if warmup else training_loss(method, model)
        if net is None:
            raise ValueError(f"{method} has no warm-up stage")
        nets.append((net, torch.optim.Adam(net.parameters(), 1e-3)))
    torch.set_num_threads(threads)
    tuner = ThreadTuner(candidates={1, threads})
    plain_t, fast_t = [], []

    def step(net, opt):
        loss = sum(net(batch).values())
        opt.zero_grad()
        loss.backward()
        opt.step()

    for i in range(untimed + steps):
        torch.set_num_threads(threads)
        t0 = time.perf_counter()
        step(*nets[0])
        t1 = time.perf_counter()
        with fast_step(batch, tuner):
            step(*nets[1])
        t2 = time.perf_counter()
        if i >= untimed:
            plain_t.append(t1 - t0)
            fast_t.append(t2 - t1)
    tuner.restore()
    return plain_t, fast_t, tuner


def compare(args, batch: dict, source: str) -> None:
    print(f"--compare: method={args.method}, plain path {args.threads} threads, fast path "
          f"(fast_step: one batch check, trusted inputs) {{1, {args.threads}}} threads by "
          f"ThreadTuner; CPU capability "
          f"{torch.backends.cpu.get_cpu_capability()}, {os.cpu_count()} logical CPUs; batch: "
          f"4 objects x 4 views, 64x64, 32^3, renderer on ({source})", flush=True)
    med = {}
    for stage, warm in (("joint", False), ("warm-up", True)):
        plain_t, fast_t, tuner = compare_stage(args.method, batch, args.steps, args.threads, warm)
        med[stage] = statistics.median(fast_t), statistics.median(plain_t)
        print(f"{stage}: fast median {med[stage][0]:.3f} s (mean {statistics.mean(fast_t):.3f}, "
              f"tuner chose {tuner.chosen} thread(s), rounds {tuner.history}), plain median "
              f"{med[stage][1]:.3f} s (mean {statistics.mean(plain_t):.3f}) over {args.steps} "
              f"alternate steps", flush=True)
    (fj, pj), (fw, pw) = med["joint"], med["warm-up"]
    print(f"speedup joint {pj / fj:.2f} warmup {pw / fw:.2f} (fast {fj:.3f} s / plain {pj:.3f} s; "
          f"warm-up fast {fw:.3f} s / plain {pw:.3f} s)")


def main() -> None:
    p = argparse.ArgumentParser()
    p.add_argument("--steps", type=int, default=10)
    p.add_argument("--threads", type=int, default=2)
    p.add_argument("--method", default="ours")
    p.add_argument("--compare", action="store_true",
                   help="time the fast and the plain path alternately (joint and warm-up)")
    args = p.parse_args()
    torch.set_num_threads(args.threads)
    batch = real_batch()
    source = "small dataset" if batch is not None else "random tensors"
    batch = batch if batch is not None else random_batch()
    if args.compare:
        return compare(args, batch, source)
    model, times = time_steps(args.method, batch, args.steps)
    med = statistics.median(times)
    print(f"method={args.method} threads={args.threads} batch: 4 objects x 4 views, 64x64, "
          f"32^3, renderer on ({source})")
    if "category" in batch:
        print(f"  categories {list(batch['category'])}, foreground "
              f"{batch['mask'].float().mean():.1%} of the input pixels")
    print(f"seconds per training step: median {med:.3f}  min {min(times):.3f}  "
          f"max {max(times):.3f}  (target <= 1.0)")
    # breakdown of one step with the autograd profiler's coarse timers
    with torch.no_grad():
        t0 = time.perf_counter()
        out = model(batch["rgb"], batch["mask"])
        t1 = time.perf_counter()
        model.render(out["volume"], batch["K"], batch["novel_cam2world"])
        t2 = time.perf_counter()
    print(f"no-grad forward: aggregator {t1 - t0:.3f} s, renderer (20 views) {t2 - t1:.3f} s")


if __name__ == "__main__":
    main()
