"""Symmetry types, closures, the exact symmetry-aware distance, and the losses L_c and L_s.

The paper's section 3.1. A pixel of an image of a symmetric object has no single canonical
coordinate: a leg of a square table could be any of the four legs. The network therefore
predicts, for each symmetry type g, a coordinate C^g and a probability P^g, and is only asked
that *some* element of the closure g(C^g) (the orbit of C^g under the type's transformations)
matches the true coordinate (L_c, equation 1). Because a larger symmetry always makes L_c
easier, a second loss L_s (equation 2) charges a type for every closure point that falls away
from the object's surface.

Convention
----------
Centred canonical coordinates: z up, y left-right, front +x, the object inside
``[-0.5, 0.5]^3``. The types, in this fixed order (:data:`TYPES`):

=============  ========================================  ==========================
type           transformations                           closure size M
=============  ========================================  ==========================
identity       x                                         1
reflect_y      x, (x, -y, z)                             2
rot2_z         rotations by 0, 180 degrees about z        2
rot4_z         rotations by 0, 90, 180, 270 degrees      4
rot_cont_z     rotations by 2 pi i / n, i = 0..n-1       n (exact circle in the loss)
=============  ========================================  ==========================

Index 0 of every closure is the point itself.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import torch

from ._validate import as_float_mask, check_finite, check_floating, check_shape
from .grid import sample_distance_field

TYPES: tuple[str, ...] = ("identity", "reflect_y", "rot2_z", "rot4_z", "rot_cont_z")


def _check_type(sym: str) -> None:
    if sym not in TYPES:
        raise ValueError(f"unknown symmetry type {sym!r}; expected one of {TYPES}")


def closure_size(sym: str, n: int = 16) -> int:
    """Number of points M in the closure of type ``sym`` (``n`` for ``rot_cont_z``)."""
    _check_type(sym)
    return {"identity": 1, "reflect_y": 2, "rot2_z": 2, "rot4_z": 4, "rot_cont_z": n}[sym]


def _rot_z(angles: torch.Tensor) -> torch.Tensor:
    c, s = torch.cos(angles), torch.sin(angles)
    zero, one = torch.zeros_like(c), torch.ones_like(c)
    rows = [torch.stack([c, -s, zero], -1), torch.stack([s, c, zero], -1),
            torch.stack([zero, zero, one], -1)]
    return torch.stack(rows, -2)  # (M, 3, 3)


def symmetry_matrices(sym: str, n: int = 16, dtype=torch.float32, device=None) -> torch.Tensor:
    """The closure's transformations as matrices ``(M, 3, 3)``; index 0 is the identity.

    Every type here is linear (a reflection or rotation through the origin), so the closure of
    a point p is ``{A_m p}``.
    """
    _check_type(sym)
    if sym == "rot_cont_z" and (not isinstance(n, int) or n < 1):
        raise ValueError(f"n (continuous-symmetry samples) must be a positive int, got {n!r}")
    eye = torch.eye(3, dtype=dtype, device=device)
    if sym == "identity":
        return eye[None]
    if sym == "reflect_y":
        return torch.stack([eye, torch.diag(torch.tensor([1.0, -1.0, 1.0], dtype=dtype,
                                                         device=device))])
    m = {"rot2_z": 2, "rot4_z": 4, "rot_cont_z": n}[sym]
    angles = 2 * math.pi * torch.arange(m, dtype=torch.float64) / m
    mats = _rot_z(angles)
    mats = torch.where(mats.abs() < 1e-12, torch.zeros_like(mats), mats)  # exact 0 at 90 deg
    return mats.to(dtype=dtype, device=device)


def closure(points: torch.Tensor, sym: str, n: int = 16) -> torch.Tensor:
    """The closure g(x) of each point: ``(..., 3) -> (..., M, 3)``.

    M = 1, 2, 2, 4, n for the types of :data:`TYPES`; index 0 is the point itself and, for
    ``rot_cont_z``, point i is the rotation by ``2 pi i / n`` about z.
    """
    check_shape(points, "points", ("...", 3))
    check_floating(points, "points")
    mats = symmetry_matrices(sym, n, dtype=points.dtype, device=points.device)
    return torch.einsum("mij,...j->...mi", mats, points)


def _safe_sqrt(sq: torch.Tensor) -> torch.Tensor:
    """sqrt with the exact value at 0 and a finite (zero) gradient there."""
    pos = sq > 0
    return torch.where(pos, torch.sqrt(torch.where(pos, sq, torch.ones_like(sq))),
                       torch.zeros_like(sq))


def _check_pair(pred: torch.Tensor, target: torch.Tensor, sym: str) -> None:
    """A known type, ``pred (..., 3)`` floating and ``target`` of the same shape."""
    _check_type(sym)
    check_shape(pred, "pred", ("...", 3))
    if pred.shape != target.shape:
        raise ValueError(f"pred and target must have the same shape, got {tuple(pred.shape)} "
                         f"and {tuple(target.shape)}")
    check_floating(pred, "pred")


def min_closure_distance(pred: torch.Tensor, target: torch.Tensor, sym: str) -> torch.Tensor:
    """Exact ``min_{x in g(pred)} ||x - target||``: ``(..., 3), (..., 3) -> (...)``.

    For ``rot_cont_z`` the closure of ``pred`` is a whole circle about z, and the distance is
    analytic: in (radius, height) coordinates it is the distance between
    ``(r_pred, z_pred)`` and ``(r_target, z_target)``. Its gradient stays finite on the z axis.
    """
    _check_pair(pred, target, sym)
    check_finite(pred, "pred")
    check_finite(target, "target")
    target = target.to(pred.dtype)
    if sym == "rot_cont_z":
        r_pred = _safe_sqrt(pred[..., 0] ** 2 + pred[..., 1] ** 2)
        r_tgt = _safe_sqrt(target[..., 0] ** 2 + target[..., 1] ** 2)
        return _safe_sqrt((r_pred - r_tgt) ** 2 + (pred[..., 2] - target[..., 2]) ** 2)
    diff = closure(pred, sym) - target[..., None, :]  # (..., M, 3)
    return _safe_sqrt((diff * diff).sum(-1)).amin(-1)


def nearest_in_closure(pred: torch.Tensor, target: torch.Tensor, sym: str) -> torch.Tensor:
    """The point of g(pred) nearest to ``target``: ``(..., 3), (..., 3) -> (..., 3)``.

    Its distance to ``target`` is :func:`min_closure_distance`. For ``rot_cont_z`` it is
    ``pred`` rotated about z to the target's azimuth (``pred`` itself where the target lies on
    the z axis). Not meant for gradients (the choice of the closure point is discrete).
    """
    _check_pair(pred, target, sym)
    target = target.to(pred.dtype)
    if sym == "rot_cont_z":
        r_pred = torch.sqrt(pred[..., 0] ** 2 + pred[..., 1] ** 2)
        r_tgt = torch.sqrt(target[..., 0] ** 2 + target[..., 1] ** 2)
        scale = r_pred / r_tgt.clamp_min(torch.finfo(pred.dtype).tiny)
        xy = torch.where((r_tgt > 0)[..., None], target[..., :2] * scale[..., None],
                         pred[..., :2])
        return torch.cat([xy, pred[..., 2:]], dim=-1)
    points = closure(pred, sym)  # (..., M, 3)
    best = ((points - target[..., None, :]) ** 2).sum(-1).argmin(-1)  # (...)
    return torch.gather(points, -2, best[..., None, None].expand(*best.shape, 1, 3))[..., 0, :]


def _check_loss_inputs(coords, probs, mask, types):
    for t in types:
        _check_type(t)
    sizes = check_shape(coords, "coords", ("B", "G", 3, "H", "W"))
    check_shape(probs, "probs", ("B", "G", "H", "W"), sizes)
    check_shape(mask, "mask", ("B", 1, "H", "W"), sizes)
    if sizes["G"] != len(types):
        raise ValueError(f"coords has G={sizes['G']} types but types={tuple(types)} has "
                         f"{len(types)}; pass the types the network predicts")
    check_floating(coords, "coords")
    check_finite(coords, "coords")
    check_finite(probs, "probs")
    return sizes


def foreground_index(mask: torch.Tensor) -> torch.Tensor | None:
    """Indices ``(N, n)`` of the non-zero entries of ``mask (N, P)``, padded per row.

    Row i lists its foreground positions first (in increasing order), then background ones,
    and every row keeps ``n`` = the largest foreground count, so gathering with it keeps all
    of the foreground and drops most of the background (background pixels outnumber the
    object's ten to one in a typical view). ``None`` when nothing would be dropped or when
    ``mask`` requires grad (its zeros then still carry gradients). Used by the losses and by
    :func:`mva_tutorial.splat.lift`, whose results do not change (padded entries have mask 0).
    """
    if mask.requires_grad:
        return None
    fg = mask != 0
    n = int(fg.sum(1).max()) if fg.numel() else 0
    if n >= mask.shape[1]:
        return None
    return torch.argsort((~fg).to(torch.uint8), dim=1, stable=True)[:, :max(n, 1)]


def gather_pixels(x: torch.Tensor, idx: torch.Tensor | None) -> torch.Tensor:
    """``x (B, ..., H*W)`` -> ``(B, ..., n)`` at ``idx (B, n)`` (``x`` itself when idx is None)."""
    if idx is None:
        return x
    shape = x.shape[:-1]
    flat = x.reshape(shape[0], -1, x.shape[-1])
    out = flat.gather(2, idx[:, None, :].expand(-1, flat.shape[1], -1))
    return out.reshape(*shape, idx.shape[1])


def _foreground_mean(per_pixel: torch.Tensor, m: torch.Tensor) -> torch.Tensor:
    """Mean of ``per_pixel (B, P)`` weighted by the float mask ``m (B, P)``; 0 (finite) when the
    mask is empty."""
    return (per_pixel * m).sum() / m.sum().clamp_min(1.0)


def _pack(coords, probs, mask):
    """Flatten the pixels and keep the foreground ones: ``coords (B, G, 3, n)``,
    ``probs (B, G, n)``, float mask ``(B, n)`` (n <= H*W; padded entries have mask 0)."""
    b, g, _, h, w = coords.shape
    m = as_float_mask(mask[:, 0], coords).reshape(b, h * w)
    idx = foreground_index(m)
    return (gather_pixels(coords.reshape(b, g, 3, h * w), idx),
            gather_pixels(probs.to(coords.dtype).reshape(b, probs.shape[1], h * w), idx),
            gather_pixels(m, idx))


def coord_loss(coords: torch.Tensor, probs: torch.Tensor, target: torch.Tensor,
               mask: torch.Tensor, types: Sequence[str] = TYPES,
               min_coord_weight: float = 0.0) -> torch.Tensor:
    """L_c (equation 1): mean over foreground pixels of ``sum_g P^g min_{x in g(C^g)} ||x - t||``.

    With ``min_coord_weight = w > 0`` the value and the gradient with respect to ``probs`` are
    unchanged, but every type's coordinates are pulled towards the target with at least the
    weight ``w``: the gradient with respect to ``C^g`` is ``max(P^g, w) * d/dC^g (distance)``
    instead of ``P^g * ...``. Equation 1 scales a type's coordinate gradient by its probability,
    so a type that the softmax has given up on early (P^g near 0) stops learning its
    coordinates and cannot win the probability back with better ones. A floor of ``1 / G``
    keeps all G coordinate predictions learning (whether they then win is up to their
    L_c + L_s: README "Results"); with ``G = 1`` (P = 1) it changes nothing.

    Args:
        coords: ``(B, G, 3, H, W)`` predicted centred canonical coordinates per type.
        probs: ``(B, G, H, W)`` per-type probabilities (summing to 1 over G).
        target: ``(B, 3, H, W)`` true centred canonical coordinates (NOCS - 0.5).
        mask: ``(B, 1, H, W)`` foreground, bool or float; background pixels do not count.
        types: the G symmetry types, in the order of the G axis (default :data:`TYPES`).
        min_coord_weight: the floor ``w`` in ``[0, 1]`` on each type's coordinate-gradient
            weight (default 0: equation 1's gradient exactly).

    Returns:
        A scalar tensor; 0 when no pixel is foreground.
    """
    sizes = _check_loss_inputs(coords, probs, mask, types)
    if not 0.0 <= float(min_coord_weight) <= 1.0:
        raise ValueError(f"min_coord_weight must lie in [0, 1], got {min_coord_weight}")
    check_shape(target, "target", ("B", 3, "H", "W"), sizes)
    check_finite(target, "target")
    b, g = coords.shape[:2]
    both = torch.cat([coords, target.to(coords.dtype)[:, None]], dim=1)  # (B, G+1, 3, H, W)
    both, p, m = _pack(both, probs, mask)  # foreground pixels only: (B, G+1, 3, n), ...
    t = both[:, g].transpose(1, 2)  # (B, n, 3)
    per_type = [min_closure_distance(both[:, i].transpose(1, 2), t, sym)
                for i, sym in enumerate(types)]  # G x (B, n)
    dist = torch.stack(per_type, dim=1)  # (B, G, n)
    if min_coord_weight > 0:  # value P * d; gradients d (to P) and max(P, w) * d' (to C)
        fixed = dist.detach()
        w = p.detach().clamp_min(float(min_coord_weight))
        return _foreground_mean((p * fixed + w * (dist - fixed)).sum(1), m)
    return _foreground_mean((p * dist).sum(1), m)


def spurious_loss(coords: torch.Tensor, probs: torch.Tensor, distance_field: torch.Tensor,
                  mask: torch.Tensor, n: int = 16, types: Sequence[str] = TYPES) -> torch.Tensor:
    """L_s (equation 2): mean over foreground of ``sum_g P^g max_{x in g(C^g)} D(S, x)``.

    Args:
        coords: ``(B, G, 3, H, W)`` predicted centred canonical coordinates per type.
        probs: ``(B, G, H, W)`` per-type probabilities.
        distance_field: ``(B, 1, S, S, S)`` unsigned distance to the object's surface, sampled
            at the cell centres of the voxel grid over ``[-0.5, 0.5]^3`` (indexed x, y, z).
        mask: ``(B, 1, H, W)`` foreground, bool or float.
        n: samples of the continuous rotation (the circle is sampled, as in the paper).
        types: the G symmetry types, in the order of the G axis.

    Returns:
        A scalar tensor; 0 when no pixel is foreground.

    Convention: D is read by trilinear interpolation (:func:`mva_tutorial.grid.sample_volume`);
    outside the cube it grows with the distance to the cube.
    """
    sizes = _check_loss_inputs(coords, probs, mask, types)
    check_shape(distance_field, "distance_field", (sizes["B"], 1, "S", "S", "S"))
    check_finite(distance_field, "distance_field")
    b = coords.shape[0]
    field = distance_field.to(coords.dtype)
    xyz, p, m = _pack(coords, probs, mask)  # foreground pixels only: (B, G, 3, n), ...
    per_type = []
    for g, sym in enumerate(types):
        pts = closure(xyz[:, g].transpose(1, 2), sym, n)  # (B, n, M, 3)
        d = sample_distance_field(field, pts.reshape(b, -1, 3)).reshape(pts.shape[:3])
        per_type.append(d.amax(-1))  # (B, n)
    dist = torch.stack(per_type, dim=1)  # (B, G, n)
    return _foreground_mean((p * dist).sum(1), m)


def orbit_representative(points: torch.Tensor, sym: str, n: int = 16) -> torch.Tensor:
    """One fixed element of each point's closure: ``(..., 3) -> (..., 3)``.

    All points of one orbit get the same representative (the closure element with the largest
    ``x + 1e-3 y``), so a function of the representative cannot tell them apart: exactly the
    ambiguity that an image of a symmetric object presents to a network. Used by notebook 01
    to build inputs that "look alike" for symmetric pixels.
    """
    c = closure(points, sym, n)  # (..., M, 3)
    score = c[..., 0] + 1e-3 * c[..., 1]
    idx = score.argmax(-1)[..., None, None].expand(*score.shape[:-1], 1, 3)
    return torch.gather(c, -2, idx)[..., 0, :]
