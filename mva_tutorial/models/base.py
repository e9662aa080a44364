"""What every method's model shares: :class:`VolumeModel`, the base of
:class:`~mva_tutorial.models.MultiViewAggregator` and of the two baselines.

The paper's section 4 compares the aggregator with two baselines (DESIGN.md section 2), both
trained with the same renderer, occupancy loss and schedule:

- :class:`~mva_tutorial.models.dnp.DepthPoseModel` (``--method dnp``): per-pixel depth and a
  per-view camera, both supervised; one canonical point per foreground pixel, then the rest of
  our pipeline (splat, view averaging, h_psi, occupancy head, renderer).
- :class:`~mva_tutorial.models.r2n2.R2N2Model` (``--method r2n2``): a 3D convolutional GRU over
  the views in order on a coarse 4^3 grid, deconvolved to occupancy and to a feature grid.

This module holds the common part, so that ``evaluate``, ``train`` and the notebooks treat every
method alike: :class:`VolumeModel` (threshold buffer, :meth:`~VolumeModel.render`,
:meth:`~VolumeModel.predict_occupancy`, :meth:`~VolumeModel.predict_voxels`,
:meth:`~VolumeModel.synthesize`, the input checks) and :class:`ConfigIO` (``to_dict`` /
``from_dict`` and the one field validator, :meth:`ConfigIO.check_fields`, of every config).
"""

from __future__ import annotations

from dataclasses import asdict, fields, replace

import torch
from torch import nn

from ..ops.input_checks import (
    check_finite,
    check_floating,
    check_mask,
    check_positive_int,
    check_shape,
    value_checks_on,
)
from .renderer import VolumeRenderer
from .unet2d import check_widths

__all__ = ["check_image_size", "check_some_foreground", "check_view_intrinsics", "check_views",
           "ConfigIO", "RENDER_FIELDS", "VolumeModel"]

RENDER_FIELDS = ("volume_channels", "image_size", "ray_grid", "depth_samples", "near", "far",
                 "score_width", "decoder_width", "occlusion")
"""Config fields of the shared :class:`VolumeRenderer` (same names in every method's config)."""


class ConfigIO:
    """Mixin for config dataclasses: JSON-friendly ``to_dict``, a strict ``from_dict`` and the
    one field validator of every model config (:meth:`check_fields`).

    Subclasses are dataclasses that list their width tuples in ``tuple_fields`` and their
    positive-int fields in ``int_fields`` (class attributes, not dataclass fields), and call
    :meth:`check_fields` in ``__post_init__``.
    """

    tuple_fields: tuple[str, ...] = ()
    int_fields: tuple[str, ...] = ()

    def check_fields(self) -> None:
        """Check the fields shared by every model config, in place: each ``tuple_fields`` entry
        becomes a non-empty tuple of positive ints (:func:`~.unet2d.check_widths`), each
        ``int_fields`` entry a positive int
        (:func:`~mva_tutorial.ops.input_checks.check_positive_int`: ``TypeError`` for a ``bool`` or
        a non-integer, ``ValueError`` for 0), and ``0 < near < far`` and ``threshold`` in ``[0, 1]``
        hold (``ValueError``). Messages name the field."""
        for name in self.tuple_fields:
            setattr(self, name, check_widths(getattr(self, name), name))
        for name in self.int_fields:
            setattr(self, name, check_positive_int(getattr(self, name), name))
        if not 0 < self.near < self.far:
            raise ValueError(f"need 0 < near < far, got near={self.near}, far={self.far}")
        if not 0.0 <= self.threshold <= 1.0:
            raise ValueError(f"threshold must lie in [0, 1], got {self.threshold}")

    def to_dict(self) -> dict:
        """A JSON-serialisable dict (tuples as lists); :meth:`from_dict` inverts it."""
        return {k: list(v) if isinstance(v, tuple) else v for k, v in asdict(self).items()}

    @classmethod
    def from_dict(cls, d: dict):
        """Rebuild a config from :meth:`to_dict`'s output; unknown keys are an error."""
        known = {f.name for f in fields(cls)}
        unknown = set(d) - known
        if unknown:
            raise ValueError(f"unknown {cls.__name__} keys {sorted(unknown)}; known: "
                             f"{sorted(known)}")
        return cls(**d)


def _sync_threshold(module: VolumeModel, incompatible_keys) -> None:
    """After ``load_state_dict``: the config's threshold follows the loaded buffer."""
    module.config.threshold = float(module.threshold)


def check_image_size(sizes: dict, image_size: int) -> None:
    """``ValueError`` unless the named sizes ``H`` and ``W`` equal the model's ``image_size``:
    a model trained on 64 x 64 views gives a far worse answer on other sizes, not an error."""
    h, w = sizes["H"], sizes["W"]
    if (h, w) != (image_size, image_size):
        raise ValueError(
            f"the views are {h} x {w} but this model takes {image_size} x {image_size} "
            f"images; resize them first, e.g. rgb = F.interpolate(rgb.flatten(0, 1), "
            f"size=({image_size}, {image_size}), mode='bilinear', antialias=True).unflatten(0, "
            f"rgb.shape[:2]) and the masks likewise with mode='nearest'")


def check_view_intrinsics(K: torch.Tensor, image_size: int) -> None:
    """``ValueError`` unless every ``K (..., 3, 3)`` has its principal point at the centre of the
    model's ``image_size`` x ``image_size`` image (within a pixel), as every camera of this
    package has (:func:`mva_tutorial.ops.camera.intrinsics`): intrinsics given at another image
    size would render a shifted, rescaled view without a word.

    Convention: pixel centres at integer + 0.5, so the centre of an S-pixel image is S / 2.
    """
    centre = K.detach()[..., :2, 2].to(torch.float64).cpu()  # one transfer, inference only
    off = (centre - image_size / 2).abs().max()
    if not bool(torch.isfinite(centre).all()) or float(off) > 1.0:
        size = 2 * float(centre.flatten()[0])
        raise ValueError(
            f"K's principal point {tuple(round(float(c), 2) for c in centre.reshape(-1, 2)[0])} "
            f"is not the centre ({image_size / 2:g}, {image_size / 2:g}) of this model's "
            f"{image_size} x {image_size} images: intrinsics of a {size:.0f}-pixel image? Scale "
            f"them with mva_tutorial.ops.camera.scale_intrinsics(K, {image_size} / {size:.0f}) "
            f"or use camera.intrinsics({image_size})")


def check_views(rgb: torch.Tensor, mask: torch.Tensor,
                view_mask: torch.Tensor | None, like: torch.Tensor | None = None,
                image_size: int | None = None) -> dict:
    """Check ``rgb (B, K, 3, H, W)``, ``mask (B, K, 1, H, W)`` and ``view_mask (B, K)``
    (optional); returns the named sizes. K = 0 or B = 0 is a ``ValueError``; ``rgb`` must lie
    in ``[0, 1]`` (DESIGN.md section 2: 8-bit images divided by 255) and masks must be bool or
    in ``[0, 1]``. ``like`` (a parameter of the model): ``rgb`` must have its dtype and
    device, so that a mismatch is named here rather than deep inside a convolution.
    ``image_size``: H and W must equal it (:func:`check_image_size`)."""
    if isinstance(rgb, torch.Tensor) and rgb.dim() == 5 and rgb.shape[1] == 0:
        raise ValueError("rgb has zero views (K = 0); the model needs at least one view")
    if isinstance(rgb, torch.Tensor) and rgb.dim() == 5 and rgb.shape[0] == 0:
        raise ValueError("rgb has zero objects (B = 0); pass at least one object")
    sizes = check_shape(rgb, "rgb", ("B", "K", 3, "H", "W"))
    check_shape(mask, "mask", ("B", "K", 1, "H", "W"), sizes)
    if image_size is not None:
        check_image_size(sizes, image_size)
    if rgb.dtype == torch.uint8:
        raise TypeError("rgb is uint8 (an 8-bit image); the model takes float images in [0, 1]: "
                        "pass rgb.float() / 255")
    check_floating(rgb, "rgb")
    check_finite(rgb, "rgb")
    if value_checks_on():  # skipped in trusted_inputs() (a host-device sync)
        lo, hi = torch.stack([rgb.detach().min(), rgb.detach().max()]).tolist()
        if lo < -1e-3 or hi > 1 + 1e-3:
            hint = ("; 8-bit images must be divided by 255" if hi > 2 else
                    "; undo any mean/std normalisation" if lo < 0 else "")
            raise ValueError(f"rgb must lie in [0, 1], got values in [{lo:.3g}, {hi:.3g}]{hint}")
    check_mask(mask, "mask")
    if view_mask is not None:
        check_shape(view_mask, "view_mask", ("B", "K"), sizes)
        check_mask(view_mask, "view_mask")
    if value_checks_on():
        check_some_foreground(mask, view_mask)
    if like is not None:
        if rgb.device != like.device:
            raise ValueError(f"rgb is on {rgb.device} but the model is on {like.device}; move "
                             f"the inputs with .to({str(like.device)!r})")
        if rgb.dtype != like.dtype:
            raise TypeError(f"rgb is {rgb.dtype} but the model's weights are {like.dtype}; pass "
                            f"rgb.to({like.dtype}) (or convert the model)")
    return sizes


def check_some_foreground(mask: torch.Tensor, view_mask: torch.Tensor | None) -> None:
    """``ValueError`` naming the object (its index in the batch) and its views when an object
    has no real view (``view_mask (B, K)`` all zero) or no foreground pixel in its real views
    (``mask (B, K, 1, H, W)``): the model would return an empty volume, not an answer."""
    real = torch.ones(mask.shape[:2], dtype=torch.bool, device=mask.device) if view_mask is None \
        else view_mask.detach() > 0  # (B, K)
    per_view = (mask.detach().flatten(2) > 0).any(-1)  # (B, K): a foreground pixel in the view
    for b in torch.nonzero(~(per_view & real).any(1)).flatten().tolist():
        if not bool(real[b].any()):
            raise ValueError(f"object {b} of the batch has no real view: its view_mask row is "
                             "all zero; give each object at least one view")
        views = torch.nonzero(real[b]).flatten().tolist()
        raise ValueError(f"object {b} of the batch has no foreground pixel in its views {views}: "
                         "its masks are all zero (a wrong mask file, or a threshold that "
                         "rejects every pixel?); the model needs the object's silhouette")


class VolumeModel(nn.Module):
    """Base of every method's model (ours and the baselines): the common interface around a
    ``forward(rgb, mask, view_mask=None)`` that returns at least ``volume (B, Cv, R, R, R)`` and
    ``occupancy_logits (B, 1, R, R, R)``.

    Attributes:
        config: a copy of the config dataclass (``to_dict`` / ``from_dict`` / ``tiny``).
        renderer: the shared :class:`VolumeRenderer` on ``volume``.
        threshold: a 0-d buffer (saved in the state dict), set with :meth:`set_threshold`.
    """

    config_class: type = ConfigIO

    def __init__(self, config):
        super().__init__()
        c = self.config_class() if config is None else config
        if not isinstance(c, self.config_class):
            raise TypeError(f"config must be a {self.config_class.__name__}, got "
                            f"{type(c).__name__}")
        self.config = replace(c)  # a copy: set_threshold must not edit the caller's config
        self.renderer = VolumeRenderer(c.volume_channels, c.image_size, c.ray_grid,
                                       c.depth_samples, c.near, c.far, c.score_width,
                                       c.decoder_width, c.occlusion)
        self.register_buffer("threshold", torch.tensor(float(c.threshold)))
        self.register_load_state_dict_post_hook(_sync_threshold)

    def set_threshold(self, value: float) -> None:
        """Set the binarisation threshold (buffer and config) used by :meth:`predict_voxels`."""
        if not 0.0 <= float(value) <= 1.0:
            raise ValueError(f"threshold must lie in [0, 1], got {value}")
        self.threshold.fill_(float(value))
        self.config.threshold = float(value)

    def render(self, volume: torch.Tensor, K: torch.Tensor, cam2world: torch.Tensor,
               details: bool = False,
               corner_cache=None) -> torch.Tensor | dict[str, torch.Tensor]:
        """Render ``volume (B, Cv, R, R, R)`` from query cameras ``K (B, V, 3, 3)`` or
        ``(B, 3, 3)`` and ``cam2world (B, V, 4, 4)``: ``rgb (B, V, 3, H, W)``, or the
        renderer's dict with ``details=True``. ``corner_cache``: a
        :class:`~mva_tutorial.ops.frustum.CornerCache` for cameras rendered again
        (:meth:`mva_tutorial.models.renderer.VolumeRenderer.forward`)."""
        out = self.renderer(volume, K, cam2world, corner_cache=corner_cache)
        return out if details else out["rgb"]

    @torch.no_grad()
    def predict_occupancy(self, rgb: torch.Tensor, mask: torch.Tensor,
                          view_mask: torch.Tensor | None = None) -> torch.Tensor:
        """Occupancy probabilities of each object, from a few of its views with no poses.

        Args:
            rgb: ``(B, K, 3, H, W)`` float (the model's dtype and device) in ``[0, 1]``: 8-bit
                images divided by 255, no mean/std normalisation; H = W = the model's
                ``config.image_size`` (64 for the shipped checkpoints). The background may
                hold anything (the renders' is white): the mask removes it.
            mask: ``(B, K, 1, H, W)`` bool, or float in ``[0, 1]``; 1 (True) on the object.
                Each object needs a foreground pixel in at least one real view.
            view_mask: ``(B, K)`` bool or float, 1 for a real view, 0 for padding (objects
                with fewer views in one batch); None: every view is real.

        Returns:
            ``(B, R, R, R)`` float in ``[0, 1]`` (R = ``config.resolution``, 32 shipped),
            indexed ``[b, i, j, k]`` = (x, y, z) of the canonical frame, inside the cube
            ``[-0.5, 0.5]^3``; :meth:`predict_voxels` binarises it at the threshold chosen on
            the validation split.

        Convention:
            Cell ``(i, j, k)`` has its centre at ``-0.5 + (i + 0.5) / R`` (the same for y and
            z; :mod:`mva_tutorial.ops.grid`). The canonical frame is the object's own (z up, the
            one the renders' NOCS use), so no camera pose is needed or returned.

        Wrong shapes, an 8-bit ``rgb``, values outside ``[0, 1]``, a mask with no object or
        another image size raise an error that says what to pass
        (:func:`mva_tutorial.data.render.as_model_views` turns renders into these tensors).
        """
        return torch.sigmoid(self(rgb, mask, view_mask)["occupancy_logits"][:, 0])

    @torch.no_grad()
    def predict_voxels(self, rgb: torch.Tensor, mask: torch.Tensor,
                       view_mask: torch.Tensor | None = None) -> torch.Tensor:
        """Binary occupancy ``(B, R, R, R)`` bool: probability >= :attr:`threshold`."""
        return self.predict_occupancy(rgb, mask, view_mask) >= self.threshold

    @torch.no_grad()
    def synthesize(self, rgb: torch.Tensor, mask: torch.Tensor, K: torch.Tensor,
                   cam2world: torch.Tensor, view_mask: torch.Tensor | None = None) -> torch.Tensor:
        """Novel views of the objects seen in ``rgb``, from query cameras.

        Args:
            rgb, mask, view_mask: the input views, as :meth:`predict_occupancy` takes them.
            K: the query cameras' intrinsics, ``(B, V, 3, 3)`` or ``(B, 3, 3)`` (one for all
                V views), in pixels of an ``image_size`` x ``image_size`` image
                (:func:`check_view_intrinsics`; :func:`mva_tutorial.ops.camera.intrinsics`).
            cam2world: ``(B, V, 4, 4)`` camera-to-world matrices in the canonical frame
                (OpenGL: the camera looks down its -z, y up), or ``(B, 4, 4)`` for one view
                per object.

        Returns:
            ``(B, V, 3, H, W)`` float RGB in ``[0, 1]`` with H = W = ``image_size``; with a
            ``(B, 4, 4)`` ``cam2world`` there is no V axis: ``(B, 3, H, W)``. The background
            the renderer learned is the renders' white.
        """
        if isinstance(K, torch.Tensor) and K.dim() >= 2 and K.shape[-2:] == (3, 3):
            check_view_intrinsics(K, self.config.image_size)
        if not isinstance(cam2world, torch.Tensor) or cam2world.dim() not in (3, 4) or \
                tuple(cam2world.shape[-2:]) != (4, 4):
            shape = tuple(cam2world.shape) if isinstance(cam2world, torch.Tensor) else \
                type(cam2world).__name__
            raise ValueError(f"cam2world must be (B, V, 4, 4) or (B, 4, 4), got {shape}")
        return self.render(self(rgb, mask, view_mask)["volume"], K, cam2world)
