"""Trilinear splatting of points into the voxel grid, lifting pixels with closures, view averaging.

The paper's section 3.2 (equations 3 to 5). Every foreground pixel of view k carries a feature
F and, for every symmetry type g, a canonical coordinate C^g with probability P^g. The pixel
places its feature at every point x of the closure g(C^g) with weight P^g, spread over the 8
cells around x by the trilinear weight of the appendix:

    V_k = sum_pixels sum_g sum_{x in g(C^g)} P^g w(x) F,   W_k = same without F   (eqs. 3, 4)
    V_bar = sum_k V_k / sum_k W_k,                          W_bar = sum_k W_k      (eq. 5)

Convention
----------
The voxel grid of :mod:`mva_tutorial.ops.grid`: R cells per axis over ``[-0.5, 0.5]^3``, cell
``(i, j, k)`` centred at ``c = -0.5 + ((i, j, k) + 0.5) / R``, volumes ``(B, C, R, R, R)``
indexed ``[b, c, i, j, k]`` = (x, y, z). A point x gives cell centre c the weight
``prod_d max(0, 1 - R |x_d - c_d|)``; the outside of the grid is zero, exactly like
``grid_sample(..., padding_mode="zeros", align_corners=False)``, of which splatting is the
adjoint (transpose): ``<splat(x, f), V> = <f, sample(V, x)>`` for every volume V.

How the fast splat works
------------------------
See :mod:`mva_tutorial.ops.splat_kernels` (sorted wide rows folded into the grid; a direct path for
sparse grids). The backward pass mirrors it.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch

from .grid import cell_centers_1d, sample_volume
from .input_checks import (
    as_float_mask,
    check_finite,
    check_floating,
    check_mask,
    check_nonempty,
    check_positive_int,
    check_range,
    check_resolution,
    check_shape,
    value_checks_on,
)
from .pixels import foreground_index, gather_pixels
from .splat_kernels import single_thread, splat_rows
from .symmetry import TYPES, check_types, closure, closure_size

__all__ = ["aggregate", "cell_weights", "EPS", "hat_weight", "lift", "splat_points",
           "splat_points_reference"]

EPS = 1e-6
"""Floor of the view-summed weight W in :func:`aggregate` (cells with less read as empty)."""

def splat_dtype(x: torch.Tensor) -> torch.dtype:
    """The dtype the splat runs in for features ``x``: float32 for the half-precision dtypes
    that ``torch.autocast`` gives (the splat's cell indices need float32), else ``x``'s."""
    return torch.float32 if x.dtype in (torch.float16, torch.bfloat16) else x.dtype


def hat_weight(x: torch.Tensor, centers: torch.Tensor, resolution: int) -> torch.Tensor:
    """The 1-D splat weight ``max(0, 1 - R |x - c|)`` of points ``x`` for cell centres ``c``.

    Broadcasts like ``x - centers`` (e.g. ``x (N, 1)`` and ``centers (R,)`` give ``(N, R)``).
    The trilinear weight of a 3-D point is the product of this over x, y and z.

    Convention: centres are ``-0.5 + (i + 0.5) / R`` in centred canonical coordinates; the hat
    is 1 at its own centre and reaches 0 at the neighbouring centres.

    >>> hat_weight(torch.tensor([0.0, 0.125]), torch.tensor(0.125), resolution=4).tolist()
    [0.5, 1.0]
    """
    check_resolution(resolution)
    return (1.0 - resolution * (x - centers).abs()).clamp_min(0.0)


def cell_weights(points: torch.Tensor, resolution: int) -> torch.Tensor:
    """Dense trilinear weight of every point for every cell: ``(B, N, 3) -> (B, N, R, R, R)``.

    A naive teaching/reference version (memory ``N R^3``; use it for a handful of points only).
    Entry ``[b, n, i, j, k]`` is ``prod_d max(0, 1 - R |x_d - c_d|)`` for cell ``(i, j, k)``.

    >>> cell_weights(torch.zeros(1, 1, 3), resolution=2).flatten().tolist()  # the grid's centre
    [0.125, 0.125, 0.125, 0.125, 0.125, 0.125, 0.125, 0.125]
    """
    r = check_resolution(resolution)
    check_shape(points, "points", ("B", "N", 3))
    check_floating(points, "points")
    c = cell_centers_1d(r, points.dtype, points.device)  # (R,)
    wx, wy, wz = (hat_weight(points[..., d, None], c, r) for d in range(3))  # (B, N, R) each
    return wx[..., :, None, None] * wy[..., None, :, None] * wz[..., None, None, :]


def _check_finite_fast(x: torch.Tensor, name: str) -> None:
    """:func:`check_finite` with a one-pass fast path: a finite sum means every entry is finite."""
    if x.numel() and value_checks_on() and not bool(torch.isfinite(x.detach().sum())):
        check_finite(x, name)  # NaN/inf present (or the sum overflowed): the exact check decides


def _check_points(points, feats, weights):
    sizes = check_shape(points, "points", ("B", "N", 3))
    check_shape(feats, "feats", ("B", "N", "C"), sizes)
    check_shape(weights, "weights", ("B", "N"), sizes)
    for x, name in ((points, "points"), (feats, "feats")):
        check_floating(x, name)
        _check_finite_fast(x, name)
    check_range(weights, "weights", 0.0, None, "splat weights; 0 removes a point")
    _check_not_half(feats, "feats")
    if feats.shape[-1] == 0:
        raise ValueError("feats has C = 0 channels; pass at least one feature channel")
    return sizes


def _check_not_half(x: torch.Tensor, name: str) -> None:
    """The splat computes in ``feats.dtype``, and its cell indices are integer-valued floats:
    exact up to 2^24 in float32, but only up to 2048 in float16 and 256 in bfloat16, which would
    put points into wrong cells without any error."""
    if x.dtype in (torch.float16, torch.bfloat16):
        raise TypeError(f"{name} is {x.dtype}; the splat needs float32 or float64 (its cell "
                        f"indices are not exact in half precision): pass {name}.float()")


@single_thread
def splat_points(points: torch.Tensor, feats: torch.Tensor, weights: torch.Tensor,
                 resolution: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Sum-splat weighted point features into the voxel grid (trilinear weights).

    Args:
        points: ``(B, N, 3)`` centred canonical coordinates (x, y, z); finite.
        feats: ``(B, N, C)`` features.
        weights: ``(B, N)`` per-point weights (0 removes a point).
        resolution: R, cells per axis.

    Returns:
        ``V (B, C, R, R, R)`` = sum_n weight_n w(x_n, cell) feats_n and
        ``W (B, 1, R, R, R)`` = sum_n weight_n w(x_n, cell), with ``w`` the trilinear weight.
        Differentiable in points, feats and weights. Computed in ``feats.dtype``.

    Convention: the grid of the module docstring; a point outside the grid keeps only the
    weights of its corners inside (zero padding, as ``grid_sample``'s zeros padding); no wrap
    around. Equals :func:`splat_points_reference` (the adjoint of trilinear sampling).

    A point at the centre of cell (1, 0, 1) of a 2^3 grid gives that cell all of its weight:

    >>> V, W = splat_points(torch.tensor([[[0.25, -0.25, 0.25]]]), torch.ones(1, 1, 1),
    ...                     torch.ones(1, 1), resolution=2)
    >>> W.shape, float(W[0, 0, 1, 0, 1]), float(W.sum())
    (torch.Size([1, 1, 2, 2, 2]), 1.0, 1.0)
    """
    r = check_resolution(resolution)
    c = _check_points(points, feats, weights)["C"]
    dtype = feats.dtype
    w = weights.to(dtype)
    skip = None if w.requires_grad else w == 0
    out = splat_rows(points.to(dtype), feats.reshape(-1, c), 1, r, w, skip)
    return out[:, :c], out[:, c:]


def splat_points_reference(points: torch.Tensor, feats: torch.Tensor, weights: torch.Tensor,
                           resolution: int) -> tuple[torch.Tensor, torch.Tensor]:
    """Naive reference for :func:`splat_points`: the adjoint of trilinear sampling.

    Same arguments, returns and convention as :func:`splat_points`. Computes the gradient, with
    respect to an all-zero volume ``(B, C+1, R, R, R)``, of
    ``sum_n <[w_n f_n, w_n], sample_volume(volume, points)_n>`` (grid_sample with
    ``align_corners=False, padding_mode="zeros"`` through
    :func:`mva_tutorial.ops.grid.sample_volume`). Not differentiable itself (used for tests and the
    benchmark).
    """
    r = check_resolution(resolution)
    c = _check_points(points, feats, weights)["C"]
    b = points.shape[0]
    w = weights.detach().to(feats.dtype)[..., None]
    vals = torch.cat([feats.detach() * w, w], dim=-1)  # (B, N, C+1)
    with torch.enable_grad():
        vol = torch.zeros(b, c + 1, r, r, r, dtype=feats.dtype, device=feats.device,
                          requires_grad=True)
        sampled = sample_volume(vol, points.detach().to(feats.dtype))  # (B, N, C+1)
        (grad,) = torch.autograd.grad(sampled, vol, grad_outputs=vals)
    return grad[:, :c], grad[:, c:]


@single_thread
def _check_lift_inputs(coords: torch.Tensor, probs: torch.Tensor, feats: torch.Tensor,
                       masks: torch.Tensor, n_cont: int,
                       types: Sequence[str]) -> tuple[tuple[str, ...], dict]:
    """The entry checks of :func:`lift`: ``(types, sizes)``, the checked types and the named
    sizes (``B``, ``K``, ``G``, ``C``, ``H``, ``W``); ``ValueError`` saying what is wrong."""
    types = check_types(types)  # a bare string, unknown or repeated types: errors
    for t in types:
        closure_size(t, n_cont)
    sizes = check_shape(coords, "coords", ("B", "K", "G", 3, "H", "W"))
    check_shape(probs, "probs", ("B", "K", "G", "H", "W"), sizes)
    check_shape(feats, "feats", ("B", "K", "C", "H", "W"), sizes)
    check_shape(masks, "masks", ("B", "K", 1, "H", "W"), sizes)
    check_nonempty(sizes, "coords")
    if sizes["G"] != len(types):
        raise ValueError(f"coords has G={sizes['G']} types but types={tuple(types)} has "
                         f"{len(types)}; pass the types the network predicts, in order")
    check_positive_int(n_cont, "n_cont")
    for x, name in ((coords, "coords"), (feats, "feats")):
        check_floating(x, name)
        _check_finite_fast(x, name)
    check_range(probs, "probs", 0.0, 1.0 + 1e-5, "probabilities P^g")
    _check_not_half(feats, "feats")
    check_mask(masks, "masks")
    return tuple(types), sizes


def lift(coords: torch.Tensor, probs: torch.Tensor, feats: torch.Tensor, masks: torch.Tensor,
         resolution: int, n_cont: int = 16,
         types: Sequence[str] = TYPES) -> tuple[torch.Tensor, torch.Tensor]:
    """Lift every view's pixels into the grid with their symmetry closures (eqs. 3 and 4).

    Args:
        coords: ``(B, K, G, 3, H, W)`` predicted centred canonical coordinates, one per type.
        probs: ``(B, K, G, H, W)`` the types' probabilities P^g.
        feats: ``(B, K, C, H, W)`` per-pixel features F.
        masks: ``(B, K, 1, H, W)`` foreground, bool or float (float acts as a soft weight).
        resolution: R, cells per axis.
        n_cont: closure points sampled on the circle of ``rot_cont_z``.
        types: the G symmetry types, in the order of the G axis (any subset of
            :data:`~mva_tutorial.ops.symmetry.TYPES`; ``("identity",)`` is the no-symmetry
            baseline).

    Returns:
        ``V_k (B, K, C, R, R, R)`` = sum over pixels, types g and closure points x of
        ``mask P^g w(x) F``, and ``W_k (B, K, 1, R, R, R)`` the same without F. Every closure
        point carries the full P^g, as in eq. 3.

    Convention: coordinates in the grid convention of the module docstring; views are
    flattened into the batch (one splat over B*K grids); features are shared by a pixel's
    closure points, never copied per point. Detaching coords/probs (the paper's default) is up
    to the caller; the result is differentiable in all four tensors.
    """
    r = check_resolution(resolution)
    types, sizes = _check_lift_inputs(coords, probs, feats, masks, n_cont, types)
    b, k, g, _, h, w = coords.shape
    c, bk, hw = sizes["C"], b * k, h * w
    dtype = feats.dtype
    m = as_float_mask(masks, feats)
    # Only foreground pixels are lifted: ``idx (BK, n)`` keeps them (padded with background
    # pixels of mask 0, which add nothing), so n ~ H*W / 10 pixels per view instead of H*W.
    m = m.reshape(bk, hw)
    idx = foreground_index(m)
    xyz = gather_pixels(coords.to(dtype).reshape(bk, g, 3, hw), idx)  # (BK, G, 3, n)
    pw = gather_pixels(probs.to(dtype).reshape(bk, g, hw), idx)  # (BK, G, n)
    rows = gather_pixels(feats.reshape(bk, c, hw), idx)  # (BK, C, n)
    m = gather_pixels(m, idx)  # (BK, n)
    n = m.shape[1]
    xyz = xyz.permute(0, 3, 1, 2)  # (BK, n, G, 3)
    pts = torch.cat([closure(xyz[:, :, i], t, n_cont) for i, t in enumerate(types)], dim=2)
    m_tot = pts.shape[2]  # total closure points per pixel, sum_g M_g
    sizes_g = torch.tensor([closure_size(t, n_cont) for t in types], device=coords.device)
    pw = pw.transpose(1, 2) * m[..., None]  # (BK, n, G)
    pw = pw.repeat_interleave(sizes_g, dim=2, output_size=m_tot)  # (BK, n, M_tot)
    skip = None if pw.requires_grad else pw == 0
    if skip is None and not m.requires_grad:
        skip = (m[..., None] == 0).expand(bk, n, m_tot)
    rows = rows.transpose(1, 2).reshape(bk * n, c)  # one row per (kept) pixel
    out = splat_rows(pts.reshape(bk, n * m_tot, 3), rows, m_tot, r, pw.reshape(bk, -1),
                 None if skip is None else skip.reshape(bk, -1))
    out = out.view(b, k, c + 1, r, r, r)
    return out[:, :, :c], out[:, :, c:]


def aggregate(v_k: torch.Tensor, w_k: torch.Tensor,
              view_mask: torch.Tensor | None = None) -> tuple[torch.Tensor, torch.Tensor]:
    """Average the views' grids (eq. 5): ``V_bar = sum_k V_k / sum_k W_k``, ``W_bar = sum_k W_k``.

    Args:
        v_k: ``(B, K, C, R, R, R)`` per-view feature sums from :func:`lift`.
        w_k: ``(B, K, 1, R, R, R)`` per-view weight sums.
        view_mask: optional ``(B, K)`` bool/float; view k of object b counts only where it is
            true (float: as a weight), so objects in one batch may have different view counts.

    Returns:
        ``V_bar (B, C, R, R, R)`` and ``W_bar (B, 1, R, R, R)``.

    Convention: the division uses ``W_bar.clamp_min(EPS)`` (:data:`EPS` = 1e-6), so a cell no
    view saw is exactly 0 (never NaN) and cells with ``W_bar >= EPS`` hold the exact average.
    The result does not depend on the order of the views.

    >>> v_k = torch.tensor([2.0, 6.0]).reshape(1, 2, 1, 1, 1, 1)  # two views, one cell
    >>> w_k = torch.tensor([1.0, 3.0]).reshape(1, 2, 1, 1, 1, 1)
    >>> v_bar, w_bar = aggregate(v_k, w_k)
    >>> float(v_bar), float(w_bar)  # (2 + 6) / (1 + 3), 1 + 3
    (2.0, 4.0)
    """
    sizes = check_shape(v_k, "V_k", ("B", "K", "C", "R", "R", "R"))
    check_shape(w_k, "W_k", ("B", "K", 1, "R", "R", "R"), sizes)
    check_floating(v_k, "V_k")
    check_floating(w_k, "W_k")
    _check_finite_fast(v_k, "V_k")
    _check_finite_fast(w_k, "W_k")
    if value_checks_on() and bool((w_k < 0).any()):
        raise ValueError("W_k holds negative weights; splat weights are >= 0 (a probability "
                         "times a mask times a trilinear weight)")
    if view_mask is not None:
        check_shape(view_mask, "view_mask", ("B", "K"), sizes)
        check_mask(view_mask, "view_mask")
        vm = as_float_mask(view_mask, v_k)
        vm = vm[:, :, None, None, None, None]
        v_k, w_k = v_k * vm, w_k * vm.to(w_k.dtype)
    v_sum, w_bar = v_k.sum(1), w_k.sum(1)
    return v_sum / w_bar.clamp_min(EPS).to(v_sum.dtype), w_bar
