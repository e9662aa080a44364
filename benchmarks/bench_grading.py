"""A class in minutes: ``--jobs`` against one student at a time, on notebook 01.

Grades ``--parallel`` copies (default 30) of the master notebook 01 with ``--jobs`` processes
(default 2) and ``--sequential`` copies (default 15) one at a time, in this process, and prints
both wall times, their ratio, the CPU capability, the isolation and the load average::

    python benchmarks/bench_grading.py [--parallel 30] [--sequential 15] [--jobs 2]

The issue's target: the parallel run of 30 takes no longer than the sequential run of 15.
"""

from __future__ import annotations

import argparse
import os
import shutil
import tempfile
import time
from pathlib import Path

import torch

from mva_tutorial import grading
from mva_tutorial.grading_sandbox import isolation
from mva_tutorial.markers import MASTER_DIR

NB01 = "01_symmetry_closures_and_losses.ipynb"


def class_of(root: Path, n: int) -> tuple[Path, Path]:
    source, subs = root / "source", root / f"subs{n}"
    source.mkdir(exist_ok=True)
    shutil.copy(MASTER_DIR / NB01, source / NB01)
    for i in range(n):
        (subs / f"student{i:02d}").mkdir(parents=True)
        shutil.copy(MASTER_DIR / NB01, subs / f"student{i:02d}" / NB01)
    return source, subs


def timed(root: Path, n: int, jobs: int) -> float:
    source, subs = class_of(root, n)
    t0 = time.perf_counter()
    rows = grading.grade(subs, root / f"grades{n}.csv", source, timeout=120, jobs=jobs)
    seconds = time.perf_counter() - t0
    scores = grading.totals(rows)
    assert all(s[0] == 19 for s in scores.values()), scores  # every master copy: 19 of 19
    return seconds


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--parallel", type=int, default=30)
    parser.add_argument("--sequential", type=int, default=15)
    parser.add_argument("--jobs", type=int, default=2)
    args = parser.parse_args()
    print(f"cpu {torch.backends.cpu.get_cpu_capability()}, {os.cpu_count()} cores, isolation "
          f"{isolation('auto')}, load {os.getloadavg()[0]:.2f}", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        seq = timed(Path(tmp), args.sequential, 1)
        print(f"{args.sequential} students one at a time: {seq:.1f} s", flush=True)
        par = timed(Path(tmp), args.parallel, args.jobs)
        print(f"{args.parallel} students with --jobs {args.jobs}: {par:.1f} s", flush=True)
    print(f"ratio (parallel {args.parallel} / sequential {args.sequential}): {par / seq:.2f}; "
          f"load {os.getloadavg()[0]:.2f}")


if __name__ == "__main__":
    main()
