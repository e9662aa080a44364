"""What a resume file needs beyond the weights for a run to continue exactly.

A run killed and resumed ends with the same weights as one that was never stopped (on the same
machine and thread count) when everything random continues where it stopped:

- :class:`BatchStream`, the endless shuffled batches of one stage, knows its epoch, how many
  batches of it were used and the state of the shared shuffling generator when the epoch's
  order was drawn; loaded back, it draws the same order and skips the used batches without
  loading them;
- :func:`rng_state` / :func:`set_rng_state` keep torch's global generator (the dataset's random
  views), the run's own generators, numpy's and Python's, and CUDA's where it is used;
- :func:`config_difference` names what a resume would change (another ``--seed``, another
  preset, another learning rate ...), which :func:`mva_tutorial.training.run_state.setup_run`
  refuses; only the number of joint steps may change (a run continued for longer).

Everything is stored as tensors and plain numbers, so resume files stay ``weights_only``.
"""

from __future__ import annotations

import random
from collections.abc import Iterator

import numpy as np
import torch

__all__ = ["BatchStream", "config_difference", "RESUMABLE_CHANGES", "rng_state", "set_rng_state"]


class _SkipFirst(torch.utils.data.Sampler):
    """``base``'s indices, the first ``skip`` of one pass dropped."""

    def __init__(self, base):
        self.base, self.skip = base, 0

    def __len__(self) -> int:
        return len(self.base)

    def __iter__(self) -> Iterator[int]:
        skip, self.skip = self.skip, 0
        it = iter(self.base)
        for _ in range(skip):
            next(it, None)
        yield from it


class BatchStream:
    """Endless shuffled batches of ``dataset``, epoch after epoch, that can be saved and loaded
    mid-epoch (:meth:`state_dict`, :meth:`load_state_dict`).

    With one process the order is a ``RandomSampler`` on ``gen`` (as ``DataLoader(...,
    shuffle=True, generator=gen)`` draws it); under ``torchrun`` a ``DistributedSampler`` whose
    epoch is set, so every rank draws a different shard each epoch.
    """

    def __init__(self, dataset, batch_size: int, gen: torch.Generator, world: int = 1,
                 rank: int = 0, seed: int = 0, workers: int = 0, pin_memory: bool = False):
        if world > 1:
            base = torch.utils.data.DistributedSampler(dataset, world, rank, seed=seed)
            self._dist = base
        else:
            base = torch.utils.data.RandomSampler(dataset, generator=gen)
            self._dist = None
        self.gen, self.batch_size = gen, int(batch_size)
        self.sampler = _SkipFirst(base)
        # generator=gen: the loader's own draw at each epoch comes from gen, as with shuffle
        # workers > 0: items read in worker processes (kept across epochs), batches in pinned
        # memory for a GPU when pin_memory
        self.loader = torch.utils.data.DataLoader(
            dataset, batch_size, sampler=self.sampler, drop_last=True, generator=gen,
            num_workers=int(workers), pin_memory=pin_memory,
            persistent_workers=int(workers) > 0,
            multiprocessing_context="spawn" if int(workers) > 0 else None)
        self.epoch, self.used, self._it, self._order = 0, 0, None, None

    def __iter__(self) -> BatchStream:
        return self

    def __next__(self) -> dict:
        while True:
            if self._it is None:
                if self._dist is not None:
                    self._dist.set_epoch(self.epoch)
                self._order = self.gen.get_state()  # before the epoch's draws
                self._it = iter(self.loader)
            try:
                batch = next(self._it)
            except StopIteration:
                self._it, self.epoch, self.used = None, self.epoch + 1, 0
                continue
            self.used += 1
            return batch

    @property
    def in_epoch(self) -> bool:
        """Whether an epoch's order is drawn and partly used."""
        return self._it is not None

    def state_dict(self) -> dict:
        """``epoch``, ``used`` batches of it, and the generator's state when its order was
        drawn (``order_state``; absent between epochs)."""
        out = {"epoch": self.epoch, "used": self.used if self.in_epoch else 0}
        if self.in_epoch and self._order is not None:
            out["order_state"] = self._order
        return out

    def load_state_dict(self, state: dict, restore_generator: bool) -> None:
        """Continue at ``state``: the next batch is the one after the ``used`` ones of its
        epoch. ``restore_generator`` is for the stream that runs next: it sets the shared
        generator back to when that epoch's order was drawn. Without it (a stream that will
        not run again, such as the warm-up's in the joint stage) only the epoch is kept and
        the shared generator is not touched."""
        self.epoch, self.used, self._it = int(state["epoch"]), 0, None
        self._order = state.get("order_state")
        used = int(state.get("used", 0))
        if used and restore_generator:
            if self._order is not None:
                self.gen.set_state(self._order)
            self.sampler.skip = used * self.batch_size
            self.used = used
            if self._dist is not None:
                self._dist.set_epoch(self.epoch)
            self._it = iter(self.loader)


def rng_state(generators: dict[str, torch.Generator]) -> dict:
    """The states of torch's, numpy's and Python's global generators (and CUDA's, where
    initialised) and of ``generators`` (name -> generator), as tensors."""
    np_state = np.random.get_state()  # noqa: NPY002  (the legacy global state is saved)
    py_version, py_state, py_gauss = random.getstate()
    out = {"torch": torch.get_rng_state(),
           "numpy": {"keys": torch.from_numpy(np_state[1].astype(np.int64)),
                     "pos": int(np_state[2]), "has_gauss": int(np_state[3]),
                     "gauss": float(np_state[4])},
           "python": {"version": int(py_version), "state": torch.tensor(py_state,
                                                                        dtype=torch.int64),
                      "gauss": py_gauss},
           "generators": {k: g.get_state() for k, g in generators.items()}}
    if torch.cuda.is_available() and torch.cuda.is_initialized():
        out["cuda"] = torch.cuda.get_rng_state_all()
    return out


def set_rng_state(state: dict, generators: dict[str, torch.Generator]) -> None:
    """Set back what :func:`rng_state` saved (the generators of ``generators`` by name)."""
    torch.set_rng_state(state["torch"])
    n = state["numpy"]
    np.random.set_state(("MT19937", n["keys"].numpy().astype(np.uint32),  # noqa: NPY002
                         n["pos"], n["has_gauss"], n["gauss"]))
    p = state["python"]
    random.setstate((p["version"], tuple(int(x) for x in p["state"].tolist()), p["gauss"]))
    for k, g in generators.items():
        if k in state.get("generators", {}):
            g.set_state(state["generators"][k])
    if "cuda" in state and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda"])


RESUMABLE_CHANGES = ("steps",)
"""The config fields a resume may change: more (or fewer) joint steps continue the run."""


def config_difference(saved: dict | None, now: dict,
                      allowed: tuple[str, ...] = RESUMABLE_CHANGES,
                      defaults: dict | None = None) -> list[str]:
    """``"seed 0 -> 1"`` for every field of the run's config, ``allowed`` aside, that differs
    from the one the resume file was written with (empty when none, or when the file records
    none). A field the file does not record (it predates the field) counts as its value in
    ``defaults``: the run that wrote it behaved as the default does.

    >>> config_difference({"seed": 0, "steps": 3}, {"seed": 1, "steps": 5})
    ['seed 0 -> 1']
    >>> config_difference({"seed": 0}, {"seed": 0, "workers": 0}, defaults={"workers": 0})
    []
    """
    if not saved:
        return []
    saved = {**(defaults or {}), **saved}
    keys = sorted((set(saved) | set(now)) - set(allowed))
    return [f"{k} {saved.get(k)!r} -> {now.get(k)!r}" for k in keys
            if _plain(saved.get(k)) != _plain(now.get(k))]


def _plain(value):
    if isinstance(value, (list, tuple)):
        return [_plain(v) for v in value]
    if isinstance(value, dict):
        return {k: _plain(v) for k, v in value.items()}
    return value
