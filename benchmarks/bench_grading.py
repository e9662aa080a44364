"""A class in minutes: ``--jobs`` against one student at a time, on notebook 01.

Grades ``--parallel`` copies (default 30) of the master notebook 01 with ``--jobs`` processes
(default 2) and ``--sequential`` copies (default 15) one at a time, in this process, and prints
both wall times, their ratio, the CPU capability, the isolation and the load average::

    python benchmarks/bench_grading.py [--parallel 30] [--sequential 15] [--jobs 2] \
        [--reference-commit 162d495]

``--reference-commit`` also times the grader of that commit (run from a temporary ``git
worktree``, one student at a time: the grader before its isolation, which ran each exercise
cell alone in a subprocess) on the ``--sequential`` copies, and prints the parallel run's ratio
to it. The target: 30 copies with ``--jobs 2`` on two cores take no longer than that grader's
15 one at a time.
"""

from __future__ import annotations

import argparse
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import torch

from mva_tutorial.course import grading
from mva_tutorial.course.grading_sandbox import isolation
from mva_tutorial.course.markers import MASTER_DIR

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


def reference_seconds(root: Path, n: int, commit: str) -> float:
    """Wall time of ``commit``'s grader on ``n`` copies, from a temporary git worktree."""
    repo = Path(__file__).resolve().parents[1]
    tree = root / "reference"
    subprocess.run(["git", "-C", str(repo), "worktree", "add", "--detach", str(tree), commit],
                   check=True, capture_output=True)
    try:
        (root / "ref").mkdir()
        source, subs = class_of(root / "ref", n)
        t0 = time.perf_counter()
        res = subprocess.run([sys.executable, "-m", "mva_tutorial", "assignments", "grade",
                              str(subs), "--out", str(root / "ref.csv"), "--source", str(source),
                              "--timeout", "120"], cwd=tree, capture_output=True, text=True,
                             env={**os.environ, "PYTHONPATH": str(tree)})
        seconds = time.perf_counter() - t0
        if res.returncode != 0 or res.stdout.count(": 19 / ") != n:
            raise SystemExit(f"the reference grader failed: {res.stderr[-1000:]}")
        return seconds
    finally:
        subprocess.run(["git", "-C", str(repo), "worktree", "remove", "--force", str(tree)],
                       capture_output=True)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--parallel", type=int, default=30)
    parser.add_argument("--sequential", type=int, default=15)
    parser.add_argument("--jobs", type=int, default=2)
    parser.add_argument("--reference-commit", default=None)
    args = parser.parse_args()
    print(f"cpu {torch.backends.cpu.get_cpu_capability()}, {os.cpu_count()} cores, isolation "
          f"{isolation('auto')}, load {os.getloadavg()[0]:.2f}", flush=True)
    with tempfile.TemporaryDirectory() as tmp:
        ref = None
        if args.reference_commit:
            ref = reference_seconds(Path(tmp), args.sequential, args.reference_commit)
            print(f"{args.sequential} students one at a time, the grader of "
                  f"{args.reference_commit}: {ref:.1f} s", flush=True)
        seq = timed(Path(tmp), args.sequential, 1)
        print(f"{args.sequential} students one at a time: {seq:.1f} s", flush=True)
        par = timed(Path(tmp), args.parallel, args.jobs)
        print(f"{args.parallel} students with --jobs {args.jobs}: {par:.1f} s", flush=True)
    print(f"ratio (parallel {args.parallel} / sequential {args.sequential}): {par / seq:.2f}; "
          f"load {os.getloadavg()[0]:.2f}")
    if ref is not None:
        print(f"ratio (parallel {args.parallel} / the grader of {args.reference_commit} on "
              f"{args.sequential}): {par / ref:.2f}")


if __name__ == "__main__":
    main()
