"""The one training loop of the package: :class:`Trainer`.

Every training here is the same loop: draw a batch, compute the loss terms, minimise their
weighted sum with one optimiser step, step the schedule, record. ``python -m mva_tutorial
train`` runs it once per stage (:func:`mva_tutorial.training.train.run_steps`, with its
validations, resume files and log records as the ``after_step`` callback), the live
trainings of notebooks 05 and 07 (:mod:`mva_tutorial.training.live_training`) and notebook
09's capstone (:func:`mva_tutorial.course.capstone.train_whole_model`) run it as it is.

>>> import torch
>>> w = torch.nn.Parameter(torch.tensor([4.0]))
>>> trainer = Trainer(torch.optim.SGD([w], lr=0.25))
>>> history = trainer.fit(lambda: None, lambda _: {"square": (w ** 2).sum()}, steps=3)
>>> [round(h["square"], 3) for h in history], round(float(w), 3)
([16.0, 4.0, 1.0], 0.5)
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterable, Mapping

import torch

from ..progress import progress_on
from .mixed_precision import backward_and_step

__all__ = ["Trainer"]

LossFn = Callable[[object], Mapping[str, torch.Tensor]]


class Trainer:
    """One optimiser (with its schedule) and the loop that trains with it.

    Args:
        optimizer: the optimiser of the parameters trained.
        scheduler: stepped after every optimiser step (None: a constant rate).
        weights: ``{term: weight}``: the loss is the sum of ``weights[term] * value`` over the
            terms the loss function returns (a stage may return some of them only); None: the
            plain sum of the terms.
        max_norm: the gradient norm of ``clip`` is clipped to it (None: no clipping).
        clip: the parameters whose gradient norm is clipped (default: the optimiser's).
        minimise: the name of the one term to minimise as it is (a loss function that returns
            its own weighted ``total``, as notebook 09's does), instead of a weighted sum.
        first_step: the step the first :meth:`step` takes, for the error messages (a resumed
            run, or a stage that starts after another).
        scaler: a ``torch.amp.GradScaler`` (fp16), or None.
        context: ``batch -> context manager`` around each step's forward and backward (the
            command line's fast path); None: none.

    A step (:meth:`step`) refuses a non-finite loss (``FloatingPointError``, with its terms)
    before any parameter moves.
    """

    def __init__(self, optimizer: torch.optim.Optimizer, scheduler=None,
                 weights: Mapping[str, float] | None = None, max_norm: float | None = None,
                 scaler: torch.amp.GradScaler | None = None,
                 context: Callable[[object], contextlib.AbstractContextManager] | None = None,
                 clip: Iterable[torch.nn.Parameter] | None = None,
                 minimise: str | None = None, first_step: int = 0):
        if weights is not None and minimise is not None:
            raise ValueError("give weights (a weighted sum of the terms) or minimise (one "
                             "term), not both")
        self.optimizer, self.scheduler, self.scaler = optimizer, scheduler, scaler
        self.weights = None if weights is None else dict(weights)
        self.max_norm, self.context, self.minimise = max_norm, context, minimise
        self.clip = (list(clip) if clip is not None
                     else [p for g in optimizer.param_groups for p in g["params"]])
        self.steps_done = first_step  # the step the next step() takes (its messages name it)

    def loss(self, terms: Mapping[str, torch.Tensor]) -> torch.Tensor:
        """What a step minimises: the term ``minimise``, or the weighted sum of ``terms``
        (scalar tensors)."""
        if self.minimise is not None:
            if self.minimise not in terms:
                raise KeyError(f"the loss function returned no {self.minimise!r} to minimise "
                               f"(it returned {sorted(terms)})")
            return terms[self.minimise].float()
        if self.weights is None:
            return sum(v.float() for v in terms.values())
        unweighted = sorted(set(terms) - set(self.weights))
        if unweighted:
            raise KeyError(f"the loss function returned {unweighted}, which have no weight "
                           f"(the weights are {sorted(self.weights)})")
        return sum(self.weights[name] * v.float() for name, v in terms.items())

    def step(self, batch, loss_fn: LossFn) -> tuple[torch.Tensor, dict]:
        """One optimiser step on ``batch``: ``loss_fn(batch)`` gives the terms; returns
        ``(loss, terms)``."""
        with self.context(batch) if self.context else contextlib.nullcontext():
            terms = dict(loss_fn(batch))
            loss = self.loss(terms)
            if not torch.isfinite(loss):
                raise FloatingPointError(
                    f"non-finite loss at step {self.steps_done}: "
                    f"{ {n: float(v) for n, v in terms.items()} }")
            self.optimizer.zero_grad(set_to_none=True)
            backward_and_step(loss, self.optimizer, self.clip, self.scaler, self.max_norm)
        if self.scheduler is not None:
            self.scheduler.step()
        self.steps_done += 1
        return loss, terms

    def fit(self, batches: Callable[[], object], loss_fn: LossFn, steps: int, *,
            after_step: Callable[[torch.Tensor, dict], None] | None = None,
            record: bool = True, desc: str | None = None, bar=None) -> list[dict]:
        """``steps`` steps: each draws ``batches()``, takes :meth:`step` and calls
        ``after_step(loss, terms)``.

        Returns the float value of every term of every step (``record``; an empty list
        otherwise, which spares a GPU a synchronisation a step). ``bar``: the tqdm bar to
        advance a step at a time (the command line's spans both stages); None: one of its own
        (``desc``) while progress bars are on.
        """
        from tqdm.auto import tqdm

        own = bar is None
        if own:
            bar = tqdm(total=steps, desc=desc, disable=desc is None or not progress_on(),
                       leave=False)
        history: list[dict] = []
        try:
            for _ in range(steps):
                loss, terms = self.step(batches(), loss_fn)
                if record:
                    history.append({n: float(v.detach()) for n, v in terms.items()})
                bar.update(1)
                if after_step is not None:
                    after_step(loss, terms)
        finally:
            if own:
                bar.close()
        return history
