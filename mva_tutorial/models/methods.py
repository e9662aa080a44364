"""The methods that ``train`` and ``evaluate`` know, and their training losses.

``ours`` is the paper's model with all five symmetry types; ``ours_nosym`` is the same model
predicting one coordinate per pixel (identity only); ``ours_cont`` predicts the single type
``rot_cont_z``, so every pixel is splatted as a ring about z: with the other two it separates
"lifting with a closure" from "inferring each object's symmetry". The baselines of the paper's
section 4: ``dnp`` (Depth and Pose, :class:`~mva_tutorial.models.dnp.DepthPoseModel`) and ``r2n2``
(3D-R2N2, :class:`~mva_tutorial.models.r2n2.R2N2Model`).

Each method is a :class:`MethodSpec` in :data:`METHODS`: its model and config classes, the
config fields the method fixes, its training loss (one ``forward(batch)`` -> dict of terms)
and the default weight of every term. ``train`` sums ``weight * term``.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence

import torch
from torch import nn

from ..data.config import CONFIGS as DATASET_CONFIGS
from ..ops.symmetry import TYPES, coord_loss, spurious_loss
from . import ModelConfig, MultiViewAggregator, occupancy_loss
from .dnp import DepthPoseModel, DnPConfig, depth_loss, pose_loss
from .r2n2 import R2N2Config, R2N2Model

__all__ = ["build_model", "CoordWarmup", "DepthPoseWarmup", "DnPLoss", "foreground_shares",
           "joint_terms", "JointLoss", "loss_weights", "method_spec", "METHODS", "MethodSpec",
           "model_config", "MODEL_SIZES", "PAPER_SCALE", "R2N2Loss", "resolve_method",
           "training_loss", "TrainingLoss", "warmup_loss"]

MODEL_SIZES = ("default", "tiny", "paper")  # the sizes model_config takes

PAPER_SCALE = {"image_size": DATASET_CONFIGS["paper"].image_size,
               "resolution": DATASET_CONFIGS["paper"].grid, "ray_grid": 56, "depth_samples": 64}
"""The model fields of the ``paper`` size: the paper's 224 x 224 inputs and renders and its
32^3 grid, taken from the ``paper`` dataset config (one place for both), its renderer's 56 x 56
rays of 64 depth samples (section 4, appendix A2); every other field is the ``default``
size's (the paper gives no widths: DESIGN.md section 7).

>>> PAPER_SCALE["image_size"], PAPER_SCALE["resolution"]
(224, 32)
"""



def _view_loss(model: nn.Module, out: dict, batch: dict) -> torch.Tensor:
    """L_vs: mean L1 of the rendered novel views ``(B, V, 3, H, W)`` against ``novel_rgb``."""
    views = model.render(out["volume"], batch["K"], batch["novel_cam2world"])  # (B, V, 3, H, W)
    return _view_l1(views, batch)


def _view_l1(views: torch.Tensor, batch: dict) -> torch.Tensor:
    """Mean L1 of rendered views ``(B, V, 3, H, W)`` against ``batch["novel_rgb"]``."""
    return (views - batch["novel_rgb"]).abs().mean()


def _symmetry_terms(types: Sequence[str], n_cont: int, coords: torch.Tensor,
                    probs: torch.Tensor, batch: dict) -> dict[str, torch.Tensor]:
    """L_c and L_s of f_theta's ``coords (B*K, G, 3, H, W)`` and ``probs (B*K, G, H, W)``."""
    k = batch["rgb"].shape[1]
    mask = batch["mask"].flatten(0, 1)  # (B*K, 1, H, W)
    target = batch["nocs"].flatten(0, 1) - 0.5  # centred canonical coordinates
    field = batch["distance_field"].repeat_interleave(k, dim=0)  # (B*K, 1, S, S, S)
    return {"coord": coord_loss(coords, probs, target, mask, types=types,
                                min_coord_weight=1.0 / len(types)),
            "spurious": spurious_loss(coords, probs, field, mask, n=n_cont, types=types)}


def joint_terms(out: dict, views: torch.Tensor, batch: dict, types: Sequence[str] = TYPES,
                n_cont: int = 16) -> dict[str, torch.Tensor]:
    """The four terms of ours' joint objective (section 3.3): ``coord`` (L_c), ``spurious``
    (L_s), ``vol`` (L_vol) and ``view`` (L_vs), unweighted.

    Args:
        out: the model's output: ``coords (B, K, G, 3, H, W)``, ``probs (B, K, G, H, W)``,
            ``occupancy_logits (B, 1, R, R, R)``.
        views: ``(B, V, 3, H, W)``, the novel views rendered from ``out["volume"]``.
        batch: a collated batch (``rgb``, ``mask``, ``nocs``, ``distance_field``,
            ``occupancy``, ``novel_rgb``).
        types, n_cont: the model's symmetry types and the continuous closure's points
            (``model.config.types``, ``model.config.n_cont``).

    :class:`JointLoss` computes these for training; notebook 09's capstone for the
    student's model, with the same numbers (``tests/test_capstone.py``).
    """
    return {**_symmetry_terms(types, n_cont, out["coords"].flatten(0, 1),
                              out["probs"].flatten(0, 1), batch),
            "vol": occupancy_loss(out["occupancy_logits"], batch["occupancy"]),
            "view": _view_l1(views, batch)}


class TrainingLoss(nn.Module):
    """The base of every method's loss: wraps a model so that one ``forward(batch)`` returns
    the loss terms of a training step (a dict of scalar tensors, unweighted).

    Everything that has parameters runs inside this forward, so DistributedDataParallel can
    wrap it and synchronise every gradient. :class:`JointLoss` is ours, :class:`DnPLoss` and
    :class:`R2N2Loss` the baselines'.
    """

    def __init__(self, model: nn.Module):
        super().__init__()
        self.model = model

    def forward(self, batch: dict) -> dict[str, torch.Tensor]:
        raise NotImplementedError(f"{type(self).__name__} must define forward(batch)")


class JointLoss(TrainingLoss):
    """Ours' joint objective (section 3.3): L_c, L_s, L_vol and L_vs (:func:`joint_terms`).
    L_c keeps every type's coordinates learning (``min_coord_weight = 1 / G``; see
    :func:`~mva_tutorial.ops.symmetry.coord_loss`); for ``ours_nosym`` (G = 1) that is equation 1.
    """

    def forward(self, batch: dict) -> dict[str, torch.Tensor]:
        m = self.model
        out = m(batch["rgb"], batch["mask"])
        views = m.render(out["volume"], batch["K"], batch["novel_cam2world"])  # (B, V, 3, H, W)
        return joint_terms(out, views, batch, m.config.types, m.config.n_cont)


class CoordWarmup(nn.Module):
    """The warm-up stage of ours: f_theta alone on its per-pixel terms L_c and L_s.

    Holds only ``model.encoder`` (so DistributedDataParallel synchronises just f_theta) and
    costs about a sixth of a joint step: no splat, no 3D UNet, no renderer. ``train`` runs
    ``pretrain_steps`` of it before the joint steps (docs/training.md, "Two stages").

    With ``uniform_types`` set (the first part of the type schedule,
    :data:`~mva_tutorial.training.run_config.UNIFORM_TYPES`), L_c and L_s see ``P^g = 1 / G`` for
    every type instead of the network's probabilities: every coordinate head learns at the same
    weight and the probability head gets no gradient. ``shares`` holds the last forward's
    mean ``P^g`` over the foreground pixels (the network's own, detached; ``(G,)``), which the
    training log records.
    """

    def __init__(self, model: nn.Module):
        super().__init__()
        self.encoder, self.config = model.encoder, model.config
        self.uniform_types = False
        self.shares: torch.Tensor | None = None

    def forward(self, batch: dict) -> dict[str, torch.Tensor]:
        rgb, mask = batch["rgb"].flatten(0, 1), batch["mask"].flatten(0, 1)
        out = self.encoder(rgb, mask)  # bool or float mask, as UNet2D takes it
        probs = out["probs"]  # (B*K, G, H, W)
        self.shares = foreground_shares(probs, mask)
        if self.uniform_types:
            probs = torch.full_like(probs, 1.0 / probs.shape[1])
        c = self.config
        return _symmetry_terms(c.types, c.n_cont, out["coords"], probs, batch)


def foreground_shares(probs: torch.Tensor, mask: torch.Tensor) -> torch.Tensor:
    """Mean ``P^g`` over the foreground pixels: ``probs (N, G, H, W)``, ``mask (N, 1, H, W)``
    -> ``(G,)``, detached (zeros when no pixel is foreground)."""
    m = mask.to(probs.dtype)  # (N, 1, H, W)
    return ((probs.detach() * m).sum((0, 2, 3)) / m.sum().clamp_min(1.0))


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


class DepthPoseWarmup(nn.Module):
    """The warm-up stage of DnP: its depth and pose networks alone on ``depth`` and ``pose``."""

    def __init__(self, model: nn.Module):
        super().__init__()
        self.depth_net, self.pose_net = model.depth_net, model.pose_net
        self.distance = model.config.distance

    def forward(self, batch: dict) -> dict[str, torch.Tensor]:
        rgb, mask = batch["rgb"].flatten(0, 1), batch["mask"].flatten(0, 1)  # (B*K, ., H, W)
        depth = self.depth_net(rgb, mask)["depth"]  # (B*K, 1, H, W)
        pose = self.pose_net(rgb, mask)  # (B*K, 6)
        return {"depth": depth_loss(depth, batch["depth"].flatten(0, 1), mask),
                "pose": pose_loss(pose, batch["cam2world"].flatten(0, 1), self.distance)}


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
    # the per-pixel networks alone on their own terms (a subset of ``weights``' keys), run
    # before the joint steps; None: the method has no per-pixel supervision (3D-R2N2)
    warmup_class: type | None = None

    def config_fields(self) -> set[str]:
        return {f.name for f in dataclasses.fields(self.config_class)}


_OURS_WEIGHTS = dict(coord=1.0, spurious=1.0, vol=1.0, view=1.0)

METHODS: dict[str, MethodSpec] = {
    "ours": MethodSpec(MultiViewAggregator, ModelConfig, JointLoss, _OURS_WEIGHTS,
                       dict(types=TYPES), "the paper's model, all five symmetry types",
                       warmup_class=CoordWarmup),
    "ours_nosym": MethodSpec(MultiViewAggregator, ModelConfig, JointLoss, _OURS_WEIGHTS,
                             dict(types=("identity",)), "ours, one coordinate per pixel",
                             warmup_class=CoordWarmup),
    "ours_cont": MethodSpec(MultiViewAggregator, ModelConfig, JointLoss, _OURS_WEIGHTS,
                            dict(types=("rot_cont_z",)),
                            "ours with the single type rot_cont_z: every pixel splatted as a "
                            "ring about z (the ablation between ours_nosym and ours)",
                            warmup_class=CoordWarmup),
    "dnp": MethodSpec(DepthPoseModel, DnPConfig, DnPLoss,
                      dict(depth=1.0, pose=1.0, vol=1.0, view=1.0),
                      description="Depth and Pose baseline (supervised depth and camera)",
                      warmup_class=DepthPoseWarmup),
    "r2n2": MethodSpec(R2N2Model, R2N2Config, R2N2Loss, dict(vol=1.0, view=1.0),
                       description="3D-R2N2 baseline (3D conv GRU over the views, in order)"),
}


def method_spec(method: str) -> MethodSpec:
    """The :class:`MethodSpec` of ``method``; ``ValueError`` naming the known ones."""
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; choose one of {sorted(METHODS)}")
    return METHODS[method]


def model_config(method: str, size: str = "default", **overrides) -> object:
    """The config of ``method`` at ``size`` (one of :data:`MODEL_SIZES`:
    ``"default"`` or ``"tiny"``, a preset's ``model``), the method's fixed fields and
    ``overrides`` applied.

    >>> model_config("ours_nosym", "tiny").types
    ('identity',)
    """
    spec = method_spec(method)
    if size not in MODEL_SIZES:
        raise ValueError(f"size must be one of {list(MODEL_SIZES)}, got {size!r}")
    kw = dict(spec.fixed, **overrides)
    if size == "tiny":
        return spec.config_class.tiny(**kw)
    if size == "paper":
        return spec.config_class(**{**PAPER_SCALE, **kw})
    return spec.config_class(**kw)


def resolve_method(method: str, size: str, weights: dict | None = None,
                   detach_coords: bool = True, types: Sequence[str] | None = None,
                   **fields) -> tuple[dict[str, float], object]:
    """A run's ``(loss weights, model config)`` of ``method`` at ``size``: ``weights`` checked
    (None: the method's defaults), the config with ``fields`` (e.g. the data's
    ``image_size`` and ``resolution``) and the options ``detach_coords`` and ``types``.
    ``ValueError`` for an unknown method or an option the method does not have.

    >>> weights, config = resolve_method("ours_nosym", "tiny", resolution=16)
    >>> sorted(weights), config.types, config.resolution
    (['coord', 'spurious', 'view', 'vol'], ('identity',), 16)
    """
    spec = method_spec(method)
    names = spec.config_fields()
    if "detach_coords" in names:
        fields["detach_coords"] = detach_coords
    elif not detach_coords:
        raise ValueError(f"--no-detach has no meaning for {method!r} (it has no coordinates "
                         "to detach)")
    if types is not None:
        if "types" not in names:
            raise ValueError(f"--types has no meaning for {method!r} (it predicts no symmetry "
                             "types)")
        fields["types"] = tuple(types)  # the model config checks them (KNOWN_TYPES)
    return loss_weights(method, weights), model_config(method, size, **fields)


def build_model(method: str, size: str = "default", **overrides) -> nn.Module:
    """A fresh, untrained model of ``method``."""
    return method_spec(method).model_class(model_config(method, size, **overrides))


def training_loss(method: str, model: nn.Module) -> nn.Module:
    """The module whose ``forward(batch)`` gives ``method``'s loss terms for ``model``."""
    return method_spec(method).loss_class(model)


def warmup_loss(method: str, model: nn.Module) -> nn.Module | None:
    """The warm-up module of ``method`` (its per-pixel networks on their own terms), or None."""
    cls = method_spec(method).warmup_class
    return None if cls is None else cls(model)


def loss_weights(method: str, weights: dict | None = None) -> dict[str, float]:
    """``method``'s default loss weights, or ``weights`` checked to name exactly its terms."""
    default = method_spec(method).weights
    if weights is None:
        return dict(default)
    if set(weights) != set(default):
        raise ValueError(f"weights for {method!r} must name exactly its loss terms "
                         f"{sorted(default)}, got {sorted(weights)}")
    return {k: float(weights[k]) for k in default}
