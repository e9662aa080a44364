"""Probe: does ``torch.compile`` of the networks, one by one or all together, make a training
step of ``ours`` faster on this CPU? (exploratory; docs/performance.md, "Training step speed")

    python experiments/compile_networks.py [STEPS]  # default 8

(``compile_networks.log`` beside it.)

Not in the package. For each variant, two models with the same initial weights train on the
benchmark's batch (``benchmarks/bench_train_step.py``: 4 objects x 4 views, 64 x 64, 32^3,
renderer on, 2 threads, the models' value checks off as on the fast path): one eager, one with
the variant's submodules compiled in place (``nn.Module.compile(dynamic=False)``, inductor's
CPU backend, gcc). After the compiled model's first step (timed: the compilation) and the
eager model's, and two untimed steps of each, they take STEPS alternate steps, so that a slow
moment of the shared machine falls on both; it prints both medians and their ratio
(eager / compiled), and the largest difference of their losses over the timed steps.

Commit: the first line of the log names the commit it ran at; its checkout gives the package
code (later commits changed only this docstring).
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path

import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "benchmarks"))
from bench_train_step import real_batch  # noqa: E402

from mva_tutorial._validate import trusted_inputs  # noqa: E402
from mva_tutorial.methods import build_model, training_loss, warmup_loss  # noqa: E402

VARIANTS = {  # name -> (stage, the submodules it compiles)
    "score_net": ("joint", lambda m: [m.renderer.score_net]),
    "renderer": ("joint", lambda m: [m.renderer.score_net, m.renderer.decoder]),
    "unet3d": ("joint", lambda m: [m.unet3d, m.occupancy_head]),
    "encoder": ("joint", lambda m: [m.encoder]),
    "all": ("joint", lambda m: [m.renderer.score_net, m.renderer.decoder, m.unet3d,
                                m.occupancy_head, m.encoder]),
    "encoder (warm-up)": ("warm-up", lambda m: [m.encoder]),
}


def make(stage: str, compiled=None):
    torch.manual_seed(0)
    model = build_model("ours")
    net = training_loss("ours", model) if stage == "joint" else warmup_loss("ours", model)
    for module in compiled(model) if compiled else ():
        module.compile(dynamic=False)
    return net, torch.optim.Adam(net.parameters(), 1e-3)


def step(net, opt, batch) -> torch.Tensor:
    loss = sum(net(batch).values())
    opt.zero_grad()
    loss.backward()
    opt.step()
    return loss.detach()


def main() -> None:
    steps = int(sys.argv[1]) if len(sys.argv) > 1 else 8
    torch.set_num_threads(2)
    batch = real_batch()
    if batch is None:
        raise SystemExit("build the small dataset first: python -m mva_tutorial.data build")
    print(f"torch {torch.__version__}, CPU capability "
          f"{torch.backends.cpu.get_cpu_capability()}, 2 threads, {steps} alternate steps",
          flush=True)
    with trusted_inputs():
        for name, (stage, submodules) in VARIANTS.items():
            eager, compiled = make(stage), make(stage, submodules)
            t = time.perf_counter()
            step(*compiled, batch)
            first = time.perf_counter() - t
            step(*eager, batch)  # both models one step on
            for _ in range(2):
                step(*compiled, batch)
                step(*eager, batch)
            t_e, t_c, diff = [], [], 0.0
            for _ in range(steps):
                t0 = time.perf_counter()
                le = step(*eager, batch)
                t1 = time.perf_counter()
                lc = step(*compiled, batch)
                t2 = time.perf_counter()
                t_e.append(t1 - t0)
                t_c.append(t2 - t1)
                diff = max(diff, abs(le - lc).item())
            me, mc = statistics.median(t_e), statistics.median(t_c)
            print(f"{name}: first compiled step {first:.1f} s; eager {me:.3f} s, compiled "
                  f"{mc:.3f} s a step, ratio {me / mc:.2f}; largest loss difference "
                  f"{diff:.1e}", flush=True)


if __name__ == "__main__":
    main()
