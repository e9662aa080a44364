"""Checkers for notebooks 03, 04, 06 and 07: splat weights, view averaging, IoU, compositing."""

from __future__ import annotations

import itertools
from collections.abc import Callable

import numpy as np
import torch

from ...models.renderer import composite
from ...ops.grid import cell_centers_1d
from ...ops.metrics import THRESHOLDS, iou
from ...ops.splat import EPS, aggregate, cell_weights
from .core import CheckFailed, Mistake, compare, describe, hidden_seed, passed, unpack
from .guard import call


def _hats_to_weights(points: torch.Tensor, centres: torch.Tensor, r: float, combine=None):
    """Dense weights from 1D hats with custom centres / scale (to build wrong answers)."""
    hat = (1 - r * (points[..., None] - centres).abs()).clamp_min(0)  # (B, N, 3, R)
    hx, hy, hz = hat[:, :, 0], hat[:, :, 1], hat[:, :, 2]
    if combine == "sum":
        return hx[..., :, None, None] + hy[..., None, :, None] + hz[..., None, None, :]
    return hx[..., :, None, None] * hy[..., None, :, None] * hz[..., None, None, :]


def check_cell_weights(fn: Callable, hidden: bool = False) -> None:
    """Check ``fn(points (B, N, 3), R) -> (B, N, R, R, R)``, the dense trilinear weights
    ``prod_d max(0, 1 - R |x_d - c_d|)``, against :func:`splat.cell_weights`."""
    check = "check_cell_weights"
    g = torch.Generator().manual_seed(4 + hidden_seed(hidden))
    lo, hi = cell_centers_1d(5, torch.float64)[[0, 4]]
    cases = [
        ("a point on a cell centre", cell_centers_1d(4, torch.float64)[[1, 2, 0]].reshape(1, 1, 3),
         4, True),
        ("one point", torch.tensor([[[0.05, -0.2, 0.31]]], dtype=torch.float64), 4, True),
        ("random points inside, (2, 5, 3)",
         torch.rand(2, 5, 3, generator=g, dtype=torch.float64) * (hi - lo) + lo, 5, True),
        ("points partly outside the grid",
         torch.rand(1, 6, 3, generator=g, dtype=torch.float64) * 1.4 - 0.7, 3, False),
        ("float32", torch.rand(1, 4, 3, generator=g) - 0.5, 6, False),
    ]
    names = ("points", "R")
    for case, p, r, inside in cases:
        got = call(check, fn, (p, r), case, names)
        exp = cell_weights(p, r)
        pd = p.double()
        c, centres = torch.arange(r, dtype=torch.float64), cell_centers_1d(r, torch.float64)
        mistakes = [Mistake("wrong axis order: entry [b, n, i, j, k] is the cell i along x, "
                            "j along y, k along z", wrong=exp.permute(0, 1, *perm))
                    for perm in itertools.permutations((2, 3, 4)) if perm != (2, 3, 4)]
        mistakes += [
            Mistake("cell i is centred at -0.5 + (i + 0.5) / R, not at -0.5 + i / R",
                    wrong=_hats_to_weights(pd, -0.5 + c / r, r)),
            Mistake("the hat is max(0, 1 - R |x - c|): multiply the distance by R",
                    wrong=_hats_to_weights(pd, centres, 1.0)),
            Mistake("the 3D weight is the product of the three 1D hats, not their sum",
                    wrong=_hats_to_weights(pd, centres, r, "sum")),
            Mistake("clamp each 1D hat at 0 (max(0, ...)): weights are never negative",
                    test=lambda x: bool(x.min() < -1e-9)),
        ]
        if inside:
            mistakes.append(Mistake("the weights of a point inside the grid must sum to 1 over "
                                    "the cells", test=lambda x: not torch.allclose(
                                        x.sum((2, 3, 4)), torch.ones(x.shape[:2],
                                                                     dtype=x.dtype))))
        compare(check, "weights", got, exp, case, describe((p, r), names), mistakes,
                atol=1e-6)
    passed(check, [c[0] for c in cases])


def _view_grids(g: torch.Generator, b: int, k: int, c: int, r: int, empty: float):
    """Per-view sums ``V_k (B, K, C, R, R, R)``, ``W_k (B, K, 1, R, R, R)`` of random features:
    W in [0.2, 2] or exactly 0 (probability ``empty`` per view and cell), V_k = W_k * f_k."""
    w = 0.2 + 1.8 * torch.rand(b, k, 1, r, r, r, generator=g, dtype=torch.float64)
    w = w * (torch.rand(b, k, 1, r, r, r, generator=g) >= empty)
    f = torch.randn(b, k, c, r, r, r, generator=g, dtype=torch.float64)
    return w * f, w


def _small_weights(g: torch.Generator) -> tuple[torch.Tensor, torch.Tensor]:
    """Two views whose weights are tiny but not 0: only the EPS floor of eq. 5 is exact."""
    v, w = _view_grids(g, 1, 2, 2, 3, 0.0)
    scale = 10 ** (-4 + 2 * torch.rand(1, 2, 1, 3, 3, 3, generator=g, dtype=torch.float64))
    return v / w.clamp_min(EPS) * scale, scale


def check_aggregate(fn: Callable, hidden: bool = False) -> None:
    """Check ``fn(v_k (B, K, C, R, R, R), w_k (B, K, 1, R, R, R)) -> (V_bar (B, C, R, R, R),
    W_bar (B, 1, R, R, R))`` (eq. 5, empty cells exactly 0) against :func:`splat.aggregate`."""
    check = "check_aggregate"
    g = torch.Generator().manual_seed(5 + hidden_seed(hidden))
    v2, w2 = _view_grids(g, 1, 2, 3, 4, 0.5)
    w2[0, :, :, 0] = 0.0  # the slab i = 0 is empty in both views
    v2[0, :, :, 0] = 0.0
    cases = [("two views, some cells empty", v2, w2),
             ("random (2, 3, 2, 5, 5, 5), 30% empty", *_view_grids(g, 2, 3, 2, 5, 0.3)),
             ("one view", *_view_grids(g, 1, 1, 2, 3, 0.3)),
             ("cells with little weight (W_bar from 1e-4 to 1e-2)", *_small_weights(g)),
             ("every cell empty", torch.zeros(1, 2, 2, 3, 3, 3, dtype=torch.float64),
              torch.zeros(1, 2, 1, 3, 3, 3, dtype=torch.float64)),
             ("float32", *(x.float() for x in _view_grids(g, 1, 3, 2, 4, 0.3)))]
    names = ("v_k", "w_k")
    for case, v, w in cases:
        got = call(check, fn, (v, w), case, names)
        v_bar, w_bar = unpack(check, got, 2, "V_bar, W_bar", case)
        exp_v, exp_w = aggregate(v, w)
        vd, wd = v.double(), w.double()
        nan_hint = Mistake("division by zero in empty cells: where no view put any weight, "
                           "sum_k W_k = 0 and 0 / 0 is NaN. Divide by max(W_bar, EPS) "
                           f"(EPS = {EPS:g}, mva_tutorial.ops.splat.EPS) so empty cells are "
                           "exactly 0",
                           test=lambda x: bool(torch.isnan(x).any() | torch.isinf(x).any()))
        v_mistakes = [
            nan_hint,
            Mistake("average the per-view sums, not the per-view averages: V_bar = sum_k V_k / "
                    "sum_k W_k, so a view with more weight in a cell counts more",
                    wrong=(vd / wd.clamp_min(EPS)).mean(1)),
            Mistake("divide the summed features by the summed weights W (eq. 5)",
                    wrong=vd.sum(1)),
            Mistake("divide by the summed weights W, not by the number of views K",
                    wrong=vd.mean(1)),
            Mistake("sum over the view axis K (dim 1) and drop it: V_bar is (B, C, R, R, R)",
                    test=lambda x: x.dim() != 5),
            Mistake("the views are axis 1 (K) of v_k (B, K, C, R, R, R); axis 0 is the object",
                    wrong=vd.sum(0) / wd.sum(0).clamp_min(EPS)),
        ] + [Mistake(f"divide by max(W_bar, EPS) with EPS = {EPS:g} (mva_tutorial.ops.splat.EPS): "
                     f"a floor of {floor:g} changes every cell with less weight than that",
                     wrong=vd.sum(1) / wd.sum(1).clamp_min(floor)) for floor in (0.1, 1e-3)]
        compare(check, "V_bar", v_bar, exp_v, case, describe((v, w), names), v_mistakes)
        w_mistakes = [
            Mistake("W_bar is the sum of the views' weights, not their mean", wrong=wd.mean(1)),
            Mistake("sum over the view axis K (dim 1) and keep the channel axis: W_bar is "
                    "(B, 1, R, R, R)", test=lambda x: x.dim() != 5)]
        compare(check, "W_bar", w_bar, exp_w, case, describe((v, w), names), w_mistakes)
    passed(check, [c[0] for c in cases])


def _weight_mistakes(sd: torch.Tensor) -> list:
    """The mistakes :func:`check_composite` names in the weights, for the scores
    ``sd (B, D, H, W)`` (float64)."""
    return [
        Mistake("exp overflows for large scores (inf / inf = NaN): "
                "subtract each ray's largest score before exp",
                test=lambda x: bool(torch.isnan(x).any())),
        Mistake("unnormalised weights: the weights of a ray must sum to 1 over its D samples "
                "(a softmax over depth, not exp or sigmoid alone)", wrong=sd.exp()),
        Mistake("unnormalised weights: the weights of a ray must sum to 1 over its D samples",
                test=lambda x: x.dim() == 4 and not torch.isnan(x).any() and not any(
                    torch.allclose(x.sum(a), torch.ones_like(x.sum(a)), atol=1e-4)
                    for a in (1, 2, 3))),
        Mistake("a softmax over an axis of size 1 (the channel axis of scores, or H or W "
                "of a one-pixel image) gives 1 everywhere: take it over the depth axis D "
                "(dim 2 of scores)",
                test=lambda x: bool((x == 1).all())),
        Mistake("the weights are (B, D, H, W): drop the channel axis of size 1 of scores",
                test=lambda x: x.dim() == 5),
    ] + [Mistake("softmax over the wrong axis: over the depth samples D (dim 2 of scores, "
                 "dim 1 of weights)", wrong=torch.softmax(sd, dim))
         for dim in (2, 3) if sd.shape[dim] > 1]


def check_composite(fn: Callable, hidden: bool = False) -> None:
    """Check ``fn(features (B, C, D, H, W), scores (B, 1, D, H, W), depths (D,)) ->
    (feature (B, C, H, W), weights (B, D, H, W), expected_depth (B, 1, H, W))``, the renderer's
    softmax-over-depth compositing, against :func:`models.renderer.composite`."""
    check = "check_composite"
    g = torch.Generator().manual_seed(6 + hidden_seed(hidden))
    rnd = lambda *s: torch.randn(*s, generator=g, dtype=torch.float64)  # noqa: E731
    depths4 = torch.linspace(1.25, 2.75, 4, dtype=torch.float64)
    depths5 = torch.linspace(1.25, 2.75, 5, dtype=torch.float64)
    s5 = rnd(2, 1, 5, 3, 2)
    cases = [
        ("one ray, scores 0 1 2 3", rnd(1, 2, 4, 1, 1),
         torch.arange(4.0, dtype=torch.float64).view(1, 1, 4, 1, 1), depths4),
        ("random (2, 3, 5, 3, 2)", rnd(2, 3, 5, 3, 2), s5, depths5),
        ("equal scores", rnd(1, 2, 5, 2, 2), torch.zeros(1, 1, 5, 2, 2, dtype=torch.float64),
         depths5),
        ("large scores (x 1000)", rnd(2, 3, 5, 3, 2), 1000 * s5, depths5),
        ("float32", rnd(1, 2, 5, 2, 3).float(), rnd(1, 1, 5, 2, 3).float(), depths5.float()),
    ]
    names = ("features", "scores", "depths")
    for case, f, s, d in cases:
        args = (f, s, d)
        got = call(check, fn, args, case, names)
        feat, weights, depth = unpack(check, got, 3, "feature, weights, expected_depth", case)
        exp_f, exp_w, exp_d = composite(f, s, d)
        sd = s.double()[:, 0]
        inputs = describe(args, names)
        w_mistakes = _weight_mistakes(s.double()[:, 0])
        compare(check, "weights", weights, exp_w, case, inputs, w_mistakes)
        f_mistakes = [
            Mistake("weight each sample's feature by its weight (not a plain mean over D)",
                    wrong=f.double().mean(2)),
            Mistake("sum over the depth axis D (dim 2 of features): feature is (B, C, H, W)",
                    test=lambda x: x.dim() != 4)]
        compare(check, "feature", feat, exp_f, case, inputs, f_mistakes)
        d_mistakes = [
            Mistake("keep the channel axis: expected_depth is (B, 1, H, W) (sum with keepdim=True)",
                    test=lambda x: x.dim() == 3),
            Mistake("the expected depth weights the depths with the softmax weights, not the "
                    "raw scores", wrong=(sd * d.double()[None, :, None, None]).sum(1, True)),
        ]
        compare(check, "expected_depth", depth, exp_d, case, inputs, d_mistakes)
    passed(check, [c[0] for c in cases])


def _mean_iou(probs, gt, t, strict=False, empty=1.0, pooled=False) -> float:
    """Mean IoU at threshold t; the keyword arguments build the common wrong variants."""
    pred = (probs > t) if strict else (probs >= t)
    if not (strict or pooled) and empty == 1.0:
        return float(iou(pred, gt).mean())  # the package's definition
    p, q = pred.flatten(1), gt.bool().flatten(1)
    inter, union = (p & q).sum(1).double(), (p | q).sum(1).double()
    if pooled:
        return float(inter.sum() / union.sum()) if union.sum() > 0 else 1.0
    per = torch.where(union > 0, inter / union.clamp_min(1), torch.full_like(union, empty))
    return float(per.mean())


def _choose(vp, vg, thresholds, **kw) -> tuple[list[float], float]:
    scores = [_mean_iou(vp, vg, t, **kw) for t in thresholds]
    return scores, float(thresholds[int(np.argmax(scores))])


def _threshold_cases(g: torch.Generator):
    half = torch.zeros(1, 4, 4, 4, dtype=torch.bool)
    half[0, :2] = True  # 32 of 64 cells occupied
    empty = torch.zeros_like(half)
    fill = lambda gt, on, off: torch.where(gt, on, off).float()  # noqa: E731
    t3 = (0.25, 0.5, 0.75)
    disagree = (fill(half, 0.3, 0.1), half, fill(half, 0.8, 0.6), half, t3)
    with_empty = (torch.cat([fill(half, 0.3, 0.1), fill(empty, 0.1, 0.1)]),
                  torch.cat([half, empty]),
                  torch.cat([fill(half, 0.8, 0.6), fill(empty, 0.05, 0.05)]),
                  torch.cat([half, empty]), t3)
    on_threshold = (fill(half, 0.5, 0.25), half, fill(half, 0.5, 0.25), half, t3)

    def random(n, r):
        gt = torch.rand(n, r, r, r, generator=g) < torch.rand(n, 1, 1, 1, generator=g) * 0.6
        logits = 3 * (gt.float() - 0.5) + 1.5 * torch.randn(n, r, r, r, generator=g)
        return torch.sigmoid(logits + 0.8 * torch.randn(n, 1, 1, 1, generator=g)), gt

    vp, vg = random(6, 6)
    tp, tg = random(5, 6)
    tie = (fill(half, 0.3, 0.1), half, fill(half, 0.3, 0.2), half, (0.15, 0.2, 0.25, 0.5))
    return [("validation and test prefer different thresholds", disagree),
            ("thresholds that tie on validation", tie),
            ("with an object whose grids are both empty", with_empty),
            ("probabilities equal to a threshold", on_threshold),
            ("random objects, the package's THRESHOLDS", (vp, vg, tp, tg, THRESHOLDS))]


def _as_float(check: str, x, what: str, case: str) -> float:
    try:
        return float(x)
    except (TypeError, ValueError):
        raise CheckFailed(f"{check}: on case '{case}' the {what} should be a number, got "
                          f"{type(x).__name__}: {str(x)[:200]}") from None


def _wrong_threshold(check: str, case: str, inputs: str, args: tuple, t_got: float,
                     scores: list, best: float) -> None:
    """Raise :class:`CheckFailed` for a threshold that is not ``best``, with the likely
    mistakes that give ``t_got`` on this case."""
    vp, vg, tp, tg, ts = args
    ok = [float(t) for t, s in zip(ts, scores) if s >= max(scores) - 1e-9]
    hints = []
    if any(abs(t_got - t) < 1e-6 for t in ok):
        hints.append(f"thresholds {', '.join(f'{t:g}' for t in ok)} tie on validation: "
                     "take the first of them (np.argmax returns the first maximum)")
    if abs(t_got - _choose(tp, tg, ts)[1]) < 1e-6 and abs(best - _choose(tp, tg, ts)[1]) \
            > 1e-6:
        hints.append("you chose the threshold on the test split; choose it on the "
                     "validation split, then report the test IoU at it")
    if abs(t_got - _choose(vp, vg, ts, strict=True)[1]) < 1e-6:
        hints.append("binarise with probs >= threshold (a probability equal to the "
                     "threshold counts as occupied), not >")
    for kw, hint in ((dict(empty=0.0), "IoU of two empty grids is 0 / 0: count it as 1 "
                      "(a perfect prediction of nothing), as metrics.iou does"),
                     (dict(pooled=True), "compute one IoU per object and average them "
                      "(mean per-object IoU), not one IoU of all cells pooled")):
        if abs(t_got - _choose(vp, vg, ts, **kw)[1]) < 1e-6:
            hints.append(hint)
    at = [s for t, s in zip(ts, scores) if abs(float(t) - t_got) < 1e-6]
    there = f" (validation mean IoU {at[0]:.4g} there)" if at else \
        " (not one of the thresholds given)"
    raise CheckFailed(f"{check}: wrong threshold on case '{case}' ({inputs}).\n  "
                      f"expected {best:g} (best validation mean IoU {max(scores):.4g}), "
                      f"got {t_got:g}{there}"
                      + "".join(f"\n  Likely mistake: {h}" for h in hints))


def check_threshold_iou(fn: Callable, hidden: bool = False) -> None:
    """Check ``fn(val_probs, val_gt, test_probs, test_gt, thresholds) -> (threshold, test mean
    IoU)``: the threshold with the best mean per-object IoU on validation (the first one on a
    tie), and the mean test IoU at it, with :func:`metrics.iou` (IoU 1 for two empty grids).
    Probabilities ``(N, R, R, R)`` float, ground truth ``(N, R, R, R)`` bool."""
    check = "check_threshold_iou"
    g = torch.Generator().manual_seed(7 + hidden_seed(hidden))
    names = ("val_probs", "val_gt", "test_probs", "test_gt", "thresholds")
    cases = _threshold_cases(g)
    for case, args in cases:
        vp, vg, tp, tg, ts = args
        got = call(check, fn, args, case, names)
        t_got, iou_got = unpack(check, got, 2, "threshold, test mean IoU", case)
        t_got = _as_float(check, t_got, "threshold", case)
        iou_got = _as_float(check, iou_got, "test mean IoU", case)
        scores, best = _choose(vp, vg, ts)
        inputs = describe(args, names)
        if abs(t_got - best) >= 1e-6:
            _wrong_threshold(check, case, inputs, args, t_got, scores, best)
        mistakes = [
            Mistake("IoU of two empty grids is 0 / 0: count it as 1 (a perfect prediction of "
                    "nothing), as metrics.iou does, never NaN or 0",
                    test=lambda x: bool(torch.isnan(x))),
            Mistake("IoU of two empty grids is 0 / 0: count it as 1 (a perfect prediction of "
                    "nothing), as metrics.iou does", wrong=_mean_iou(tp, tg, t_got, empty=0.0)),
            Mistake("compute one IoU per object and average them (mean per-object IoU), not one "
                    "IoU of all cells pooled", wrong=_mean_iou(tp, tg, t_got, pooled=True)),
            Mistake("report the test IoU at the validation-chosen threshold, not the best test "
                    "IoU over all thresholds", wrong=max(_mean_iou(tp, tg, t) for t in ts)),
            Mistake("report the IoU on the test split, not on validation",
                    wrong=_mean_iou(vp, vg, t_got)),
            Mistake("binarise with probs >= threshold, not >",
                    wrong=_mean_iou(tp, tg, t_got, strict=True)),
        ]
        compare(check, "test mean IoU", iou_got, torch.tensor(_mean_iou(tp, tg, t_got)),
                case, inputs, mistakes, atol=1e-5)
    passed(check, [c[0] for c in cases])

