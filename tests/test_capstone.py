"""Notebook 09's capstone (mva_tutorial.course.capstone) runs the package's own model and loss:
with the package's lift and joint objective it computes what training computes, and the
student's functions plug into the real forward pass."""

from __future__ import annotations

import torch

from mva_tutorial.course import capstone
from mva_tutorial.data import MVADataset
from mva_tutorial.models.methods import build_model, loss_weights, training_loss
from mva_tutorial.ops.splat import lift


def _batch(n: int = 2) -> dict:
    items = [MVADataset("train", 2, 2, config="tiny")[i] for i in range(n)]
    return torch.utils.data.default_collate(items)


def test_the_capstone_with_the_packages_functions_gives_the_training_loss():
    torch.manual_seed(0)
    model = build_model("ours", "tiny")
    batch = _batch()
    torch.manual_seed(1)
    trained = training_loss("ours", model)(batch)  # what a training step computes
    torch.manual_seed(1)
    out = model(batch["rgb"], batch["mask"], lift_fn=lift)
    views = model.render(out["volume"], batch["K"], batch["novel_cam2world"])
    weights = loss_weights("ours")
    terms = capstone.joint_objective(out, views, batch, weights, model.config.types,
                                     model.config.n_cont)
    for name in capstone.JOINT_TERMS:
        torch.testing.assert_close(terms[name], trained[name], rtol=0, atol=0)
    total = sum(float(weights[t]) * trained[t] for t in capstone.JOINT_TERMS)
    torch.testing.assert_close(terms["total"], total)


def test_a_students_lift_runs_inside_the_models_forward():
    torch.manual_seed(0)
    model = build_model("ours", "tiny").eval()
    batch = _batch(1)
    calls = []

    def my_lift(coords, probs, feats, masks, resolution, n_cont, types):
        calls.append((coords.shape, resolution, n_cont, tuple(types)))
        v_k, w_k = lift(coords, probs, feats, masks, resolution, n_cont, types)
        return torch.zeros_like(v_k), w_k  # no features reach the grid

    with torch.no_grad():
        plain = model(batch["rgb"], batch["mask"])
        mine = model(batch["rgb"], batch["mask"], lift_fn=my_lift)
    c = model.config
    assert calls == [(plain["coords"].shape, c.resolution, c.n_cont, tuple(c.types))]
    assert float(mine["V_bar"].abs().max()) == 0.0 and float(plain["V_bar"].abs().max()) > 0
    assert not torch.equal(mine["occupancy_logits"], plain["occupancy_logits"])


def test_training_the_whole_model_runs_the_given_lift_and_loss():
    items = [MVADataset("train", 2, 2, config="tiny")[i] for i in range(4)]
    seen = {"lift": 0, "loss": 0}

    def counted_lift(*args):
        seen["lift"] += 1
        return lift(*args)

    def counted_loss(out, views, batch, weights):
        seen["loss"] += 1
        return capstone.joint_objective(out, views, batch, weights)

    model, history = capstone.train_whole_model(items, steps=2, lift_fn=counted_lift,
                                                loss_fn=counted_loss, batch_size=2)
    assert seen == {"lift": 2, "loss": 2} and len(history) == 2
    assert set(history[0]) == {*capstone.JOINT_TERMS, "total"}
