"""One optimiser step of the training loop (:func:`train_step`), the type schedule it applies
before each warm-up step (:func:`type_schedule`). :mod:`mva_tutorial.training.train` runs the loop
around it; :mod:`mva_tutorial.training.plan` times it."""

from __future__ import annotations

import contextlib

import torch

from .fast_path import fast_step
from .mixed_precision import autocast, backward_and_step
from .run_state import RunState, first_views, to_device

__all__ = ["type_schedule"]


def train_step(state: RunState, warming: bool) -> tuple[torch.Tensor, dict]:
    """One optimiser step of the warm-up (``warming``) or the joint stage; returns the loss
    and its terms. The fast path (``cfg.fast``): the batch checked once, the forward without
    value checks and, on the CPU, the stage's tuned thread count
    (:mod:`mva_tutorial.training.fast_path`)."""
    cfg = state.cfg
    if warming:
        type_schedule(state)
        batch = to_device(first_views(next(state.warm_batches), cfg.n_views), state.dev)
        o, sc = state.warm_opt, state.warm_sched
    else:
        lo, hi = state.views
        k = int(torch.randint(lo, hi + 1, (1,), generator=state.view_rng))
        batch = to_device(first_views(next(state.joint_batches), k), state.dev)
        o, sc = state.opt, state.sched
    with fast_step(batch, state.tuners[warming]) if cfg.fast else contextlib.nullcontext():
        with autocast(cfg.precision, state.dev):  # fp32: nothing (training.mixed_precision)
            terms = state.stages(batch, warmup=warming)
            loss = sum(cfg.weights[name] * v.float() for name, v in terms.items())
        if not torch.isfinite(loss):
            raise FloatingPointError(f"non-finite loss at step {state.step}: "
                                     f"{ {n: float(v) for n, v in terms.items()} }")
        o.zero_grad(set_to_none=True)
        backward_and_step(loss, o, state.model.parameters(), state.scaler, max_norm=5.0)
    sc.step()
    return loss, terms


def type_schedule(state: RunState) -> None:
    """The type schedule before warm-up step ``state.step``: P held uniform in the warm-up's
    terms for the first ``state.n_uniform`` steps; at step ``n_uniform`` the probability head
    is zeroed (P uniform, the ``types_compete`` event) and the types compete from then on."""
    warm, n = state.warm, state.n_uniform
    if n == 0:  # no schedule, or a warm-up without types (run_state: n_uniform)
        return
    warm.uniform_types = state.step < n
    if state.step == n:
        state.model.encoder.reset_type_head()
        state.log({"event": "types_compete", "step": n})
