"""Trilinear frustum sampling from precomputed corners: the renderer's fast kernel.

The renderer samples the aggregate ``V (B, C, R, R, R)`` at ``B*V*D*Hc*Wc`` frustum points
(655,360 at the default size). The points depend only on the cameras, not on V, so their
trilinear corners and weights can be computed once per batch of cameras
(:func:`frustum_corners`) and the sampling becomes eight row gathers of the volume in
channels-last layout (:func:`gather_frustum`); its backward pass is eight ``index_add_`` of
the gradient rows. Only the points whose trilinear support touches the grid are kept (about
35 % of the frustum at the default cameras, which look at the unit cube from distance 2 and
sample depths 1.25 to 2.75); the others sample exactly zero, as ``grid_sample`` with
``padding_mode="zeros"`` gives them.

The result equals :func:`mva_tutorial.models.renderer.sample_frustum` (``grid_sample``,
``align_corners=False``) up to float rounding (the test compares both, and their gradients,
in float64), and comes out directly in the ``channels_last_3d`` layout the occlusion network
reads, which saves the copy that ``sample_frustum`` needs after ``grid_sample``.

The renderer uses it for cameras it has seen before when its caller passes a
:class:`CornerCache` (the evaluation does); otherwise
:func:`mva_tutorial.models.renderer.sample_frustum` is the path and the reference.
"""

from __future__ import annotations

from dataclasses import dataclass

import torch

__all__ = ["CornerCache", "frustum_corners", "FrustumCorners", "gather_frustum",
           "sample_frustum_fast"]


@dataclass
class FrustumCorners:
    """Trilinear corners of the frustum points that touch the grid.

    Attributes:
        index: ``(8, M)`` int64 rows of the flattened channels-last volume ``(B*R^3, C)``
            (corner ``d = 4 dx + 2 dy + dz``); corners outside the grid point at a valid row
            and have weight 0.
        weight: ``(8, M)`` trilinear weights (the volume's dtype), zero for corners outside.
        rows: ``(M,)`` int64 positions of the M kept points among all ``n_points``, sorted.
        n_points: the number of frustum points, ``B*V*D*Hc*Wc``.
    """

    index: torch.Tensor
    weight: torch.Tensor
    rows: torch.Tensor
    n_points: int


def frustum_corners(points: torch.Tensor, r: int, dtype: torch.dtype | None = None
                    ) -> FrustumCorners:
    """Corners and weights of ``points (B, N, 3)`` (canonical frame, any N-shape flattened)
    in a grid of ``r`` cells per axis over ``[-0.5, 0.5]^3`` (DESIGN.md section 1).

    The continuous cell index is ``u = (x + 0.5) r - 0.5`` per axis (cell centres at integer
    u), exactly ``grid_sample``'s unnormalisation with ``align_corners=False``. No gradient
    flows to the points (the cameras are data).
    """
    with torch.no_grad():
        b = points.shape[0]
        dtype = dtype or points.dtype
        u = (points.reshape(b, -1, 3).to(dtype) + 0.5) * r - 0.5  # (B, N, 3)
        n = u.shape[1]
        keep = ((u > -1) & (u < r)).all(-1).view(-1)  # some corner inside the grid
        rows = keep.nonzero()[:, 0]  # (M,) sorted
        uk = u.view(-1, 3).index_select(0, rows)  # (M, 3)
        i0 = uk.floor()
        f = uk - i0  # (M, 3) in [0, 1)
        i0 = i0.long()
        batch = rows // n  # (M,)
        index, weight = [], []
        for dx in (0, 1):
            for dy in (0, 1):
                for dz in (0, 1):
                    ijk = i0 + i0.new_tensor([dx, dy, dz])
                    ok = ((ijk >= 0) & (ijk < r)).all(-1)
                    ijk = ijk.clamp(0, r - 1)
                    index.append(((batch * r + ijk[:, 0]) * r + ijk[:, 1]) * r + ijk[:, 2])
                    wx = f[:, 0] if dx else 1 - f[:, 0]
                    wy = f[:, 1] if dy else 1 - f[:, 1]
                    wz = f[:, 2] if dz else 1 - f[:, 2]
                    weight.append(wx * wy * wz * ok)
        return FrustumCorners(torch.stack(index), torch.stack(weight), rows, b * n)


class _Gather(torch.autograd.Function):
    """``(vol_rows (B*R^3, C), corners) -> (n_points, C)``: the weighted sum of each kept
    point's 8 corner rows, zero rows for the other points; backward: 8 ``index_add_``."""

    @staticmethod
    def forward(ctx, vol_rows, index, weight, rows, n_points):
        acc = torch.mul(vol_rows.index_select(0, index[0]), weight[0, :, None])  # (M, C)
        for d in range(1, 8):
            acc.addcmul_(vol_rows.index_select(0, index[d]), weight[d, :, None])
        out = vol_rows.new_zeros(n_points, vol_rows.shape[1])
        out.index_copy_(0, rows, acc)
        ctx.save_for_backward(index, weight, rows)
        ctx.n_vol = vol_rows.shape[0]
        return out

    @staticmethod
    def backward(ctx, grad_out):
        index, weight, rows = ctx.saved_tensors
        g = grad_out.index_select(0, rows)  # (M, C)
        grad = g.new_zeros(ctx.n_vol, g.shape[1])
        for d in range(8):
            grad.index_add_(0, index[d], g * weight[d, :, None])
        return grad, None, None, None, None


def gather_frustum(volume: torch.Tensor, corners: FrustumCorners) -> torch.Tensor:
    """Trilinear samples of ``volume (B, C, R, R, R)`` at the points of ``corners`` ->
    ``(n_points, C)`` rows (zero for points outside the grid); differentiable in ``volume``."""
    c = volume.shape[1]
    vol_rows = volume.permute(0, 2, 3, 4, 1).reshape(-1, c)  # a view for channels_last_3d
    return _Gather.apply(vol_rows, corners.index, corners.weight.to(volume.dtype),
                         corners.rows, corners.n_points)


def sample_frustum_fast(volume: torch.Tensor, points: torch.Tensor) -> torch.Tensor:
    """Drop-in for :func:`mva_tutorial.models.renderer.sample_frustum`: ``volume
    (B, C, R, R, R)``, ``points (B, V, D, Hc, Wc, 3)`` -> ``(B*V, C, D, Hc, Wc)`` in
    ``channels_last_3d`` memory format."""
    b, n_views, d, h, w, _ = points.shape
    corners = frustum_corners(points, volume.shape[-1], volume.dtype)
    out = gather_frustum(volume, corners)  # (B*V*D*Hc*Wc, C)
    return out.view(b * n_views, d, h, w, volume.shape[1]).permute(0, 4, 1, 2, 3)


class CornerCache:
    """The corners of the cameras a renderer has seen, for a caller that renders the same
    cameras again: ``renderer(volume, K, cam2world, corner_cache=cache)`` reuses the
    :class:`FrustumCorners` of camera tensors it has seen (the same ``K`` and ``cam2world``
    objects, unchanged) and samples by :func:`gather_frustum` instead of ``grid_sample``. The
    evaluation renders every batch's novel cameras once per method and number of views, so
    one cache for an evaluation computes each batch's corners once. The cache holds the
    camera tensors (so their ids stay theirs); it lives as long as its owner keeps it.

    >>> cache = CornerCache()
    >>> len(cache)
    0
    """

    def __init__(self):
        self._entries: dict = {}  # (id K, id cam2world, versions, R, dtype, geometry) -> hit

    def __len__(self) -> int:
        return len(self._entries)

    def corners(self, K: torch.Tensor, cam2world: torch.Tensor, r: int, dtype: torch.dtype,
                points_fn, geometry: tuple = ()) -> FrustumCorners:
        """The corners of cameras ``K``, ``cam2world`` at grid size ``r`` (computed by
        ``frustum_corners(points_fn(), r, dtype)`` on first use). ``geometry`` names
        everything else the points depend on (the renderer's ray grid, depth samples, near,
        far, image size), so renderers of different geometry never share corners."""
        key = (id(K), id(cam2world), K._version, cam2world._version, r, dtype, *geometry)
        hit = self._entries.get(key)
        if hit is None or hit[0] is not K or hit[1] is not cam2world:
            hit = (K, cam2world, frustum_corners(points_fn(), r, dtype))
            self._entries[key] = hit
        return hit[2]
