"""The type schedule, measured on warm-up-only runs of ``ours`` (issue 32).

Trains f_theta's warm-up alone (the ``reduced`` preset's 5,000 steps of L_c + L_s, K = 4, no
joint steps) with a given share of it spent with the type probabilities held uniform
(``--uniform-types``, 0 for the plain warm-up), then prints the type audit of the result on the
validation split (``python -m mva_tutorial.analysis types``)::

    python experiments/type_schedule.py --uniform-types 0.6 > experiments/type_schedule_u0.6.log
    python experiments/type_schedule.py --uniform-types 0 > experiments/type_schedule_u0.log

Writes the run into ``runs/type_schedule/u<F>/``. The first line of the log names the commit
the script ran at (``git checkout`` it for the package code it ran with).
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import time

import torch

from mva_tutorial.paths import source_commit
from mva_tutorial.type_report import format_report, report_checkpoint


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--uniform-types", type=float, required=True)
    p.add_argument("--pretrain-steps", type=int, default=5000)
    args = p.parse_args()
    out = f"runs/type_schedule/u{args.uniform_types:g}"
    print(f"commit {source_commit()}  cpu {torch.backends.cpu.get_cpu_capability()}  "
          f"uniform_types {args.uniform_types:g}  pretrain_steps {args.pretrain_steps}",
          flush=True)
    t0 = time.time()
    subprocess.run([sys.executable, "-m", "mva_tutorial.train", "--method", "ours", "--config",
                    "reduced", "--steps", "0", "--pretrain-steps", str(args.pretrain_steps),
                    "--uniform-types", str(args.uniform_types), "--out", out, "--overwrite"],
                   check=True, stderr=subprocess.DEVNULL)
    print(f"warm-up: {(time.time() - t0) / 60:.1f} min", flush=True)
    print(format_report(report_checkpoint(f"{out}/ours.pt", "val")), flush=True)


if __name__ == "__main__":
    main()
