"""How a run's steps are counted and scheduled: the learning rate of every stage
(:func:`cosine_schedule`), the step counts of a preset given in epochs
(:func:`steps_per_epoch`, :func:`steps_from_epochs`) and the warm-up steps of the type
schedule (:func:`uniform_type_steps`, DESIGN.md section 7).
"""

from __future__ import annotations

import dataclasses
import math

from .run_config import TrainConfig, check_fraction

__all__ = ["cosine_schedule", "steps_from_epochs", "steps_per_epoch", "uniform_type_steps"]


def cosine_schedule(steps: int):
    """The LambdaLR factor of every stage: cosine decay from 1 to 0.1 over ``steps``.

    >>> f = cosine_schedule(100)
    >>> f(0), round(f(50), 3), round(f(100), 3)
    (1.0, 0.55, 0.1)
    """
    return lambda s: 0.1 + 0.9 * 0.5 * (1 + math.cos(math.pi * min(s, steps) / max(1, steps)))


def uniform_type_steps(cfg: TrainConfig) -> int:
    """The warm-up steps of ``cfg`` with the type probabilities held uniform: the first
    ``round(cfg.uniform_types * cfg.pretrain_steps)``.

    >>> uniform_type_steps(TrainConfig.from_preset("reduced"))  # UNIFORM_TYPES of 5,000
    1500
    >>> uniform_type_steps(TrainConfig.from_preset("reduced", uniform_types=0))  # plain warm-up
    0
    """
    return int(round(check_fraction(cfg.uniform_types, "uniform_types") * cfg.pretrain_steps))


def steps_per_epoch(n_train: int, batch_size: int, world: int = 1) -> int:
    """Whole batches in one pass over ``n_train`` objects on ``world`` processes (the last,
    incomplete batch is dropped); ``ValueError`` when not even one fits.

    >>> steps_per_epoch(1000, 8), steps_per_epoch(1000, 8, world=4)
    (125, 31)
    """
    per_epoch = n_train // (batch_size * world)
    if per_epoch == 0:
        raise ValueError(f"the training split has {n_train} objects, fewer than one batch of "
                         f"{batch_size} on each of {world} process(es) (incomplete batches are "
                         "dropped); lower --batch-size or use more objects")
    return per_epoch


def steps_from_epochs(cfg: TrainConfig, n_train: int, world: int = 1) -> TrainConfig:
    """``cfg`` with its step counts from its ``epochs`` ``(warm-up, joint)`` and ``n_train``
    training objects at ``cfg.batch_size`` on ``world`` processes; ``cfg`` as it is without.
    An entry None keeps that stage's step count (``--steps`` or ``--pretrain-steps`` given).

    >>> c = TrainConfig(batch_size=8, epochs=(2.0, 12.0))
    >>> steps_from_epochs(c, 1000).pretrain_steps, steps_from_epochs(c, 1000).steps
    (250, 1500)
    >>> steps_from_epochs(TrainConfig(batch_size=8, steps=2, epochs=(2.0, None)), 1000).steps
    2
    """
    per_epoch = steps_per_epoch(n_train, cfg.batch_size, world)
    if cfg.epochs is None:
        return cfg
    warm, joint = cfg.epochs
    if (warm is not None and warm < 0) or (joint is not None and joint <= 0):
        raise ValueError(f"epochs must be (warm-up >= 0, joint > 0), got {cfg.epochs}")
    return dataclasses.replace(
        cfg, pretrain_steps=cfg.pretrain_steps if warm is None else round(warm * per_epoch),
        steps=cfg.steps if joint is None else max(1, round(joint * per_epoch)))
