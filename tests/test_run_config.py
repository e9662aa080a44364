"""The one config vocabulary: presets, their aliases, their expansion into a run and the
dataset each name means (mva_tutorial.training.run_config)."""

import dataclasses

import pytest

from mva_tutorial import data
from mva_tutorial.training import run_config
from mva_tutorial.training.run_config import (
    PRESET_ALIASES,
    PRESETS,
    Preset,
    TrainConfig,
    dataset_config,
    preset,
    preset_names,
)


def test_presets_hold_the_shipped_numbers():
    r, t = PRESETS["reduced"], PRESETS["tiny"]
    assert (r.dataset, r.model, r.pretrain_steps, r.steps, r.batch_size, r.val_every,
            r.val_objects, r.lr) == ("small", "default", run_config.PRETRAIN_STEPS, 2000, 4,
                                     250, 65, 1e-3)
    assert (t.dataset, t.model, t.pretrain_steps, t.steps, t.batch_size, t.val_every,
            t.val_objects, t.lr) == ("tiny", "tiny", 10, 20, 2, 10, 8, 1e-3)
    assert all(p.name == k for k, p in PRESETS.items())


def test_aliases_name_one_preset():
    assert PRESET_ALIASES == {"small": "reduced"}
    assert preset("small") is preset("reduced") is PRESETS["reduced"]
    assert preset(PRESETS["tiny"]) is PRESETS["tiny"]
    assert preset_names() == ["paper", "reduced", "small", "tiny"]


@pytest.mark.parametrize("bad", ["huge", "", None, 3])
def test_unknown_preset_names_the_choices(bad):
    with pytest.raises(ValueError, match=r"choose one of \['paper', 'reduced', 'small', 'tiny'\]"):
        preset(bad)


def test_preset_is_frozen():
    with pytest.raises(dataclasses.FrozenInstanceError):
        PRESETS["tiny"].steps = 1


@pytest.mark.parametrize("field, value, error", [
    ("dataset", "huge", ValueError), ("model", "big", ValueError),
    ("steps", 0, ValueError), ("steps", 2.0, TypeError), ("batch_size", True, TypeError),
    ("pretrain_steps", -1, ValueError), ("val_every", 0, ValueError),
    ("val_objects", "8", TypeError), ("lr", 0.0, ValueError), ("lr", float("nan"), ValueError),
    ("name", "", ValueError),
])
def test_preset_validates_its_fields(field, value, error):
    with pytest.raises(error, match=field):
        dataclasses.replace(PRESETS["tiny"], **{field: value})


def test_pretrain_steps_may_be_zero():
    assert dataclasses.replace(PRESETS["tiny"], pretrain_steps=0).pretrain_steps == 0


def test_from_preset_expands_every_preset_field():
    for name in preset_names():
        p = preset(name)
        c = TrainConfig.from_preset(name)
        assert c.config == p.name  # the canonical name, also for an alias
        assert (c.steps, c.pretrain_steps, c.batch_size, c.lr, c.val_every, c.val_objects) == (
            p.steps, p.pretrain_steps, p.batch_size, p.lr, p.val_every, p.val_objects)
        assert c.method == TrainConfig().method and c.seed == TrainConfig().seed


def test_from_preset_applies_overrides():
    c = TrainConfig.from_preset("tiny", method="dnp", steps=3, seed=5, train_views=(4, 4))
    assert (c.config, c.method, c.steps, c.seed, c.train_views, c.batch_size) == (
        "tiny", "dnp", 3, 5, (4, 4), 2)
    with pytest.raises(TypeError, match="config"):
        TrainConfig.from_preset("tiny", config="reduced")
    with pytest.raises(TypeError):
        TrainConfig.from_preset("tiny", no_such_field=1)
    with pytest.raises(ValueError, match="unknown config"):
        TrainConfig.from_preset("huge")


@pytest.mark.parametrize("name, dataset", [("reduced", "small"), ("small", "small"),
                                           ("tiny", "tiny")])
def test_dataset_config_means_one_dataset_everywhere(name, dataset):
    assert dataset_config(name) is data.CONFIGS[dataset]
    assert dataset_config(preset(name)) is data.CONFIGS[dataset]


def test_dataset_config_passes_a_dataset_config_through_and_refuses_unknown_names():
    cfg = data.DatasetConfig("unit", objects_per_category=3)
    assert dataset_config(cfg) is cfg
    with pytest.raises(ValueError, match="unknown config 'huge'"):
        dataset_config("huge")


def test_every_data_config_is_reachable_by_a_name():
    assert {dataset_config(n).name for n in preset_names()} == set(data.CONFIGS)


@pytest.mark.parametrize("views, expected", [("4", (4, 4)), ("1-5", (1, 5)), ((2, 3), (2, 3))])
def test_check_train_views(views, expected):
    assert run_config.check_train_views(views) == expected


@pytest.mark.parametrize("views", ["0", "5-1", "a", (1, 6), (True, 2), "1-2-3"])
def test_check_train_views_refuses(views):
    with pytest.raises(ValueError, match="train views"):
        run_config.check_train_views(views)


def test_cosine_schedule_ends_at_a_tenth():
    f = run_config.cosine_schedule(10)
    assert f(0) == 1.0 and abs(f(10) - 0.1) < 1e-12 and abs(f(99) - 0.1) < 1e-12


def test_a_new_preset_is_accepted_where_a_name_is():
    p = Preset("unit", "tiny", "tiny", pretrain_steps=0, steps=2, batch_size=1, val_every=1,
               val_objects=1, lr=0.5)
    assert preset(p) is p and dataset_config(p) is data.CONFIGS["tiny"]
    assert TrainConfig.from_preset(p).config == "unit"


def test_presets_are_hashable_and_carry_the_equal_budgets():
    from mva_tutorial.training.run_config import BUDGET_STEPS, PRESETS

    assert len({PRESETS["reduced"], PRESETS["tiny"]}) == 2
    assert {m: PRESETS["reduced"].steps_of(m) for m in BUDGET_STEPS} == dict(BUDGET_STEPS)
    assert PRESETS["reduced"].steps_of("ours") == (PRESETS["reduced"].pretrain_steps,
                                                   PRESETS["reduced"].steps)


def test_the_paper_preset_counts_epochs_unless_steps_are_given():
    from mva_tutorial.training.run_config import steps_from_epochs, steps_per_epoch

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
