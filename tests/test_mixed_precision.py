"""``--precision``: bf16 autocast trains on the CPU, fp16's GradScaler path unscales before
the clip, and a precision the device cannot run is one clear error."""

from __future__ import annotations

import json

import pytest
import torch

from mva_tutorial.training import mixed_precision as mp
from mva_tutorial.training.run_config import TrainConfig
from mva_tutorial.training.run_state import setup_run
from mva_tutorial.training.train import finish_run, main, run_steps


def test_resolve_precision():
    assert mp.resolve_precision("fp32", "cpu") == "fp32"
    assert mp.resolve_precision("bf16", "cpu") == "bf16"
    assert mp.resolve_precision("auto", "cpu") == "fp32"
    with pytest.raises(ValueError, match="fp16 needs a CUDA device; use bf16"):
        mp.resolve_precision("fp16", "cpu")
    with pytest.raises(ValueError, match="must be one of"):
        mp.resolve_precision("fp8", "cpu")


def test_bf16_training_runs_its_convolutions_in_bf16_and_keeps_fp32_weights(tmp_path):
    cfg = TrainConfig.from_preset("tiny", pretrain_steps=2, steps=2, select=False,
                                  val_every=1000, precision="bf16")
    state = setup_run(cfg, tmp_path)
    seen = []
    conv = next(m for m in state.model.modules() if isinstance(m, torch.nn.Conv2d))
    hook = conv.register_forward_hook(lambda m, i, o: seen.append(o.dtype) if m.training
                                      else None)
    try:
        run_steps(state)
    finally:
        hook.remove()
    assert seen and set(seen) == {torch.bfloat16}, seen
    assert all(p.dtype == torch.float32 for p in state.model.parameters())
    path = finish_run(state)
    log = [json.loads(line) for line in (tmp_path / "ours_log.jsonl").read_text().splitlines()]
    assert log[0]["config"]["precision"] == "bf16"
    assert all(r["loss"] == r["loss"] for r in log if "loss" in r)  # finite, not NaN
    assert path.exists()


def test_the_scaler_path_steps_as_the_plain_one():
    """With a GradScaler, the gradients are unscaled before the clip: the step equals the plain
    path's (power-of-two scales are exact). A clip before the unscale would differ."""
    def step(scaler):
        torch.manual_seed(0)
        net = torch.nn.Linear(4, 3)
        opt = torch.optim.SGD(net.parameters(), lr=0.1)
        x = torch.randn(8, 4, generator=torch.Generator().manual_seed(1))
        loss = (net(x) ** 2).sum() * 10  # a gradient norm well above the clip's 5
        mp.backward_and_step(loss, opt, net.parameters(), scaler, max_norm=5.0)
        return torch.cat([p.detach().flatten() for p in net.parameters()])

    plain = step(None)
    scaled = step(torch.amp.GradScaler("cpu", init_scale=2.0 ** 10))
    assert torch.allclose(plain, scaled, atol=1e-6), (plain - scaled).abs().max()


def test_fp16_on_the_cpu_is_one_line(tmp_path, capsys):
    code = main(["--config", "tiny", "--out", str(tmp_path), "--precision", "fp16", "--quiet"])
    err = capsys.readouterr().err
    assert code == 2 and "fp16 needs a CUDA device; use bf16" in err and "Traceback" not in err
