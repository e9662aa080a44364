"""The scatter kernels behind :func:`mva_tutorial.ops.splat.splat_points` and ``lift`` (private).

How the fast splat works
------------------------
A point's 8 cells are its *base* cell ``floor(u)`` (u the continuous cell index) plus the 8
offsets ``(dx, dy, dz) in {0, 1}^3``. Instead of 8 scatters of ``C + 1`` numbers per point, each
point adds one wide row ``w_corner (8) x [w F, w] (C + 1)`` to its base cell in a buffer
``(R+1)^3 x 8 x (C+1)``, and three shifted dense adds (one per axis) then fold the buffer into
the grid. The grid is padded by one cell so that corners outside it land in padding ("trash")
cells that the fold drops: no boolean indexing, no out-of-range index. Points are sorted by
base cell (one 1-D integer sort) so the scatter walks memory in order, and processed in chunks
of a few thousand so the wide rows stay in cache; the loop runs over chunks, never over single
points, pixels or views. The backward pass (a small autograd.Function) mirrors it. Memory: the
wide buffer holds ``8 (C+1) (R+1)^3`` numbers (20 MB at R = 32, C = 16), reused for every grid.

Sparse grids (fewer points than ``(R+1)^3``, e.g. the foreground pixels of one view) skip the
wide buffer: each point's 8 corner rows are added straight into a grid padded by one cell, so
the cost follows the points rather than the grid.
"""

from __future__ import annotations

import functools

import torch

__all__ = ["single_thread", "splat_rows", "uses_wide_buffer"]

_CHUNK = 2048  # points per scatter chunk: 2048 x 8 x 17 floats (1.1 MB) stay in cache
_WIDE_POINTS_PER_CELL = 1.0  # a grid with more points than this x (R+1)^3 uses the wide buffer


def uses_wide_buffer(n_points: int, r: int) -> bool:
    """Wide buffer + folds (fixed cost per grid) or direct corner adds (cost per point)?
    Measured on this CPU: the direct path is 3-4x faster at 7k points into a 32^3 grid and
    1.4x slower at 100k; they cross near (R+1)^3 = 36k points."""
    return n_points > _WIDE_POINTS_PER_CELL * (r + 1) ** 3


def single_thread(fn):
    """Run ``fn`` with one intra-op CPU thread (restored afterwards, also on error).

    The splat is a few hundred small kernels (a few per chunk); with several OpenMP threads each
    of them ends in a barrier, and on a busy CPU a barrier waits for a descheduled thread. On 2
    shared cores one thread costs at most ~20% on an idle machine and is several times faster
    on a loaded one (benchmarks/bench_splat.py).
    """
    @functools.wraps(fn)
    def wrapper(*args, **kwargs):
        n = torch.get_num_threads()
        if n == 1:
            return fn(*args, **kwargs)
        torch.set_num_threads(1)
        try:
            return fn(*args, **kwargs)
        finally:
            torch.set_num_threads(n)
    return wrapper



def _sorted_corners(points: torch.Tensor, r: int, point_w: torch.Tensor,
                    skip: torch.Tensor | None):
    """Sort the points by base cell; compute their weighted corner weights in that order.

    Returns ``base (B*N,)`` int64 index into the padded ``(R+1)^3`` base grid of each sorted
    point, ``pidx (B*N,)`` the sorted order (indices into the flattened points), ``fw (8, B*N)``
    the corner weights of the sorted points times ``point_w`` (differentiable in both; row
    ``d = 4 dx + 2 dy + dz``) and ``counts`` (per batch, the points that contribute: they come
    first in each batch's block of N sorted points, the others are sorted last and skipped).
    """
    nb, n = points.shape[:2]
    p = r + 1
    p3 = p ** 3
    # continuous cell index (centres at integers 0..R-1), rounded exactly as grid_sample does
    uc = ((points.reshape(-1, 3) + 0.5) * r - 0.5).clamp(-1.0, float(r))
    with torch.no_grad():
        i0 = uc.floor().clamp_(-1, r - 1)  # base corner in [-1, R-1], exact integers
        active = ((uc > -1) & (uc < r)).all(-1)  # some corner weight lies inside the grid
        if skip is not None:
            active &= ~skip.reshape(-1)
        exact = i0 if p3 < 2 ** 24 else i0.double()  # integer-valued floats stay exact
        base = torch.mv(exact, exact.new_tensor([p * p, p, 1.0])) + (p * p + p + 1)  # padded
        itype = torch.int32 if nb * (p3 + 1) < 2 ** 31 else torch.int64  # int32 sorts faster
        key = torch.where(active, base, p3).to(itype).view(nb, n)
        key += (p3 + 1) * torch.arange(nb, dtype=itype, device=key.device)[:, None]
        key, pidx = key.view(-1).sort(stable=True)  # 1-D integer sort: fast on CPU
        base = (key % (p3 + 1)).long()
        counts = active.view(nb, n).sum(1).tolist()
    f = (uc - i0).index_select(0, pidx).t()  # (3, B*N) fractional parts in [0, 1]
    w = torch.stack([1.0 - f, f], dim=1)  # (3, 2, B*N): weights of offsets 0 and 1 per axis
    wx = w[0] * point_w.reshape(-1).index_select(0, pidx)
    fw = wx[:, None, None] * w[1][None, :, None] * w[2][None, None, :]  # (2, 2, 2, B*N)
    return base, pidx, fw.view(8, -1), counts


def _fold(buf: torch.Tensor, r: int, out: torch.Tensor, tmp: tuple) -> None:
    """Fold the wide buffer ``((R+1)^3, 8, C1)`` into the grid ``out (C1, R, R, R)``.

    Cell i receives corner d of base ``i + 1 - d`` (padded index); base rows 0 and R hold the
    corners that fall outside the grid, which are dropped here. Folded one axis at a time into
    the scratch tensors ``tmp`` of :func:`_fold_scratch`.
    """
    p, c1 = r + 1, buf.shape[-1]
    b, (z, y) = buf.view(p, p, p, 2, 2, 2, c1), tmp
    torch.add(b[:, :, 1:, :, :, 0], b[:, :, :-1, :, :, 1], out=z)  # (P, P, R, 2, 2, C1)
    torch.add(z[:, 1:, :, :, 0], z[:, :-1, :, :, 1], out=y)  # (P, R, R, 2, C1)
    torch.add(y[1:, :, :, 0], y[:-1, :, :, 1], out=out.permute(1, 2, 3, 0))  # (R, R, R, C1)


def _fold_scratch(r: int, c1: int, like: torch.Tensor) -> tuple:
    p = r + 1
    return like.new_empty(p, p, r, 2, 2, c1), like.new_empty(p, r, r, 2, c1)


def _unfold(grad: torch.Tensor, r: int, out: torch.Tensor, tmp: tuple) -> None:
    """Adjoint of :func:`_fold`: ``grad (C1, R, R, R) -> out ((R+1)^3, 8, C1)``."""
    p, c1 = r + 1, grad.shape[0]
    x, (z, y) = grad.permute(1, 2, 3, 0), tmp  # (R, R, R, C1)
    b = out.view(p, p, p, 2, 2, 2, c1)
    for t, s in ((y, x), (z.transpose(0, 1), y.transpose(0, 1)),
                 (b.transpose(0, 2), z.transpose(0, 2))):  # t[1:, ..., 0] = s = t[:-1, ..., 1]
        t[1:, ..., 0, :], t[:-1, ..., 1, :] = s, s
        t[0, ..., 0, :], t[-1, ..., 1, :] = 0.0, 0.0


def _corner_index(base: torch.Tensor, r: int) -> torch.Tensor:
    """Base rows ``(k,)`` of the padded ``(R+1)^3`` grid -> ``(k, 8)`` flat indices of their
    eight corners in the ``(R+2)^3`` grid padded by one cell on every side (corner order
    ``d = 4 dx + 2 dy + dz``, as the rows of ``fw``)."""
    p, p2 = r + 1, r + 2
    rem = base % (p * p)
    b2 = (base // (p * p)) * p2 * p2 + (rem // p) * p2 + rem % p
    d = torch.arange(8, device=base.device)
    return b2[:, None] + ((d // 4) * p2 * p2 + (d // 2 % 2) * p2 + d % 2)[None, :]


class _WideScatter(torch.autograd.Function):
    """``(fw (8, n), feats (m, C)) -> (B, C+1, R, R, R)``: the chunked scatter, two ways.

    Sorted point s adds the wide row ``fw[:, s] x [feats[ridx[s]], 1]`` to base row ``base[s]``
    of its batch; ``ranges`` lists ``(batch, start, end)`` of the sorted arrays. Channel C is W.
    A batch with many points (more than ``(R+1)^3``) goes through the wide buffer and the
    three folds, whose cost is fixed per grid; a sparse one (a few foreground pixels) adds
    its 8 corner rows straight into a padded ``(R+2)^3`` grid, whose cost is per point.
    """

    @staticmethod
    @single_thread
    def forward(ctx, fw, feats, base, ridx, ranges, r, n_batch):
        c = feats.shape[1]
        out = feats.new_zeros(n_batch, c + 1, r, r, r)
        buf = feats.new_empty((r + 1) ** 3, 8, c + 1)
        grid = feats.new_empty((r + 2) ** 3, c + 1)
        rows_buf = feats.new_empty(_CHUNK, 8, c + 1)
        scratch = _fold_scratch(r, c + 1, feats)
        for b, s0, e0 in ranges:
            wide = uses_wide_buffer(e0 - s0, r)
            (buf if wide else grid).zero_()
            for s in range(s0, e0, _CHUNK):
                e = min(s + _CHUNK, e0)
                rows, f = rows_buf[: e - s], fw[:, s:e].t()  # (k, 8, C+1), (k, 8)
                torch.mul(f[:, :, None], feats.index_select(0, ridx[s:e])[:, None, :],
                          out=rows[:, :, :c])
                rows[:, :, c] = f
                if wide:
                    buf.view(-1, 8 * (c + 1)).index_add_(0, base[s:e], rows.view(e - s, -1))
                else:
                    grid.index_add_(0, _corner_index(base[s:e], r).view(-1), rows.view(-1, c + 1))
            if wide:
                _fold(buf, r, out[b], scratch)
            else:
                out[b] = grid.view(r + 2, r + 2, r + 2, c + 1)[1:-1, 1:-1, 1:-1].permute(3, 0, 1, 2)
        ctx.save_for_backward(fw, feats, base, ridx)
        ctx.ranges, ctx.r = ranges, r
        return out

    @staticmethod
    @single_thread
    def backward(ctx, grad_out):
        fw, feats, base, ridx = ctx.saved_tensors
        need_fw, need_feats = ctx.needs_input_grad[:2]
        c, r = feats.shape[1], ctx.r
        g_fw = torch.zeros_like(fw) if need_fw else None
        g_feats = torch.zeros_like(feats) if need_feats else None
        buf = feats.new_empty((r + 1) ** 3, 8, c + 1)
        grid = feats.new_zeros(r + 2, r + 2, r + 2, c + 1)  # its border stays zero
        scratch = _fold_scratch(r, c + 1, feats)
        for b, s0, e0 in ctx.ranges:
            wide = uses_wide_buffer(e0 - s0, r)
            if wide:
                _unfold(grad_out[b], r, buf, scratch)
            else:
                grid[1:-1, 1:-1, 1:-1] = grad_out[b].permute(1, 2, 3, 0)
            for s in range(s0, e0, _CHUNK):
                e = min(s + _CHUNK, e0)
                if wide:
                    g = buf.index_select(0, base[s:e])  # (k, 8, C+1)
                else:
                    corners = _corner_index(base[s:e], r).view(-1)
                    g = grid.view(-1, c + 1).index_select(0, corners).view(e - s, 8, c + 1)
                if need_fw:
                    v = feats.index_select(0, ridx[s:e])
                    g_fw[:, s:e] = ((g[:, :, :c] * v[:, None, :]).sum(-1) + g[:, :, c]).t()
                if need_feats:
                    f = fw[:, s:e].t()
                    g_feats.index_add_(0, ridx[s:e], (g[:, :, :c] * f[:, :, None]).sum(1))
        return g_fw, g_feats, None, None, None, None, None


def splat_rows(points: torch.Tensor, feats: torch.Tensor, group: int, r: int,
               point_w: torch.Tensor, skip: torch.Tensor | None = None) -> torch.Tensor:
    """Core: points ``(B, N, 3)``, feature rows ``feats (B*N // group, C)`` (point n reads row
    ``n // group``), per-point weights ``point_w (B, N)`` and optional ``skip (B, N)`` (points
    known to contribute nothing, gradients included). Returns ``(B, C+1, R, R, R)``."""
    nb, n = points.shape[:2]
    base, pidx, fw, counts = _sorted_corners(points, r, point_w, skip)
    ridx = pidx if group == 1 else pidx // group
    ranges = [(b, b * n, b * n + c) for b, c in enumerate(counts) if c > 0]
    return _WideScatter.apply(fw, feats, base, ridx, ranges, r, nb)
