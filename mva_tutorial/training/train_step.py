"""The command line's two stages on the one loop (:class:`~.trainer.Trainer`): each stage's
trainer (:func:`stage_trainer`), its batches (:func:`next_batch`, with the type schedule of
:func:`type_schedule` before each warm-up step) and its loss (:func:`stage_loss`);
:func:`train_step` is one step of them. :mod:`mva_tutorial.training.train` runs the stages;
:mod:`mva_tutorial.training.plan` times a step."""

from __future__ import annotations

import torch

from .fast_path import fast_step
from .mixed_precision import autocast
from .run_state import RunState, first_views, to_device
from .trainer import Trainer

__all__ = ["next_batch", "stage_loss", "stage_trainer", "type_schedule"]


def train_step(state: RunState, warming: bool) -> tuple[torch.Tensor, dict]:
    """One optimiser step of the warm-up (``warming``) or the joint stage; returns the loss
    and its terms. The fast path (``cfg.fast``): the batch checked once, the forward without
    value checks and, on the CPU, the stage's tuned thread count
    (:mod:`mva_tutorial.training.fast_path`)."""
    return stage_trainer(state, warming).step(next_batch(state, warming),
                                              stage_loss(state, warming))


def stage_trainer(state: RunState, warming: bool) -> Trainer:
    """The :class:`~mva_tutorial.training.trainer.Trainer` of a stage (made on first use):
    its Adam and cosine schedule, the config's loss weights, the gradient clipped to norm 5
    over the whole model, fp16's loss scaler and the fast path as each step's context."""
    if warming not in state.trainers:
        opt, sched = (state.warm_opt, state.warm_sched) if warming else (state.opt, state.sched)
        tuner = state.tuners[warming]
        fast = (lambda batch: fast_step(batch, tuner)) if state.cfg.fast else None
        state.trainers[warming] = Trainer(opt, sched, state.cfg.weights, max_norm=5.0,
                                          scaler=state.scaler, context=fast,
                                          clip=state.model.parameters(),
                                          first_step=state.step)
    return state.trainers[warming]


def next_batch(state: RunState, warming: bool) -> dict:
    """The batch of the step ``state.step`` on the run's device, after the type schedule of a
    warm-up step: the warm-up's with ``cfg.n_views`` views, the joint stage's with a number of
    views drawn in ``state.views``."""
    cfg = state.cfg
    if warming:
        type_schedule(state)
        return to_device(first_views(next(state.warm_batches), cfg.n_views), state.dev)
    lo, hi = state.views
    k = int(torch.randint(lo, hi + 1, (1,), generator=state.view_rng))
    return to_device(first_views(next(state.joint_batches), k), state.dev)


def stage_loss(state: RunState, warming: bool):
    """``batch -> terms`` of the stage: the loss module under the run's precision."""
    def terms(batch: dict) -> dict:
        with autocast(state.cfg.precision, state.dev):  # fp32: nothing (mixed_precision)
            return state.stages(batch, warmup=warming)
    return terms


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
