"""The methods that ``train`` and ``evaluate`` know, and their training losses.

``ours`` is the paper's model with all five symmetry types; ``ours_nosym`` is the same model
predicting one coordinate per pixel (identity only). The baselines of the paper's section 4:
``dnp`` (Depth and Pose, :class:`~mva_tutorial.models.dnp.DepthPoseModel`) and ``r2n2``
(3D-R2N2, :class:`~mva_tutorial.models.r2n2.R2N2Model`).

Each method is a :class:`MethodSpec` in :data:`METHODS`: its model and config classes, the
config fields the method fixes, its training loss (one ``forward(batch)`` -> dict of terms)
and the default weight of every term. ``train`` sums ``weight * term``.
"""

from __future__ import annotations

import dataclasses

import torch
from torch import nn

from .models import ModelConfig, MultiViewAggregator, occupancy_loss
from .models.dnp import DepthPoseModel, DnPConfig, depth_loss, pose_loss
from .models.r2n2 import R2N2Config, R2N2Model
from .symmetry import TYPES, coord_loss, spurious_loss


def _view_loss(model: nn.Module, out: dict, batch: dict) -> torch.Tensor:
    """L_vs: mean L1 of the rendered novel views ``(B, V, 3, H, W)`` against ``novel_rgb``."""
    views = model.render(out["volume"], batch["K"], batch["novel_cam2world"])  # (B, V, 3, H, W)
    return (views - batch["novel_rgb"]).abs().mean()


class TrainingLoss(nn.Module):
    """Wraps a model so that one ``forward(batch)`` returns the loss terms of a training step.

    Everything that has parameters runs inside this forward, so DistributedDataParallel can
    wrap it and synchronise every gradient. This one is ours: L_c, L_s, L_vol and L_vs.
    L_c keeps every type's coordinates learning (``min_coord_weight = 1 / G``; see
    :func:`~mva_tutorial.symmetry.coord_loss`); for ``ours_nosym`` (G = 1) that is equation 1.
    """

    def __init__(self, model: nn.Module):
        super().__init__()
        self.model = model

    def forward(self, batch: dict) -> dict[str, torch.Tensor]:
        m = self.model
        c = m.config
        out = m(batch["rgb"], batch["mask"])
        b, k = batch["rgb"].shape[:2]
        coords = out["coords"].flatten(0, 1)  # (B*K, G, 3, H, W)
        probs = out["probs"].flatten(0, 1)  # (B*K, G, H, W)
        mask = batch["mask"].flatten(0, 1)  # (B*K, 1, H, W)
        target = batch["nocs"].flatten(0, 1) - 0.5  # centred canonical coordinates
        field = batch["distance_field"].repeat_interleave(k, dim=0)  # (B*K, 1, S, S, S)
        views = m.render(out["volume"], batch["K"], batch["novel_cam2world"])  # (B, V, 3, H, W)
        return {
            "coord": coord_loss(coords, probs, target, mask, types=c.types,
                                min_coord_weight=1.0 / len(c.types)),
            "spurious": spurious_loss(coords, probs, field, mask, n=c.n_cont, types=c.types),
            "vol": occupancy_loss(out["occupancy_logits"], batch["occupancy"]),
            "view": (views - batch["novel_rgb"]).abs().mean(),
        }


class DnPLoss(TrainingLoss):
    """DnP's terms: ``depth`` (L1 on foreground pixels against ``batch["depth"]``), ``pose``
    (L1 on the pose vector of ``batch["cam2world"]``), ``vol`` and ``view`` as ours."""

    def forward(self, batch: dict) -> dict[str, torch.Tensor]:
        m = self.model
        out = m(batch["rgb"], batch["mask"], K=batch["K"])
        return {
            "depth": depth_loss(out["depth"], batch["depth"], batch["mask"]),
            "pose": pose_loss(out["pose"], batch["cam2world"], m.config.distance),
            "vol": occupancy_loss(out["occupancy_logits"], batch["occupancy"]),
            "view": _view_loss(m, out, batch),
        }


class R2N2Loss(TrainingLoss):
    """3D-R2N2's terms: ``vol`` and ``view`` as ours."""

    def forward(self, batch: dict) -> dict[str, torch.Tensor]:
        out = self.model(batch["rgb"], batch["mask"])
        return {"vol": occupancy_loss(out["occupancy_logits"], batch["occupancy"]),
                "view": _view_loss(self.model, out, batch)}


@dataclasses.dataclass(frozen=True)
class MethodSpec:
    """One trainable method: how to build it, train it and rebuild it from a checkpoint."""

    model_class: type  # takes one config instance
    config_class: type  # a dataclass with tiny(**kw), to_dict() and from_dict(d)
    loss_class: type  # TrainingLoss subclass: forward(batch) -> dict of loss terms
    weights: dict  # default weight of every loss term (the keys are the terms)
    fixed: dict = dataclasses.field(default_factory=dict)  # config fields set by the method
    description: str = ""

    def config_fields(self) -> set[str]:
        return {f.name for f in dataclasses.fields(self.config_class)}


_OURS_WEIGHTS = dict(coord=1.0, spurious=1.0, vol=1.0, view=1.0)

METHODS: dict[str, MethodSpec] = {
    "ours": MethodSpec(MultiViewAggregator, ModelConfig, TrainingLoss, _OURS_WEIGHTS,
                       dict(types=TYPES), "the paper's model, all five symmetry types"),
    "ours_nosym": MethodSpec(MultiViewAggregator, ModelConfig, TrainingLoss, _OURS_WEIGHTS,
                             dict(types=("identity",)), "ours, one coordinate per pixel"),
    "dnp": MethodSpec(DepthPoseModel, DnPConfig, DnPLoss,
                      dict(depth=1.0, pose=1.0, vol=1.0, view=1.0),
                      description="Depth and Pose baseline (supervised depth and camera)"),
    "r2n2": MethodSpec(R2N2Model, R2N2Config, R2N2Loss, dict(vol=1.0, view=1.0),
                       description="3D-R2N2 baseline (3D conv GRU over the views, in order)"),
}


def method_spec(method: str) -> MethodSpec:
    """The :class:`MethodSpec` of ``method``; ``ValueError`` naming the known ones."""
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; choose one of {sorted(METHODS)}")
    return METHODS[method]


def model_config(method: str, size: str = "default", **overrides):
    """The config of ``method`` at ``size`` (``"default"`` or ``"tiny"``)."""
    spec = method_spec(method)
    kw = dict(spec.fixed, **overrides)
    if size == "tiny":
        return spec.config_class.tiny(**kw)
    if size != "default":
        raise ValueError(f"size must be 'default' or 'tiny', got {size!r}")
    return spec.config_class(**kw)


def build_model(method: str, size: str = "default", **overrides) -> nn.Module:
    """A fresh, untrained model of ``method``."""
    return method_spec(method).model_class(model_config(method, size, **overrides))


def training_loss(method: str, model: nn.Module) -> nn.Module:
    """The module whose ``forward(batch)`` gives ``method``'s loss terms for ``model``."""
    return method_spec(method).loss_class(model)


def loss_weights(method: str, weights: dict | None = None) -> dict[str, float]:
    """``method``'s default loss weights, or ``weights`` checked to name exactly its terms."""
    default = method_spec(method).weights
    if weights is None:
        return dict(default)
    if set(weights) != set(default):
        raise ValueError(f"weights for {method!r} must name exactly its loss terms "
                         f"{sorted(default)}, got {sorted(weights)}")
    return {k: float(weights[k]) for k in default}
