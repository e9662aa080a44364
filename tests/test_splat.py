"""Tests for mva_tutorial.ops.splat: the splat vs two references, its properties, lift,
aggregate."""

from __future__ import annotations

import itertools

import pytest
import torch

import mva_tutorial.ops.splat as S
import mva_tutorial.ops.splat_kernels as SC
from mva_tutorial.ops.splat import (
    aggregate,
    cell_weights,
    hat_weight,
    lift,
    splat_points,
    splat_points_reference,
)
from mva_tutorial.ops.symmetry import KNOWN_TYPES, TYPES, closure


@pytest.fixture(params=["wide", "direct"])
def scatter_path(request, monkeypatch):
    """Run a test through both scatter paths: the wide buffer + folds, and the direct adds."""
    per_cell = 0.0 if request.param == "wide" else float("inf")
    monkeypatch.setattr(SC, "_WIDE_POINTS_PER_CELL", per_cell)
    return request.param


def _gen(seed: int) -> torch.Generator:
    return torch.Generator().manual_seed(seed)


def _random_points(b, n, c, lo=-0.8, hi=0.8, seed=0, dtype=torch.float32):
    g = _gen(seed)
    pts = (torch.rand(b, n, 3, generator=g, dtype=dtype) * (hi - lo) + lo)
    feats = torch.randn(b, n, c, generator=g, dtype=dtype)
    weights = torch.rand(b, n, generator=g, dtype=dtype)
    return pts, feats, weights


def _loop_reference(points, feats, weights, r):
    """The definition, one point and one cell at a time (tiny inputs only)."""
    b, n, c = feats.shape
    v = torch.zeros(b, c, r, r, r, dtype=torch.float64)
    w = torch.zeros(b, 1, r, r, r, dtype=torch.float64)
    centre = [-0.5 + (i + 0.5) / r for i in range(r)]
    for bi, ni in itertools.product(range(b), range(n)):
        x = points[bi, ni].double().tolist()
        for i, j, k in itertools.product(range(r), repeat=3):
            t = 1.0
            for d, idx in enumerate((i, j, k)):
                t *= max(0.0, 1.0 - r * abs(x[d] - centre[idx]))
            if t:
                wt = float(weights[bi, ni]) * t
                v[bi, :, i, j, k] += wt * feats[bi, ni].double()
                w[bi, 0, i, j, k] += wt
    return v, w


# ----------------------------------------------------------------------------- references


@pytest.mark.parametrize("r", [8, 5])
def test_matches_grid_sample_adjoint_inside_and_outside(r, scatter_path):
    pts, feats, w = _random_points(3, 5000, 6, seed=r)  # > 2 chunks, ~half partly outside
    v, wsum = splat_points(pts, feats, w, r)
    v_ref, w_ref = splat_points_reference(pts, feats, w, r)
    assert v.shape == (3, 6, r, r, r) and wsum.shape == (3, 1, r, r, r)
    torch.testing.assert_close(v, v_ref, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(wsum, w_ref, atol=1e-5, rtol=1e-5)


def test_reference_is_the_adjoint_of_sampling():
    """<splat(x, f), V> == <f, sample(V, x)> for a random volume V (float64)."""
    pts, feats, w = _random_points(2, 300, 4, seed=3, dtype=torch.float64)
    vol = torch.randn(2, 4, 6, 6, 6, generator=_gen(4), dtype=torch.float64)
    v, _ = splat_points(pts, feats, w, 6)
    lhs = (v * vol).sum()
    rhs = (w[..., None] * feats * S.sample_volume(vol, pts)).sum()
    torch.testing.assert_close(lhs, rhs)


def test_matches_naive_loop(scatter_path):
    pts, feats, w = _random_points(2, 6, 3, lo=-0.65, hi=0.65, seed=5, dtype=torch.float64)
    pts[0, 0] = torch.tensor([0.49, -0.51, 0.0], dtype=torch.float64)  # across two faces
    v, wsum = splat_points(pts, feats, w, 3)
    v_ref, w_ref = _loop_reference(pts, feats, w, 3)
    torch.testing.assert_close(v, v_ref)
    torch.testing.assert_close(wsum, w_ref)


def test_cell_weights_dense_reference():
    pts, feats, w = _random_points(1, 9, 2, seed=6, dtype=torch.float64)
    dense = cell_weights(pts, 4)  # (1, 9, 4, 4, 4)
    _, w_ref = _loop_reference(pts, torch.ones_like(feats), torch.ones_like(w), 4)
    torch.testing.assert_close(dense.sum(1, keepdim=True), w_ref)
    v, _ = splat_points(pts, feats, w, 4)
    torch.testing.assert_close(v, torch.einsum("bn,bnc,bnijk->bcijk", w, feats, dense))


# ----------------------------------------------------------------------------- properties


def test_point_on_cell_centre_puts_all_weight_in_that_cell():
    r = 6
    c = lambda i: -0.5 + (i + 0.5) / r
    pts = torch.tensor([[[c(1), c(4), c(0)]]])
    v, w = splat_points(pts, torch.tensor([[[2.0, -3.0]]]), torch.tensor([[0.5]]), r)
    expected = torch.zeros(1, 1, r, r, r)
    expected[0, 0, 1, 4, 0] = 0.5
    torch.testing.assert_close(w, expected)
    torch.testing.assert_close(v[0, :, 1, 4, 0], torch.tensor([1.0, -1.5]))
    assert v.abs().sum() == pytest.approx(2.5)


def test_weights_of_an_inside_point_sum_to_one():
    r = 7
    lo, hi = -0.5 + 0.5 / r, 0.5 - 0.5 / r  # between the outermost cell centres
    pts = torch.rand(50, 1, 3, generator=_gen(7)) * (hi - lo) + lo  # one point per batch
    _, w = splat_points(pts, torch.ones(50, 1, 1), torch.ones(50, 1), r)
    torch.testing.assert_close(w.sum((1, 2, 3, 4)), torch.ones(50))
    assert ((w > 0).sum((1, 2, 3, 4)) <= 8).all()


def test_border_is_zero_padding_never_wraps():
    r = 4
    c = -0.5 + 1.5 / r  # a cell centre in y and z
    pts = torch.tensor([[[-0.5, c, c]], [[0.5 + 0.25 / r, c, c]], [[3.0, -7.0, 1e30]]])
    _, w = splat_points(pts, torch.ones(3, 1, 1), torch.ones(3, 1), r)
    # on the face: half the weight in the border cell, half dropped with the padding
    assert float(w[0].sum()) == pytest.approx(0.5)
    assert float(w[0, 0, 0, 1, 1]) == pytest.approx(0.5)
    assert float(w[0, 0, -1].abs().sum()) == 0.0  # nothing wrapped to the opposite face
    # a quarter cell beyond the +x face: 1/4 of the weight left, in the last cell only
    assert float(w[1].sum()) == pytest.approx(0.25)
    assert float(w[1, 0, -1, 1, 1]) == pytest.approx(0.25)
    assert float(w[2].abs().sum()) == 0.0  # far away (even 1e30): nothing, no index error


def test_zero_weights_and_dtype():
    pts, feats, w = _random_points(2, 100, 3, seed=8, dtype=torch.float64)
    v, wsum = splat_points(pts, feats, torch.zeros_like(w), 5)
    assert v.dtype == torch.float64 and float(v.abs().sum()) == 0 and float(wsum.sum()) == 0


def test_noncontiguous_inputs():
    pts, feats, w = _random_points(2, 700, 4, seed=9)
    f_t = feats.transpose(1, 2).contiguous().transpose(1, 2)  # same values, other strides
    p_t = pts.transpose(0, 1).contiguous().transpose(0, 1)
    a = splat_points(pts, feats, w, 6)
    b = splat_points(p_t, f_t, w.t().contiguous().t(), 6)
    torch.testing.assert_close(a, b)


def test_bad_input_errors():
    pts, feats, w = _random_points(1, 5, 2, seed=10)
    bad = pts.clone()
    bad[0, 2, 1] = float("nan")
    with pytest.raises(ValueError, match="non-finite"):
        splat_points(bad, feats, w, 4)
    bad[0, 2, 1] = float("inf")
    with pytest.raises(ValueError, match="points"):
        splat_points(bad, feats, w, 4)
    with pytest.raises(ValueError, match="feats"):
        splat_points(pts, feats.masked_fill(feats > 0, float("nan")), w, 4)
    for res in (0, -3):
        with pytest.raises(ValueError, match="resolution must be >= 1"):
            splat_points(pts, feats, w, res)
    for res in (2.0, True, "8"):  # not a count: the type is wrong
        with pytest.raises(TypeError, match="resolution must be an int"):
            splat_points(pts, feats, w, res)
    with pytest.raises(ValueError, match="feats"):
        splat_points(pts, feats[:, :4], w, 4)
    with pytest.raises(ValueError, match="points"):
        splat_points(pts[..., :2], feats, w, 4)
    with pytest.raises(TypeError, match="floating"):
        splat_points(pts, feats, (w > 0.5).long(), 4)


def test_thread_count_is_restored():
    pts, feats, w = _random_points(1, 50, 2, seed=11)
    torch.set_num_threads(2)
    splat_points(pts, feats, w, 4)
    assert torch.get_num_threads() == 2
    with pytest.raises(ValueError):
        splat_points(pts, feats, w, 0)
    assert torch.get_num_threads() == 2


def test_hat_weight():
    r = 5
    centres = -0.5 + (torch.arange(r, dtype=torch.float64) + 0.5) / r
    torch.testing.assert_close(hat_weight(centres[:, None], centres, r), torch.eye(r).double())
    x = torch.linspace(float(centres[0]), float(centres[-1]), 101, dtype=torch.float64)
    h = hat_weight(x[:, None], centres, r)  # (101, R)
    torch.testing.assert_close(h.sum(1), torch.ones(101, dtype=torch.float64))  # partition of 1
    assert (h > 0).sum(1).max() <= 2 and h.min() >= 0


# ----------------------------------------------------------------------------- gradients


@pytest.mark.parametrize("chunk", [2048, 5])
def test_gradcheck_points_feats_weights(monkeypatch, chunk, scatter_path):
    monkeypatch.setattr(SC, "_CHUNK", chunk)  # 5: many chunks, also in the backward
    pts, feats, w = _random_points(2, 14, 2, lo=-0.6, hi=0.6, seed=12, dtype=torch.float64)
    args = [t.requires_grad_() for t in (pts, feats, w)]
    assert torch.autograd.gradcheck(lambda p, f, q: splat_points(p, f, q, 3), args)


def test_gradcheck_feats_only_and_weights_only(scatter_path):
    pts, feats, w = _random_points(1, 10, 3, seed=13, dtype=torch.float64)
    f = feats.clone().requires_grad_()
    assert torch.autograd.gradcheck(lambda f: splat_points(pts, f, w, 3), (f,))
    q = w.clone().requires_grad_()
    assert torch.autograd.gradcheck(lambda q: splat_points(pts, feats, q, 3), (q,))


# ----------------------------------------------------------------------------- lift


def _views(b=2, k=3, c=4, h=5, w=6, types=TYPES, seed=14, dtype=torch.float32):
    g = _gen(seed)
    coords = torch.rand(b, k, len(types), 3, h, w, generator=g, dtype=dtype) - 0.5
    probs = torch.softmax(torch.randn(b, k, len(types), h, w, generator=g, dtype=dtype), 2)
    feats = torch.randn(b, k, c, h, w, generator=g, dtype=dtype)
    masks = torch.rand(b, k, 1, h, w, generator=g) > 0.4
    return coords, probs, feats, masks


def _lift_reference(coords, probs, feats, masks, r, n_cont, types):
    """Equations 3-4 spelled out: every closure point of every type is one splatted point."""
    b, k, _, _, h, w = coords.shape
    pts, wts, fts = [], [], []
    m = masks.to(feats.dtype).reshape(b * k, h * w)
    f = feats.reshape(b * k, -1, h * w).transpose(1, 2)  # (BK, HW, C)
    for gi, t in enumerate(types):
        x = closure(coords[:, :, gi].reshape(b * k, 3, h * w).transpose(1, 2), t, n_cont)
        mm = x.shape[2]
        pts.append(x.reshape(b * k, -1, 3))  # (BK, HW*M, 3)
        pw = probs[:, :, gi].reshape(b * k, h * w) * m
        wts.append(pw[:, :, None].expand(-1, -1, mm).reshape(b * k, -1))
        fts.append(f[:, :, None].expand(-1, -1, mm, -1).reshape(b * k, h * w * mm, -1))
    v, wsum = splat_points_reference(torch.cat(pts, 1), torch.cat(fts, 1), torch.cat(wts, 1), r)
    return v.reshape(b, k, *v.shape[1:]), wsum.reshape(b, k, *wsum.shape[1:])


@pytest.mark.parametrize("types", [TYPES, ("identity",), ("rot4_z", "reflect_y"), KNOWN_TYPES])
def test_lift_matches_closure_reference(types, scatter_path):
    coords, probs, feats, masks = _views(types=types)
    v, w = lift(coords, probs, feats, masks, 6, n_cont=5, types=types)
    assert v.shape == (2, 3, 4, 6, 6, 6) and w.shape == (2, 3, 1, 6, 6, 6)
    v_ref, w_ref = _lift_reference(coords, probs, feats, masks, 6, 5, types)
    torch.testing.assert_close(v, v_ref, atol=1e-5, rtol=1e-5)
    torch.testing.assert_close(w, w_ref, atol=1e-5, rtol=1e-5)


def test_lift_masks_bool_float_and_soft():
    coords, probs, feats, masks = _views(seed=15)
    a = lift(coords, probs, feats, masks, 5)
    b = lift(coords, probs, feats, masks.float(), 5)
    torch.testing.assert_close(a, b)
    half = lift(coords, probs, feats, 0.5 * masks.float(), 5)
    torch.testing.assert_close(half[0], 0.5 * a[0])
    torch.testing.assert_close(half[1], 0.5 * a[1])


def test_all_background_view_contributes_nothing():
    coords, probs, feats, masks = _views(k=3, seed=16)
    masks[:, 2] = False
    v, w = lift(coords, probs, feats, masks, 5)
    assert float(v[:, 2].abs().sum()) == 0 and float(w[:, 2].abs().sum()) == 0
    v2, w2 = lift(coords[:, :2], probs[:, :2], feats[:, :2], masks[:, :2], 5)
    for x, y in zip(aggregate(v, w), aggregate(v2, w2)):
        torch.testing.assert_close(x, y)


def test_lift_errors():
    coords, probs, feats, masks = _views()
    with pytest.raises(ValueError, match="types"):
        lift(coords, probs, feats, masks, 5, types=TYPES[:4])
    with pytest.raises(ValueError, match="unknown symmetry"):
        lift(coords, probs, feats, masks, 5, types=TYPES[:4] + ("spin",))
    with pytest.raises(ValueError, match="masks"):
        lift(coords, probs, feats, masks[:, :, :, :3], 5)
    with pytest.raises(ValueError, match="n_cont"):
        lift(coords, probs, feats, masks, 5, n_cont=0)
    with pytest.raises(ValueError, match="resolution"):
        lift(coords, probs, feats, masks, 0)
    bad = coords.clone()
    bad[0, 0, 0, 0, 0, 0] = float("nan")
    with pytest.raises(ValueError, match="coords"):
        lift(bad, probs, feats, masks, 5)


def test_lift_gradcheck(scatter_path):
    types = ("identity", "reflect_y", "rot_cont_z")
    coords, probs, feats, masks = _views(b=1, k=2, c=2, h=2, w=3, types=types, seed=17,
                                         dtype=torch.float64)
    args = [t.clone().requires_grad_() for t in (coords, probs, feats)]
    fn = lambda c, p, f: lift(c, p, f, masks, 3, n_cont=3, types=types)
    assert torch.autograd.gradcheck(fn, args)


def test_lift_gradcheck_through_a_soft_mask(scatter_path):
    """A float mask that requires grad takes the ungathered path (no foreground index): its
    gradient, and those of the other inputs through it, are checked too."""
    types = ("identity", "reflect_y", "rot_cont_z")
    coords, probs, feats, _ = _views(b=1, k=2, c=2, h=2, w=3, types=types, seed=19,
                                     dtype=torch.float64)
    soft = torch.rand(1, 2, 1, 2, 3, dtype=torch.float64,
                      generator=torch.Generator().manual_seed(3)) * 0.8 + 0.1
    args = [t.clone().requires_grad_() for t in (coords, probs, feats, soft)]
    fn = lambda c, p, f, m: lift(c, p, f, m, 3, n_cont=3, types=types)
    assert torch.autograd.gradcheck(fn, args)


# ----------------------------------------------------------------------------- aggregate


def _per_view(b=2, k=5, c=3, r=4, seed=18, dtype=torch.float32):
    coords, probs, feats, masks = _views(b=b, k=k, c=c, seed=seed, dtype=dtype)
    return lift(coords, probs, feats, masks, r)


def test_aggregate_is_the_weighted_mean_and_order_free():
    v, w = _per_view()
    v_bar, w_bar = aggregate(v, w)
    assert v_bar.shape == (2, 3, 4, 4, 4) and w_bar.shape == (2, 1, 4, 4, 4)
    torch.testing.assert_close(w_bar, w.sum(1))
    seen = w_bar[:, 0] > S.EPS
    for b in range(2):  # V_bar * W_bar = sum_k V_k wherever any view has weight
        torch.testing.assert_close((v_bar * w_bar)[b][:, seen[b]], v.sum(1)[b][:, seen[b]])
    perm = torch.tensor([3, 0, 4, 2, 1])
    v_p, w_p = aggregate(v[:, perm], w[:, perm])
    torch.testing.assert_close(v_p, v_bar, atol=1e-6, rtol=0)
    torch.testing.assert_close(w_p, w_bar, atol=1e-6, rtol=0)


def test_lift_and_aggregate_do_not_depend_on_view_order():
    coords, probs, feats, masks = _views(k=4, seed=19)
    perm = torch.tensor([2, 0, 3, 1])
    a = aggregate(*lift(coords, probs, feats, masks, 5))
    b = aggregate(*lift(coords[:, perm], probs[:, perm], feats[:, perm], masks[:, perm], 5))
    for x, y in zip(a, b):
        torch.testing.assert_close(x, y, atol=1e-6, rtol=0)


def test_aggregate_one_and_five_views():
    v, w = _per_view(k=5)
    one_v, one_w = aggregate(v[:, :1], w[:, :1])
    seen = one_w > S.EPS
    torch.testing.assert_close(one_v * seen, (v[:, 0] / w[:, 0].clamp_min(S.EPS)) * seen)
    five_v, _ = aggregate(v, w)
    assert torch.isfinite(five_v).all() and not torch.equal(five_v, one_v)


def test_aggregate_constant_features_and_empty_cells():
    coords, probs, feats, masks = _views(k=3, types=("identity",), seed=20)
    feats = torch.full_like(feats, 2.5)
    v_bar, w_bar = aggregate(*lift(0.5 * coords, probs, feats, masks, 9, types=("identity",)))
    seen = w_bar > S.EPS
    assert (~seen).any() and seen.any()
    torch.testing.assert_close(v_bar[seen.expand_as(v_bar)],
                               torch.full_like(v_bar[seen.expand_as(v_bar)], 2.5))
    empty = w_bar == 0
    assert (v_bar[empty.expand_as(v_bar)] == 0).all() and torch.isfinite(v_bar).all()


def test_aggregate_view_mask():
    v, w = _per_view(b=2, k=4)
    vm = torch.tensor([[True, True, False, False], [True, True, True, True]])
    v_bar, w_bar = aggregate(v, w, view_mask=vm)
    ref0 = aggregate(v[:1, :2], w[:1, :2])
    ref1 = aggregate(v[1:], w[1:])
    torch.testing.assert_close(v_bar[:1], ref0[0])
    torch.testing.assert_close(w_bar[:1], ref0[1])
    torch.testing.assert_close(v_bar[1:], ref1[0])
    torch.testing.assert_close(aggregate(v, w, vm.float()), (v_bar, w_bar))
    with pytest.raises(ValueError, match="view_mask"):
        aggregate(v, w, view_mask=vm[:, :3])
    with pytest.raises(ValueError, match="W_k"):
        aggregate(v, w[:, :3])


def test_aggregate_gradcheck():
    v, w = _per_view(b=1, k=2, c=2, r=3, dtype=torch.float64)
    v = v.detach().requires_grad_()
    w = (w.detach() + 0.1).requires_grad_()  # away from the eps clamp
    assert torch.autograd.gradcheck(aggregate, (v, w))
    view_mask = torch.tensor([[0.3, 0.9]], dtype=torch.float64, requires_grad=True)
    assert torch.autograd.gradcheck(aggregate, (v, w, view_mask))


@pytest.mark.parametrize("dtype", [torch.float16, torch.bfloat16])
def test_half_precision_is_refused_not_misplaced(dtype):
    """In half precision the integer-valued float cell indices are not exact (2048 in float16,
    256 in bfloat16), so points would land in wrong cells: a clear TypeError instead."""
    g = torch.Generator().manual_seed(0)
    pts = torch.rand(1, 50, 3, generator=g) - 0.5
    with pytest.raises(TypeError, match="float32 or float64"):
        splat_points(pts, torch.rand(1, 50, 4, generator=g).to(dtype), torch.ones(1, 50), 32)
    coords, probs, feats, masks = _views()
    with pytest.raises(TypeError, match="float32 or float64"):
        lift(coords, probs, feats.to(dtype), masks, 5)


def test_masks_weights_and_aggregate_inputs_are_checked():
    coords, probs, feats, masks = _views()
    with pytest.raises(ValueError, match=r"masks values must lie in \[0, 1\]"):
        lift(coords, probs, feats, masks.to(torch.uint8) * 255, 5)
    v_k, w_k = lift(coords, probs, feats, masks, 5)
    with pytest.raises(ValueError, match="V_k contains"):
        aggregate(v_k * float("nan"), w_k)
    with pytest.raises(ValueError, match="negative weights"):
        aggregate(v_k, -w_k)
    with pytest.raises(ValueError, match="C = 0"):
        splat_points(torch.zeros(1, 3, 3), torch.zeros(1, 3, 0), torch.ones(1, 3), 4)
