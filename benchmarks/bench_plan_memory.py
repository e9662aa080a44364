"""The memory ``train --plan`` gives against the measured peak of one CPU step.

    python benchmarks/bench_plan_memory.py [--config reduced] [--method ours]

For the preset at batch 1: the plan's figure (the model state, 16 bytes a parameter, plus one
sample's saved activations and inputs, :func:`mva_tutorial.training.plan.plan_run`) and the measured
memory of a joint step in a process of its own
(:func:`mva_tutorial.training.plan.measure_step_memory`: the weights plus the peak of torch's
allocations over the first step, the figure ``tests/test_plan.py`` checks, and the resident set's
rise over the second step, which adds the C library's and the libraries' own memory), and their
ratios to the plan. Prints the CPU capability and the load.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys

import torch

from mva_tutorial.training.plan import plan_run
from mva_tutorial.training.run_config import TrainConfig


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--config", default="reduced")
    p.add_argument("--method", default="ours")
    args = p.parse_args()
    cfg = TrainConfig.from_preset(args.config, method=args.method, batch_size=1, select=False,
                                  val_every=10 ** 6)
    code = ("import json, sys; from mva_tutorial.training.plan import measure_step_memory; "
            "from mva_tutorial.training.run_config import TrainConfig; "
            f"cfg = TrainConfig.from_preset({args.config!r}, method={args.method!r}, "
            "batch_size=1, select=False, val_every=10**6); "
            "print(json.dumps(measure_step_memory(cfg)))")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.strip().splitlines()[-1]
    measured = json.loads(out)
    planned = plan_run(cfg, timed_steps=0)["batch_bytes"]
    mib = 2 ** 20
    print(f"cpu {torch.backends.cpu.get_cpu_capability()}  load {os.getloadavg()[0]:.2f}  "
          f"{args.method} --config {args.config} at batch 1")
    print(f"planned {planned / mib:.1f} MiB  measured: tensors {measured['step'] / mib:.1f} MiB "
          f"({measured['step'] / planned:.2f} of the plan), resident set "
          f"{measured['rss_step'] / mib:.1f} MiB ({measured['rss_step'] / planned:.2f})")


if __name__ == "__main__":
    main()
