"""Exact resume: the batch streams continue mid-epoch with the same order, the random states
round-trip, a resume with another config is refused, and a tiny training killed partway and
resumed ends bit-identical to one never stopped (one thread, this machine)."""

import os
import random
import signal
import subprocess
import sys
import time

import numpy as np
import pytest
import torch

from mva_tutorial.training.resume_state import (
    BatchStream,
    config_difference,
    rng_state,
    set_rng_state,
)


class Items(torch.utils.data.Dataset):
    def __len__(self):
        return 10

    def __getitem__(self, i):
        return {"i": torch.tensor(i)}


def _ids(stream, n):
    return [next(stream)["i"].tolist() for _ in range(n)]


@pytest.mark.parametrize("stop", [1, 3, 4, 5, 7])
def test_a_stream_saved_mid_epoch_continues_with_the_same_batches(stop):
    """10 items in batches of 3 (3 batches an epoch, one item dropped): saved after ``stop``
    batches, a fresh stream on a generator in another state continues exactly."""
    gen = torch.Generator().manual_seed(5)
    whole = _ids(BatchStream(Items(), 3, gen), 9)
    gen = torch.Generator().manual_seed(5)
    first = BatchStream(Items(), 3, gen)
    head = _ids(first, stop)
    saved, gen_now = first.state_dict(), gen.get_state()
    other = torch.Generator().manual_seed(123)
    other.set_state(gen_now)
    second = BatchStream(Items(), 3, other)
    second.load_state_dict(saved, restore_generator=True)
    assert head + _ids(second, 9 - stop) == whole


def test_a_stream_that_will_not_run_again_leaves_the_shared_generator_alone():
    gen = torch.Generator().manual_seed(5)
    warm = BatchStream(Items(), 3, gen)
    _ids(warm, 2)
    saved, now = warm.state_dict(), gen.get_state()
    BatchStream(Items(), 3, gen).load_state_dict(saved, restore_generator=False)
    assert torch.equal(gen.get_state(), now)


def test_the_random_states_round_trip():
    g = torch.Generator().manual_seed(1)
    saved = rng_state({"g": g})
    def draw():
        return (torch.rand(3), np.random.rand(3),  # noqa: NPY002  (the global state)
                random.random(), torch.rand(2, generator=g))

    a = draw()
    set_rng_state(saved, {"g": g})
    b = draw()
    assert torch.equal(a[0], b[0]) and np.array_equal(a[1], b[1]) and a[2] == b[2]
    assert torch.equal(a[3], b[3])


def test_config_difference_names_each_change():
    assert config_difference({"seed": 0, "steps": 20}, {"seed": 1, "steps": 20}) == \
        ["seed 0 -> 1"]
    assert config_difference({"lr": 1e-3, "steps": 20}, {"lr": 1e-4, "steps": 40}) == \
        ["lr 0.001 -> 0.0001"]  # more steps continue the run
    assert config_difference(None, {"seed": 1}) == []
    assert config_difference({"train_views": [4, 4]}, {"train_views": (4, 4)}) == []


RUN = """
import sys
from mva_tutorial.training.run_config import TrainConfig
from mva_tutorial.training.train import train
cfg = TrainConfig.from_preset("tiny", method="ours", pretrain_steps=10, steps=30,
                              seed=int(sys.argv[3]))
train(cfg, sys.argv[1], resume=sys.argv[2] == "resume")
"""


def _train(out, mode="fresh", seed=0, wait=True):
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYOPENGL_PLATFORM": "egl"}
    proc = subprocess.Popen([sys.executable, "-c", RUN, str(out), mode, str(seed)], env=env,
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True,
                            start_new_session=True)
    if wait:
        _, err = proc.communicate(timeout=900)
        return proc.returncode, err
    return proc


def _weights(path):
    return torch.load(path, map_location="cpu", weights_only=True)["state_dict"]


@pytest.mark.slow  # seconds of killed and restarted processes
def test_a_killed_and_resumed_training_ends_bit_identical(tmp_path):
    code, err = _train(tmp_path / "whole")
    assert code == 0, err[-2000:]
    proc = _train(tmp_path / "cut", wait=False)
    last = tmp_path / "cut" / "ours_last.pt"
    try:
        deadline = time.monotonic() + 900
        while time.monotonic() < deadline and proc.poll() is None:
            if last.exists() and torch.load(last, weights_only=True)["step"] >= 20:
                break
            time.sleep(0.05)
        assert proc.poll() is None, "the run ended before it could be killed"
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    step = torch.load(last, weights_only=True)["step"]
    assert 20 <= step < 40 and not (tmp_path / "cut" / "ours.pt").exists()
    code, err = _train(tmp_path / "cut", "resume")
    assert code == 0, err[-2000:]
    a, b = _weights(tmp_path / "whole" / "ours.pt"), _weights(tmp_path / "cut" / "ours.pt")
    assert a.keys() == b.keys()
    differ = [k for k in a if not torch.equal(a[k], b[k])]
    assert not differ, differ[:5]
    code, err = _train(tmp_path / "cut", "resume", seed=1)
    assert code != 0 and "seed 0 -> 1" in err


@pytest.mark.slow  # seconds of killed and restarted processes
def test_a_killed_overwrite_leaves_the_old_resume_files(tmp_path):
    code, err = _train(tmp_path / "run")
    assert code == 0, err[-2000:]
    files = {n: tmp_path / "run" / n for n in ("ours_last.pt", "ours.pt", "ours_log.jsonl")}
    before = {n: p.read_bytes() for n, p in files.items() if p.exists()}
    assert "ours_last.pt" in before
    env = {**os.environ, "OMP_NUM_THREADS": "1", "PYOPENGL_PLATFORM": "egl"}
    code = RUN.replace("resume=sys.argv[2] == \"resume\"", "overwrite=True")
    proc = subprocess.Popen([sys.executable, "-c", code, str(tmp_path / "run"), "x", "0"],
                            env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL,
                            start_new_session=True)
    new_last = tmp_path / "run" / "ours.overwrite_last.pt"
    try:
        deadline = time.monotonic() + 900
        while time.monotonic() < deadline and proc.poll() is None and not new_last.exists():
            time.sleep(0.05)
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait(timeout=30)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    assert {n: p.read_bytes() for n, p in files.items() if p.exists()} == before
    # --overwrite --resume continues the stopped overwrite run, then replaces the old one
    if new_last.exists():
        code = RUN.replace("resume=sys.argv[2] == \"resume\"", "overwrite=True, resume=True")
        done = subprocess.run([sys.executable, "-c", code, str(tmp_path / "run"), "x", "0"],
                              env=env, capture_output=True, text=True, timeout=900)
        assert done.returncode == 0, done.stderr[-2000:]
        assert not new_last.exists() and not (tmp_path / "run" /
                                              "ours.overwrite_log.running.jsonl").exists()
        log = (tmp_path / "run" / "ours_log.jsonl").read_text()
        assert '"event": "resume"' in log and log.encode() != before["ours_log.jsonl"]
