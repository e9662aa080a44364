"""A run's state is built from the resolved config's objects (mva_tutorial.training.run_state)."""

import dataclasses

import pytest

from mva_tutorial.models import methods
from mva_tutorial.training import run_config, run_state
from mva_tutorial.training.run_config import RunConfig
from mva_tutorial.training.run_state import setup_run


def test_setup_run_builds_from_the_objects_and_resolves_no_name(tmp_path, monkeypatch):
    run = RunConfig.from_preset("tiny", pretrain_steps=0, steps=1, select=False)
    # the model config differs from the tiny size's, so a model built from the preset's name
    # would show it; and a name resolved again would fail here
    run = dataclasses.replace(run, model=dataclasses.replace(run.model, feat_channels=6))

    def no_names(*a, **k):
        raise AssertionError("setup_run resolved a name")

    for name in ("preset", "dataset_config", "resolve_method", "resolve_run"):
        monkeypatch.setattr(run_config, name, no_names)
    monkeypatch.setattr(methods, "model_config", no_names)
    monkeypatch.setattr(run_state, "resolve_run", no_names)
    state = setup_run(run, tmp_path)
    assert state.model.config == run.model and state.model.config.feat_channels == 6
    assert state.train_set.root.name.startswith("tiny-") and state.cfg.config == "tiny"


def test_a_train_config_is_resolved_first_and_refused_with_the_reason(tmp_path):
    with pytest.raises(ValueError, match="--types has no meaning for 'dnp'"):
        setup_run(run_config.TrainConfig(method="dnp", config="tiny", types=("identity",)),
                  tmp_path)
    assert not any(tmp_path.iterdir())  # refused before anything is written
