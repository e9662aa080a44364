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
    RunConfig,
    TrainConfig,
    dataset_config,
    preset,
    preset_names,
)


def test_presets_hold_the_shipped_numbers():
    r, t = PRESETS["reduced"], PRESETS["tiny"]
    assert r.dataset is data.CONFIGS["small"] and t.dataset is data.CONFIGS["tiny"]
    assert (r.dataset.name, r.model, r.pretrain_steps, r.steps, r.batch_size, r.val_every,
            r.val_objects, r.lr) == ("small", "default", run_config.PRETRAIN_STEPS, 2000, 4,
                                     250, 65, 1e-3)
    assert (t.dataset.name, t.model, t.pretrain_steps, t.steps, t.batch_size, t.val_every,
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


def _crossings(fn) -> list[str]:
    """The package files that ``training/run_config.py`` calls into while ``fn()`` runs, in
    order, one entry a visit: consecutive calls into one file (a function, then a method of
    the object it returned) are one visit."""
    import sys

    calls = []

    def profile(frame, event, arg):
        if event == "call" and frame.f_back is not None:
            here = frame.f_code.co_filename.replace("\\", "/")
            caller = frame.f_back.f_code.co_filename.replace("\\", "/")
            if caller.endswith("training/run_config.py") and "/mva_tutorial/" in here \
                    and here != caller:
                name = here.split("/mva_tutorial/")[1]
                if not calls or calls[-1] != name:
                    calls.append(name)

    sys.setprofile(profile)
    try:
        fn()
    finally:
        sys.setprofile(None)
    return calls


def test_a_run_is_resolved_once_into_its_data_and_model_configs():
    """--config is resolved by one call into objects: run_config enters the method's file once
    (its weights and model config, with the data's grid and image size) and the --data parser
    once; only the shared leaf checks (ops/input_checks.py) are called more than once."""
    box = {}
    calls = _crossings(lambda: box.update(run=RunConfig.from_preset("small", method="ours_nosym",
                                                                    seed=3)))
    assert calls == ["ops/input_checks.py", "models/methods.py", "data/sources.py"]
    run = box["run"]
    assert run.data is data.CONFIGS["small"] and run.train.config == "reduced"
    assert (run.model.resolution, run.model.image_size) == (run.data.grid, run.data.image_size)
    assert run.model.types == ("identity",) and run.train.train_views == (4, 4)
    assert run.train.weights == {"coord": 1.0, "spurious": 1.0, "vol": 1.0, "view": 1.0}


@pytest.mark.parametrize("method", ["ours", "ours_cont", "dnp"])
def test_the_grid_is_set_in_one_place_the_data(method):
    """A preset whose data has another grid gives the method's model that grid."""
    grid8 = dataclasses.replace(data.CONFIGS["tiny"], name="grid8", grid=8)
    p = dataclasses.replace(PRESETS["tiny"], name="grid8", dataset=grid8)
    run = RunConfig.from_preset(p, method=method)
    assert run.data is grid8 and run.model.resolution == 8 and run.train.config == "grid8"


def test_a_grid_the_model_cannot_have_is_refused_with_the_reason():
    grid8 = dataclasses.replace(data.CONFIGS["tiny"], name="grid8", grid=8)
    p = dataclasses.replace(PRESETS["tiny"], name="grid8", dataset=grid8)
    with pytest.raises(ValueError, match="state_grid .* must equal resolution"):
        RunConfig.from_preset(p, method="r2n2")  # its decoder doubles a 4^3 state twice


def test_a_model_that_does_not_fit_its_data_is_refused_before_anything_is_built():
    run = RunConfig.from_preset("tiny")
    wrong = dataclasses.replace(run.model, resolution=32)
    with pytest.raises(ValueError, match=r"resolution 32 \(the data's 16\)"):
        RunConfig(train=run.train, data=run.data, model=wrong)


@pytest.mark.parametrize("overrides, match", [
    (dict(method="nope"), "unknown method"), (dict(steps=-1), "steps and pretrain_steps"),
    (dict(method="r2n2", types=("identity",)), "--types has no meaning"),
    (dict(method="r2n2", detach_coords=False), "--no-detach has no meaning"),
    (dict(train_views=(0, 9)), "train views must be"), (dict(data="nowhere:x"), "data"),
    (dict(uniform_types=2.0), "uniform_types"), (dict(batch_size=0), "batch_size")])
def test_resolve_run_names_what_is_wrong(overrides, match):
    with pytest.raises(ValueError, match=match):
        run_config.resolve_run(TrainConfig(config="tiny", **overrides))
