"""Tests for mva_tutorial.models.methods: the registry is complete and consistent, model_config per
size, the loss terms of every method equal its weights' keys, and clear errors for an unknown
method, size or weight."""

from __future__ import annotations

import pytest
import torch

from mva_tutorial.data import MVADataset
from mva_tutorial.models.methods import (
    METHODS,
    MODEL_SIZES,
    MethodSpec,
    build_model,
    loss_weights,
    method_spec,
    model_config,
    training_loss,
    warmup_loss,
)
from mva_tutorial.ops.symmetry import TYPES


def test_the_registry_holds_the_papers_methods_and_the_ablations():
    assert set(METHODS) == {"ours", "ours_nosym", "ours_cont", "dnp", "r2n2"}
    for name, spec in METHODS.items():
        assert isinstance(spec, MethodSpec) and spec.description, name
        assert set(spec.fixed) <= spec.config_fields(), name  # fixes only fields it has
        assert spec.weights and all(w > 0 for w in spec.weights.values()), name
        assert method_spec(name) is spec
    assert METHODS["ours"].fixed["types"] == TYPES
    assert METHODS["ours_nosym"].fixed["types"] == ("identity",)
    assert METHODS["ours_cont"].fixed["types"] == ("rot_cont_z",)
    assert METHODS["r2n2"].warmup_class is None  # 3D-R2N2 has no per-pixel supervision


@pytest.mark.parametrize("method", sorted(METHODS))
def test_model_config_per_size(method):
    tiny, default = model_config(method, "tiny"), model_config(method, "default")
    assert type(tiny) is type(default) is METHODS[method].config_class
    assert tiny.image_size < default.image_size and tiny.resolution <= default.resolution
    for field, value in METHODS[method].fixed.items():  # the method's fields at both sizes
        assert getattr(tiny, field) == getattr(default, field) == value
    assert set(MODEL_SIZES) == {"default", "tiny", "paper"}
    paper = model_config(method, "paper")  # the paper's renders and rays (run_config)
    assert (paper.image_size, paper.ray_grid, paper.depth_samples) == (224, 56, 64)
    assert paper.resolution == 32 and type(paper) is type(default)


def test_unknown_method_and_size_are_named_with_the_known_ones():
    with pytest.raises(ValueError, match=r"unknown method 'nope'; choose one of \['dnp'"):
        method_spec("nope")
    with pytest.raises(ValueError, match="unknown method 'nope'"):
        build_model("nope")
    with pytest.raises(ValueError,
                       match=r"size must be one of \['default', 'tiny', 'paper'\], got 'huge'"):
        model_config("ours", "huge")


def test_loss_weights_default_and_checked():
    assert loss_weights("r2n2") == {"vol": 1.0, "view": 1.0}
    assert loss_weights("r2n2", {"vol": 2, "view": 0.5}) == {"vol": 2.0, "view": 0.5}
    with pytest.raises(ValueError, match="must name exactly its loss terms"):
        loss_weights("r2n2", {"vol": 1.0})


@pytest.fixture(scope="module")
def tiny_batch():
    dataset = MVADataset("train", n_views=2, n_novel=1, config="tiny")
    return torch.utils.data.default_collate([dataset[0], dataset[1]])


@pytest.mark.parametrize("method", sorted(METHODS))
def test_every_method_gives_the_terms_its_weights_name(method, tiny_batch):
    torch.manual_seed(0)
    model = build_model(method, "tiny")
    terms = training_loss(method, model)(tiny_batch)
    assert set(terms) == set(METHODS[method].weights)
    assert all(v.dim() == 0 and torch.isfinite(v) for v in terms.values())
    warm = warmup_loss(method, model)
    if warm is None:
        assert METHODS[method].warmup_class is None
    else:
        assert set(warm(tiny_batch)) < set(METHODS[method].weights)
