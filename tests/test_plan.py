"""``train --plan``: its memory figure against the measured peak of a real CPU step, its
counting of saved tensors, and the lines it prints."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import pytest
import torch

from mva_tutorial.training import plan
from mva_tutorial.training.run_config import TrainConfig

REPO = Path(__file__).resolve().parents[1]
FACTOR = 1.5  # the stated agreement: measured / planned within [1 / FACTOR, FACTOR]


def test_saved_tensor_bytes_counts_each_storage_once_and_skips_parameters():
    w = torch.ones(10, requires_grad=True)
    x = torch.ones(100)

    def fn():
        y = w[:1] * x  # saves x (400 bytes) and w's view (a parameter: skipped)
        return (y * y).sum()  # saves y twice, one storage (400 bytes)

    _, n = plan.saved_tensor_bytes(fn, exclude=(w,))
    assert n == 800


@pytest.mark.slow
def test_the_planned_memory_of_a_step_matches_the_measured_peak(tmp_path):
    """One joint step of the tiny preset at batch 1, measured in a process of its own (the
    weights plus the peak of torch's allocations over the step), against the plan's batch-1
    figure (the model state and one sample). The resident set is not what is checked: its
    rise over a step adds the C library's arenas and the libraries' workspaces, from 1.6 to
    3 times the plan at this size depending on the CPU (docs/performance.md)."""
    code = ("import json; from mva_tutorial.training.plan import measure_step_memory; "
            "from mva_tutorial.training.run_config import TrainConfig; "
            "print(json.dumps(measure_step_memory(TrainConfig.from_preset('tiny', batch_size=1, "
            "select=False, val_every=10**6))))")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=600, cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr[-3000:]
    measured = json.loads(proc.stdout.strip().splitlines()[-1])["step"]
    planned = plan.plan_run(TrainConfig.from_preset("tiny", batch_size=1), timed_steps=0)
    ratio = measured / planned["batch_bytes"]
    assert 1 / FACTOR <= ratio <= FACTOR, (measured, planned["batch_bytes"], ratio)


def test_allocation_peak_sees_a_temporary_freed_inside_the_call():
    def fn():
        big = torch.ones(10_000)  # 40,000 bytes, freed before the call returns
        return float(big.sum())

    _, n = plan.allocation_peak(fn)
    assert 40_000 <= n < 50_000


def test_the_plan_prints_every_figure():
    p = plan.plan_run(TrainConfig.from_preset("tiny"), timed_steps=1)
    from mva_tutorial.models.methods import build_model

    assert p["parameters"] == sum(x.numel() for x in build_model("ours", "tiny").parameters())
    assert p["steps_per_epoch"] == p["train_objects"] // 2  # the tiny preset's batch of 2
    assert set(p["seconds_per_step"]) == {"warm-up", "joint"}
    assert p["batch_bytes"] == p["model_state_bytes"] + 2 * p["sample_bytes"]
    text = plan.format_plan(p)
    for word in ("parameters", "one sample", "a batch of 2", "steps per epoch",
                 "seconds a step", "(measured here)"):
        assert word in text, word


@pytest.mark.slow
def test_train_plan_trains_nothing(tmp_path):
    proc = subprocess.run([sys.executable, "-m", "mva_tutorial", "train", "--config", "tiny",
                           "--out", str(tmp_path / "runs"), "--plan", "--quiet"],
                          capture_output=True, text=True, timeout=600, cwd=REPO)
    assert proc.returncode == 0, proc.stderr[-3000:]
    assert "steps per epoch" in proc.stdout and not (tmp_path / "runs").exists()
