"""One optimiser step (mva_tutorial.training.train_step): it moves the parameters of its stage only,
and the type schedule zeroes the probability head at the step it names."""

from __future__ import annotations

import json

import pytest
import torch

from mva_tutorial.training.run_config import TrainConfig
from mva_tutorial.training.run_state import setup_run
from mva_tutorial.training.train_step import train_step


def _params(module):
    return {n: p.detach().clone() for n, p in module.named_parameters()}


def test_a_warmup_step_moves_f_theta_only_and_a_joint_step_moves_the_rest(tmp_path):
    state = setup_run(TrainConfig.from_preset("tiny", pretrain_steps=4, steps=2, select=False,
                                              val_every=1000), tmp_path)
    before = _params(state.model)
    loss, terms = train_step(state, warming=True)
    after = _params(state.model)
    moved = {n for n in before if not torch.equal(before[n], after[n])}
    assert moved and all(n.startswith("encoder.") for n in moved), sorted(moved)[:5]
    assert torch.isfinite(loss) and {"coord", "spurious"} <= set(terms)
    train_step(state, warming=False)
    joint = {n for n, p in _params(state.model).items() if not torch.equal(after[n], p)}
    assert any(not n.startswith("encoder.") for n in joint)


def test_the_type_schedule_zeroes_the_head_at_its_step(tmp_path):
    state = setup_run(TrainConfig.from_preset("tiny", pretrain_steps=4, steps=0, select=False,
                                              val_every=1000, uniform_types=0.5), tmp_path)
    assert state.n_uniform == 2
    for _ in range(2):
        train_step(state, warming=True)
        state.step += 1
    head = state.model.encoder.prob_head
    assert any(p.abs().sum() > 0 for p in head.parameters())
    train_step(state, warming=True)  # step 2: the head is zeroed first, then it learns again
    events = [json.loads(line) for line in state.files["running_log"].read_text().splitlines()]
    assert {"event": "types_compete", "step": 2} in events


@pytest.mark.slow
def test_worker_processes_read_the_objects_lazily_and_train(tmp_path):
    """--workers 2: the training set is read item by item in two spawned worker processes
    (its objects are not held in memory), and the run trains as with none."""
    from mva_tutorial.training.train import finish_run, run_steps

    cfg = TrainConfig.from_preset("tiny", pretrain_steps=2, steps=2, select=False,
                                  val_every=1000, workers=2)
    state = setup_run(cfg, tmp_path)
    assert state.train_set.objects is None and state.joint_batches.loader.num_workers == 2
    run_steps(state)
    assert finish_run(state).exists()


def test_a_lazy_dataset_gives_the_same_items():
    from mva_tutorial.data import MVADataset

    eager = MVADataset("val", 2, 1, config="tiny")
    lazy = MVADataset("val", 2, 1, config="tiny", lazy=True)
    assert lazy.objects is None and len(lazy) == len(eager)
    a, b = eager[1], lazy[1]
    assert a.keys() == b.keys()
    for k, v in a.items():
        assert torch.equal(v, b[k]) if isinstance(v, torch.Tensor) else v == b[k], k


def test_a_model_that_does_not_fit_the_data_is_refused_before_training():
    import pytest

    from mva_tutorial.data import get_config
    from mva_tutorial.models.methods import model_config
    from mva_tutorial.training.run_config import check_model_fits_data

    check_model_fits_data(model_config("ours", "paper"), get_config("paper"))
    with pytest.raises(ValueError, match=r"image_size 64 \(the data's 32\), resolution 32"):
        check_model_fits_data(model_config("ours", "default"), get_config("tiny"))
