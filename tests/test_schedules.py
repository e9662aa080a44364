"""How a run's steps are counted and scheduled (mva_tutorial.training.schedules)."""

import pytest

from mva_tutorial.training.run_config import TrainConfig
from mva_tutorial.training.schedules import (
    cosine_schedule,
    steps_from_epochs,
    steps_per_epoch,
    uniform_type_steps,
)


def test_cosine_schedule_ends_at_a_tenth():
    f = cosine_schedule(10)
    assert f(0) == 1.0 and abs(f(10) - 0.1) < 1e-12 and abs(f(99) - 0.1) < 1e-12


def test_the_paper_preset_counts_epochs_unless_steps_are_given():
    cfg = TrainConfig.from_preset("paper")
    assert cfg.epochs == (2.0, 12.0) and cfg.batch_size == 8
    run = steps_from_epochs(cfg, 1000)
    assert (run.pretrain_steps, run.steps) == (250, 1500)
    only_joint = steps_from_epochs(TrainConfig.from_preset("paper", steps=2), 1000)
    assert (only_joint.pretrain_steps, only_joint.steps) == (250, 2)
    both = TrainConfig.from_preset("paper", steps=2, pretrain_steps=3)
    assert both.epochs is None and steps_from_epochs(both, 1000).steps == 2
    assert steps_from_epochs(cfg, 1000, world=4).steps == 12 * (1000 // 32)
    with pytest.raises(ValueError, match="fewer than one batch of 8"):
        steps_per_epoch(7, 8)


def test_the_type_schedule_holds_p_uniform_for_its_share_of_the_warm_up():
    assert uniform_type_steps(TrainConfig(pretrain_steps=5000, uniform_types=0.3)) == 1500
    assert uniform_type_steps(TrainConfig(pretrain_steps=5000, uniform_types=0.0)) == 0
    with pytest.raises(ValueError, match=r"uniform_types must be a number in \[0, 1\]"):
        uniform_type_steps(TrainConfig(pretrain_steps=7, uniform_types=-0.1))
