"""The training fast path: each batch's values checked once (:func:`check_batch`), the step
run with the models' value checks off (:func:`fast_step`), and the CPU thread count that
gives the fastest steps, found by measuring (:class:`ThreadTuner`). ``train`` uses it unless
``--no-fast``; docs/performance.md measures it.
"""

from __future__ import annotations

import contextlib
import statistics
import time

import torch

__all__ = ["check_batch", "fast_step", "ThreadTuner"]


def check_batch(batch: dict) -> None:
    """The value checks of a training batch in one place, with one host-device
    synchronisation: every floating tensor finite, ``rgb``, ``nocs``, ``novel_rgb`` and
    floating masks in ``[0, 1]`` (to 1e-3, as the models' entry checks allow).
    ``ValueError`` naming the first bad entry. ``train`` calls it on every batch and then
    runs the step in :func:`~mva_tutorial.ops.input_checks.trusted_inputs`, so the forward itself
    makes no value checks (shapes are still checked everywhere)."""
    names, flags = [], []
    for key, x in batch.items():
        if not isinstance(x, torch.Tensor) or not x.is_floating_point() or x.numel() == 0:
            continue
        x = x.detach()
        names.append(f"{key} holds NaN or inf")
        flags.append(torch.isfinite(x).all())
        if key in ("rgb", "nocs", "novel_rgb") or key.endswith("mask"):
            names.append(f"{key} must lie in [0, 1]")
            flags.append((x.min() >= -1e-3) & (x.max() <= 1 + 1e-3))
    if not flags:
        return
    ok = torch.stack(flags).tolist()  # the one synchronisation
    bad = [n for n, good in zip(names, ok) if not good]
    if bad:
        raise ValueError(f"training batch: {bad[0]}")


@contextlib.contextmanager
def fast_step(batch: dict, tuner: ThreadTuner | None = None, autocast: bool = False):
    """One training step on the fast path: :func:`check_batch` (one synchronisation), then the
    step's body with the models' value checks off
    (:func:`~mva_tutorial.ops.input_checks.trusted_inputs`) and, with a ``tuner``, its thread
    count::

        with fast_step(batch, tuner):
            loss = ...; loss.backward(); opt.step()

    ``autocast``: run the body in ``torch.autocast`` (bfloat16) on the batch's device, meant
    for CUDA; the splat, the camera geometry and the renderer's sampling stay in float32.
    Tried on the CPU for ``ours`` and ``r2n2`` (the test); not for ``dnp`` (its predicted
    camera fails the rotation check in bfloat16), and not on a GPU. Off by default (on these
    CPUs bfloat16 is slower than float32 without AMX).
    """
    from ..ops.input_checks import trusted_inputs

    check_batch(batch)
    with contextlib.ExitStack() as stack:
        if tuner is not None:
            stack.enter_context(tuner)
        stack.enter_context(trusted_inputs())
        if autocast:
            device = next((x.device.type for x in batch.values()
                           if isinstance(x, torch.Tensor)), "cpu")
            stack.enter_context(torch.autocast(device, dtype=torch.bfloat16))
        yield


class ThreadTuner:
    """Picks the intra-op CPU thread count that gives the fastest steps, by measuring.

    On two cores shared with other work, two OpenMP threads can run a step several times
    *slower* than one (every parallel region ends in a barrier that waits for a descheduled
    thread); on an idle machine two threads are faster. So the tuner times ``trials`` steps
    with each candidate (alternately), keeps the fastest (lowest median) for the next
    ``every`` steps, then measures again. It changes only the thread count, never the
    arithmetic (the result of a step does not depend on it beyond float rounding of
    reductions). Use one tuner per kind of step (warm-up and joint steps differ)::

        tuner = ThreadTuner()
        for batch in batches:
            with tuner:
                ...one training step...
        tuner.restore()

    Args:
        candidates: thread counts to try; default ``{1, torch.get_num_threads()}``.
        trials: timed steps per candidate in each measuring round.
        every: steps run with the chosen count between two measuring rounds.
    """

    def __init__(self, candidates=None, trials: int = 2, every: int = 100):
        self.initial = torch.get_num_threads()
        cands = candidates if candidates is not None else {1, self.initial}
        self.candidates = sorted({int(c) for c in cands if int(c) >= 1})
        self.trials, self.every = int(trials), int(every)
        self.chosen = self.initial if self.initial in self.candidates else self.candidates[0]
        self.history: list[tuple[int, int]] = []  # (step, chosen) after each measuring round
        self._step, self._times, self._t0, self._threads = 0, {}, 0.0, self.initial

    def _plan(self) -> int | None:
        """The count to time at this step (None: run with the chosen one, untimed)."""
        if len(self.candidates) < 2:
            return None
        period = self.trials * len(self.candidates) + self.every
        i = (self._step - 1) % period  # step 0 (allocations, first-call costs) is not timed
        if self._step == 0 or i >= self.trials * len(self.candidates):
            return None
        return self.candidates[i % len(self.candidates)]

    def __enter__(self):
        trial = self._plan()
        self._threads = self.chosen if trial is None else trial
        if torch.get_num_threads() != self._threads:
            torch.set_num_threads(self._threads)
        self._timed = trial is not None
        self._t0 = time.perf_counter()
        return self

    def __exit__(self, *exc):
        if exc[0] is not None:
            return False
        if self._timed:
            self._times.setdefault(self._threads, []).append(time.perf_counter() - self._t0)
            if all(len(self._times.get(c, ())) >= self.trials for c in self.candidates):
                self.chosen = min(self.candidates,
                                  key=lambda c: statistics.median(self._times[c]))
                self.history.append((self._step, self.chosen))
                self._times = {}
        self._step += 1
        return False

    def restore(self) -> None:
        """Set the thread count back to what it was when the tuner was made."""
        torch.set_num_threads(self.initial)
