"""The type schedule of the warm-up (run_config.UNIFORM_TYPES): P held uniform while the
coordinate heads learn, then a zeroed probability head and the types competing."""

import json

import pytest
import torch

from mva_tutorial.data import MVADataset
from mva_tutorial.evaluation.analysis import type_shares
from mva_tutorial.models.methods import build_model, warmup_loss
from mva_tutorial.training.run_config import TrainConfig
from mva_tutorial.training.run_state import setup_run
from mva_tutorial.training.schedules import uniform_type_steps
from mva_tutorial.training.train import run_steps


@pytest.fixture(scope="module")
def val_items():
    ds = MVADataset("val", 4, 0, config="tiny")
    return [ds[i] for i in range(len(ds))]


def _batch():
    ds = MVADataset("train", 2, 0, config="tiny")
    return torch.utils.data.default_collate([ds[0], ds[1]])


def _cfg(**kw):
    base = dict(pretrain_steps=60, steps=0, select=False, val_every=1000)
    return TrainConfig.from_preset("tiny", **{**base, **kw})


def _saturate(model, favour: int = 0, logit: float = 6.0):
    """The probability head pushed to saturation on type ``favour`` (P ~ 1 - 4e-5 * G)."""
    with torch.no_grad():
        head = model.encoder.prob_head
        head.weight.zero_()
        head.bias.fill_(-logit)
        head.bias[favour] = logit


def test_uniform_types_gives_the_probability_head_no_gradient():
    torch.manual_seed(0)
    model = build_model("ours", "tiny")
    warm = warmup_loss("ours", model)
    batch = _batch()
    warm.uniform_types = True
    terms = warm(batch)
    (terms["coord"] + terms["spurious"]).backward()
    assert model.encoder.prob_head.weight.grad is None
    assert float(model.encoder.coord_head.weight.grad.abs().sum()) > 0
    # the logged shares are the network's own, not the uniform ones the losses saw
    own = warm.shares
    assert own.shape == (5,) and abs(float(own.sum()) - 1) < 1e-5
    assert float((own - 0.2).abs().max()) > 1e-3
    model.zero_grad(set_to_none=True)
    warm.uniform_types = False
    terms = warm(batch)
    (terms["coord"] + terms["spurious"]).backward()
    assert float(model.encoder.prob_head.weight.grad.abs().sum()) > 0


def test_reset_type_head_makes_every_type_equally_likely():
    torch.manual_seed(0)
    model = build_model("ours", "tiny")
    _saturate(model)
    model.encoder.reset_type_head()
    out = model.encoder(torch.rand(2, 3, 32, 32), torch.ones(2, 1, 32, 32))
    assert torch.allclose(out["probs"], torch.full_like(out["probs"], 0.2))


def test_a_saturated_head_recovers_under_the_schedule_and_not_without(tmp_path, val_items):
    """Identity pushed to P ~ 1: the plain warm-up cannot move it (the gradient on a logit is
    P_g (c_g - c_mean)); under the schedule the types compete again from P = 1 / G."""
    shares = {}
    for u in (0.0, 0.5):
        state = setup_run(_cfg(uniform_types=u), tmp_path / f"u{u}")
        _saturate(state.model, favour=0)
        run_steps(state)
        shares[u] = type_shares(state.model, val_items)["mean"]
        events = [json.loads(line) for line in state.log_path.read_text().splitlines()]
        compete = [r["step"] for r in events if r.get("event") == "types_compete"]
        assert compete == ([] if u == 0 else [30])
    assert shares[0.0]["identity"] > 0.99, shares[0.0]
    assert shares[0.5]["identity"] < 0.5, shares[0.5]
    assert min(shares[0.5].values()) > 0.05, shares[0.5]


def test_the_warmup_selects_only_among_states_after_the_types_compete(tmp_path):
    state = setup_run(_cfg(pretrain_steps=16, uniform_types=0.5, select=True, val_every=1),
                      tmp_path)
    run_steps(state)
    log = [json.loads(line) for line in state.log_path.read_text().splitlines()]
    validated = [r["step"] for r in log if "val_coord" in r]
    assert validated == [4, 8, 12, 16]
    (selected,) = [r["step"] for r in log if r.get("event") == "selected"]
    assert selected in (12, 16)  # never a state from the uniform steps 1-8
    assert all("type_shares" in r for r in log if r.get("stage") == "warmup")


@pytest.mark.parametrize("method", ["ours_nosym", "ours_cont", "dnp", "r2n2"])
def test_the_schedule_changes_nothing_for_a_single_type_or_a_baseline(tmp_path, method):
    state = setup_run(_cfg(method=method, pretrain_steps=10, uniform_types=0.5), tmp_path)
    assert state.n_uniform == 0


def test_uniform_type_steps_and_its_checks(tmp_path):
    assert uniform_type_steps(TrainConfig.from_preset("tiny", uniform_types=0.6)) == 6
    assert uniform_type_steps(TrainConfig.from_preset("reduced")) == 1500  # 0.3 of 5,000
    assert uniform_type_steps(TrainConfig.from_preset("tiny")) == 0
    assert TrainConfig.from_preset("paper").uniform_types == 0.3  # UNIFORM_TYPES
    assert uniform_type_steps(TrainConfig(pretrain_steps=7, uniform_types=0.5)) == 4
    with pytest.raises(ValueError, match=r"uniform_types must be a number in \[0, 1\]"):
        uniform_type_steps(TrainConfig(pretrain_steps=7, uniform_types=1.5))
    with pytest.raises(ValueError, match="uniform_types"):
        setup_run(TrainConfig.from_preset("tiny", uniform_types=-0.1), tmp_path / "out")
    assert not (tmp_path / "out").exists()  # refused before --out is made
