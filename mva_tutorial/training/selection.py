"""Checkpoint selection on the validation split: each stage of a run keeps its best state.

Every method is trained the same way (:mod:`mva_tutorial.training.train`): the warm-up ends with the
per-pixel networks of its best validation (the lowest sum of the validated warm-up terms,
e.g. DnP's depth and pose L1), and the run ends with the model of its best validation IoU,
so a method whose validation figures swing between checkpoints is judged by its best one
and the test split is never looked at. The best state is a file, ``<method>_best.pt`` beside
the run's resume file, so that it survives ``--resume`` and every process of a distributed
run reads the same weights.
"""

from __future__ import annotations

import math
import os
from pathlib import Path

import torch

from ..files import atomic_write

__all__ = ["BestState", "joint_score", "warmup_score"]

STAGES = ("warmup", "joint")


def warmup_score(record: dict[str, float], weights: dict[str, float] | None = None) -> float:
    """The warm-up's selection score (lower is better): the sum of its validated terms
    ``val_<term>``, each with the loss weight of ``<term>`` (1 without ``weights``), as the
    warm-up trains on them.

    >>> warmup_score({"val_depth": 0.1, "val_pose": 0.4})
    0.5
    >>> warmup_score({"val_depth": 0.25, "val_pose": 0.5}, {"depth": 2.0, "pose": 1.0})
    1.0
    """
    if not record:
        raise ValueError("warmup_score needs at least one validated term")
    weights = weights or {}
    return float(sum(weights.get(k.removeprefix("val_"), 1.0) * v for k, v in record.items()))


def joint_score(record: dict[str, float]) -> float:
    """The joint stage's selection score (lower is better): minus the validation IoU.

    >>> joint_score({"val_iou": 0.5, "val_l1x100": 3.0})
    -0.5
    """
    return -float(record["val_iou"])


class BestState:
    """The best validated state of the current stage, kept in the file ``path``.

    ``offer`` records a state when its score is the lowest of its stage so far (the file is
    replaced atomically); ``restore`` loads the stage's best weights into a model. A stage's
    first offer replaces a best of the other stage: the file holds one stage at a time.

    >>> import tempfile
    >>> net = torch.nn.Linear(1, 1)
    >>> best = BestState(Path(tempfile.mkdtemp()) / "m_best.pt")
    >>> best.offer("joint", 10, -0.4, net), best.offer("joint", 20, -0.3, net)
    (True, False)
    >>> best.step("joint")
    10
    """

    def __init__(self, path: str | os.PathLike):
        self.path = Path(path)

    def _read(self) -> dict | None:
        if not self.path.exists():
            return None
        try:
            return torch.load(self.path, map_location="cpu", weights_only=True)
        except Exception as e:  # noqa: BLE001 - re-raised with the reason
            first = (str(e).strip().splitlines() or [""])[0][:200]
            raise ValueError(f"{self.path} is not a readable best-state file "
                             f"({type(e).__name__}: {first}); delete it (the run then selects "
                             "among the states it validates from now on)") from e

    def _held(self, stage: str) -> dict | None:
        if stage not in STAGES:
            raise ValueError(f"stage must be one of {STAGES}, got {stage!r}")
        held = self._read()
        return held if held is not None and held.get("stage") == stage else None

    def offer(self, stage: str, step: int, score: float, model: torch.nn.Module) -> bool:
        """Keep ``model``'s weights at ``step`` if ``score`` beats the stage's best; returns
        whether it did. A non-finite score is never kept."""
        if not math.isfinite(score):
            return False
        held = self._held(stage)
        if held is not None and held["score"] <= score:
            return False
        state = {k: v.detach().cpu().clone() for k, v in model.state_dict().items()}
        payload = {"stage": stage, "step": int(step), "score": float(score), "state_dict": state}
        atomic_write(self.path, lambda tmp: torch.save(payload, tmp))
        return True

    def latest_step(self) -> int | None:
        """The step of the state the file holds, whichever stage (None: no file). Reading it
        also checks the file: a damaged one is a ``ValueError`` here, at the start of a run."""
        held = self._read()
        return None if held is None else int(held["step"])

    def step(self, stage: str) -> int | None:
        """The step of the stage's best state, or None when the stage has none yet."""
        held = self._held(stage)
        return None if held is None else int(held["step"])

    def restore(self, stage: str, model: torch.nn.Module) -> int | None:
        """Load the stage's best weights into ``model``; returns their step (None: nothing
        to restore, the model is left as it is)."""
        held = self._held(stage)
        if held is None:
            return None
        device = next(model.parameters()).device
        try:
            model.load_state_dict({k: v.to(device) for k, v in held["state_dict"].items()})
        except RuntimeError as e:
            detail = "; ".join(x.strip() for x in str(e).splitlines()[:3] if x.strip())
            raise ValueError(f"{self.path} holds another model's weights ({detail[:300]}); "
                             "delete it") from e
        return int(held["step"])

    def clear(self) -> None:
        """Forget the best state (a run that starts from step 0)."""
        self.path.unlink(missing_ok=True)
