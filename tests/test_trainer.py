"""The one training loop (mva_tutorial.training.trainer): what a step minimises, its refusals,
and that the command line, the live trainings and the capstone all run on it."""

import pytest
import torch

from mva_tutorial.training.trainer import Trainer


def _quadratic():
    w = torch.nn.Parameter(torch.tensor([3.0, -2.0]))
    return w, lambda _: {"a": (w ** 2).sum(), "b": w.sum()}


def test_the_loss_is_the_weighted_sum_of_the_terms_it_is_given():
    w, terms = _quadratic()
    t = Trainer(torch.optim.SGD([w], lr=0.0), weights={"a": 2.0, "b": 0.5, "unused": 9.0})
    loss, got = t.step(None, terms)
    assert float(loss) == pytest.approx(2.0 * 13.0 + 0.5 * 1.0)
    assert set(got) == {"a", "b"} and t.steps_done == 1
    assert float(Trainer(torch.optim.SGD([w], lr=0.0)).loss(got)) == pytest.approx(14.0)
    assert float(Trainer(torch.optim.SGD([w], lr=0.0), minimise="b").loss(got)) == 1.0


def test_a_step_moves_the_parameters_down_the_gradient_and_steps_the_schedule():
    w, terms = _quadratic()
    opt = torch.optim.SGD([w], lr=0.1)
    sched = torch.optim.lr_scheduler.StepLR(opt, step_size=1, gamma=0.5)
    t = Trainer(opt, sched, weights={"a": 1.0, "b": 0.0})
    t.step(None, terms)
    assert torch.allclose(w.detach(), torch.tensor([3.0 - 0.6, -2.0 + 0.4]))
    assert sched.get_last_lr() == [0.05]


def test_the_gradient_is_clipped_to_max_norm():
    w, terms = _quadratic()
    Trainer(torch.optim.SGD([w], lr=1.0), weights={"a": 1.0, "b": 0.0}, max_norm=1.0).step(
        None, terms)
    moved = torch.tensor([3.0, -2.0]) - w.detach()
    assert float(moved.norm()) == pytest.approx(1.0, rel=1e-5)  # the gradient (6, -4) clipped


def test_a_non_finite_loss_is_refused_before_any_parameter_moves():
    w = torch.nn.Parameter(torch.tensor([1.0]))
    t = Trainer(torch.optim.SGD([w], lr=1.0), first_step=7)
    with pytest.raises(FloatingPointError, match=r"non-finite loss at step 7: \{'x': nan\}"):
        t.step(None, lambda _: {"x": w.sum() * float("nan")})
    assert float(w) == 1.0 and w.grad is None


def test_a_term_without_weight_or_a_missing_total_is_named():
    w, terms = _quadratic()
    with pytest.raises(KeyError, match=r"returned \['b'\], which have no weight"):
        Trainer(torch.optim.SGD([w], lr=0.1), weights={"a": 1.0}).step(None, terms)
    with pytest.raises(KeyError, match="no 'total' to minimise"):
        Trainer(torch.optim.SGD([w], lr=0.1), minimise="total").step(None, terms)
    with pytest.raises(ValueError, match="not both"):
        Trainer(torch.optim.SGD([w], lr=0.1), weights={"a": 1.0}, minimise="a")


def test_fit_calls_the_hooks_in_order_and_records_every_step():
    w, terms = _quadratic()
    calls = []
    history = Trainer(torch.optim.SGD([w], lr=0.1)).fit(
        lambda: calls.append("batch"), lambda b: (calls.append("loss"), terms(b))[1], 2,
        after_step=lambda loss, t: calls.append("after"))
    assert calls == ["batch", "loss", "after"] * 2
    assert len(history) == 2 and set(history[0]) == {"a", "b"}
    assert history[1]["a"] < history[0]["a"]
    assert Trainer(torch.optim.SGD([w], lr=0.1)).fit(lambda: None, terms, 2, record=False) == []


def test_every_training_of_the_package_runs_on_the_trainer(monkeypatch, tmp_path):
    """The command line's two stages (one trainer each) and a live training step through
    Trainer.step (counted); the capstone and the ceiling have no backward pass of their own
    (the test below)."""
    from mva_tutorial.training import live_training
    from mva_tutorial.training.run_config import TrainConfig
    from mva_tutorial.training.run_state import setup_run
    from mva_tutorial.training.train import run_steps

    steps = []
    real = Trainer.step

    def counted(self, batch, loss_fn):
        steps.append(self)
        return real(self, batch, loss_fn)

    monkeypatch.setattr(Trainer, "step", counted)
    state = setup_run(TrainConfig.from_preset("tiny", pretrain_steps=2, steps=3, select=False,
                                              val_every=100), tmp_path)
    run_steps(state)
    assert len(steps) == 5 and len(set(map(id, steps))) == 2  # one trainer a stage
    steps.clear()
    vols = torch.rand(6, 4, 8, 8, 8)
    live_training.train_refinement(vols, vols[:, 0] > 0.5, steps=3)
    assert len(steps) == 3


def test_no_module_but_the_trainer_runs_a_backward_pass():
    """Every training goes through Trainer.step: outside trainer.py and the backward of
    mixed_precision.py, no module of the package calls ``.backward()``."""
    import ast
    from pathlib import Path

    root = Path(__file__).resolve().parents[1] / "mva_tutorial"
    found = []
    for path in sorted(root.rglob("*.py")):
        if path.name in ("trainer.py", "mixed_precision.py"):
            continue
        for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
            if isinstance(node, ast.Call) and isinstance(node.func, ast.Attribute) \
                    and node.func.attr == "backward":
                found.append(f"{path.relative_to(root)}:{node.lineno}")
    assert found == []
