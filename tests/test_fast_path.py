"""The training fast path (mva_tutorial.training.fast_path): the same losses and gradients as
the plain path, the batch checked once, the thread tuner."""

from __future__ import annotations

import pytest
import torch

from mva_tutorial.ops.camera import intrinsics, sample_cameras
from mva_tutorial.training import fast_path as fast


def test_thread_tuner_picks_the_faster_and_restores(monkeypatch):
    before = torch.get_num_threads()
    tuner = fast.ThreadTuner(candidates=(1, 2), trials=2, every=3)
    seen = []
    clock = iter(range(1000))

    def fake_time():  # 2 threads "take" 5 ticks a step, 1 thread 1 tick
        return float(next(clock)) * (5 if torch.get_num_threads() == 2 else 1)

    monkeypatch.setattr(fast.time, "perf_counter", fake_time)
    for _ in range(12):
        with tuner:
            seen.append(torch.get_num_threads())
    # step 0 untimed, 4 trial steps alternating 1 and 2, then 3 steps at the choice, ...
    assert seen[1:5] == [1, 2, 1, 2]
    assert tuner.chosen == 1 and seen[5:8] == [1, 1, 1]
    assert tuner.history and tuner.history[0][1] == 1
    tuner.restore()
    assert torch.get_num_threads() == before


def _tiny_batch(b=2, k=2, v=2, h=32, r=16, dtype=torch.float64):
    g = torch.Generator().manual_seed(0)
    mask = torch.zeros(b, k, 1, h, h, dtype=torch.bool)
    mask[..., h // 4: 3 * h // 4, h // 3: 2 * h // 3] = True
    return {"rgb": torch.rand(b, k, 3, h, h, generator=g, dtype=dtype), "mask": mask,
            "nocs": torch.rand(b, k, 3, h, h, generator=g, dtype=dtype),
            "distance_field": torch.rand(b, 1, r, r, r, generator=g, dtype=dtype),
            "occupancy": torch.rand(b, r, r, r, generator=g) > 0.7,
            "K": torch.tensor(intrinsics(h), dtype=dtype).expand(b, 3, 3),
            "novel_cam2world": torch.tensor(sample_cameras(b * v, 0), dtype=dtype)
            .reshape(b, v, 4, 4),
            "novel_rgb": torch.rand(b, v, 3, h, h, generator=g, dtype=dtype)}


@pytest.mark.parametrize("stage", ["joint", "warmup"])
@pytest.mark.parametrize("threads", [1, 2])
def test_fast_step_losses_and_gradients_equal_the_plain_path(stage, threads):
    """The fast path (fast_step: batch checked once, trusted inputs, the tuner's thread
    count) gives the plain path's loss terms and gradients on one batch, float64, to 1e-10."""
    from mva_tutorial.models.methods import build_model, training_loss, warmup_loss

    torch.manual_seed(0)
    model = build_model("ours", "tiny").double()
    net = training_loss("ours", model) if stage == "joint" else warmup_loss("ours", model)
    batch = _tiny_batch()

    def terms_and_grads():
        net.zero_grad(set_to_none=True)
        terms = net(batch)
        sum(terms.values()).backward()
        grads = {n: p.grad.clone() for n, p in net.named_parameters() if p.grad is not None}
        return {n: t.detach() for n, t in terms.items()}, grads

    before = torch.get_num_threads()
    plain_terms, plain_grads = terms_and_grads()
    tuner = fast.ThreadTuner(candidates=(threads,))
    with fast.fast_step(batch, tuner):
        assert torch.get_num_threads() == threads
        fast_terms, fast_grads = terms_and_grads()
    tuner.restore()
    assert torch.get_num_threads() == before
    assert plain_terms.keys() == fast_terms.keys() and plain_grads.keys() == fast_grads.keys()
    assert len(plain_grads) > 0
    for n in plain_terms:
        torch.testing.assert_close(fast_terms[n], plain_terms[n], atol=1e-10, rtol=1e-10)
    for n in plain_grads:
        torch.testing.assert_close(fast_grads[n], plain_grads[n], atol=1e-10, rtol=1e-10)


def test_fast_step_checks_the_batch_once_and_trusts_the_forward():
    from mva_tutorial.ops.input_checks import value_checks_on

    batch = _tiny_batch()
    with fast.fast_step(batch):
        assert not value_checks_on()
    assert value_checks_on()
    bad = dict(batch, rgb=batch["rgb"] * 255)
    with pytest.raises(ValueError, match="rgb must lie in"):
        with fast.fast_step(bad):
            pass
    bad = dict(batch, nocs=batch["nocs"].clone())
    bad["nocs"][0, 0, 0, 0, 0] = float("nan")
    with pytest.raises(ValueError, match="nocs holds NaN"):
        fast.check_batch(bad)


@pytest.mark.parametrize("method", ["ours", "r2n2"])
def test_fast_step_autocast_runs_and_stays_close(method):
    """Under bfloat16 autocast (here on the CPU; meant for CUDA) the splat, the cameras and the
    sampling stay float32: the loss terms are within 0.02 of float32's and backward runs."""
    from mva_tutorial.models.methods import build_model, training_loss

    torch.manual_seed(0)
    net = training_loss(method, build_model(method, "tiny"))
    batch = _tiny_batch(dtype=torch.float32)
    with torch.no_grad():
        ref = net(batch)
    with fast.fast_step(batch, autocast=True):
        terms = net(batch)
        sum(terms.values()).backward()
    for n in ref:
        assert abs(float(terms[n].detach()) - float(ref[n])) < 0.02, n
    assert all(p.grad is not None for p in net.parameters() if p.requires_grad)
