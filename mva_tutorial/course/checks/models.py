"""Checkers for the exercises with networks and losses: the lifting of eqs. 3-4 (03), the
occupancy head and L_vol (05) and the joint objective (09)."""

from __future__ import annotations

from collections.abc import Callable

import torch

from ...models.heads import OccupancyHead, occupancy_loss
from ...ops.grid import cell_centers_1d
from ...ops.splat import lift, splat_points
from ...ops.symmetry import TYPES, closure
from ..capstone import JOINT_TERMS, joint_objective
from .core import CheckFailed, Mistake, compare, describe, hidden_seed, passed, unpack
from .guard import call


def _lift_inputs(g: torch.Generator, b: int, k: int, types, c: int, h: int, dtype=torch.float64):
    n = len(types)
    coords = (torch.rand(b, k, n, 3, h, h, generator=g, dtype=dtype) - 0.5) * 0.8
    probs = torch.softmax(2 * torch.randn(b, k, n, h, h, generator=g, dtype=dtype), 2)
    feats = torch.randn(b, k, c, h, h, generator=g, dtype=dtype)
    masks = torch.rand(b, k, 1, h, h, generator=g) < 0.6
    return coords, probs, feats, masks


def _lift_variant(coords, probs, feats, masks, r, n_cont, types, *, closure_of=True,
                  use_probs=True, use_mask=True):
    """The lifting with one ingredient left out (to name the mistake)."""
    b, k, n, _, h, w = coords.shape
    pts, wts = [], []
    m = masks.double().reshape(b * k, h * w)
    for i, t in enumerate(types):
        xyz = coords[:, :, i].double().reshape(b * k, 3, h * w).transpose(1, 2)
        cl = closure(xyz, t, n_cont) if closure_of else xyz[:, :, None]
        p = probs[:, :, i].double().reshape(b * k, h * w) if use_probs else torch.ones_like(m)
        wt = p * (m if use_mask else 1.0)
        pts.append(cl)
        wts.append(wt[:, :, None].expand(-1, -1, cl.shape[2]))
    f = feats.double().reshape(b * k, -1, h * w).transpose(1, 2)
    rows = [f[:, :, None].expand(-1, -1, p.shape[2], -1) for p in pts]
    pts = torch.cat([p.reshape(b * k, -1, 3) for p in pts], 1)
    wts = torch.cat([x.reshape(b * k, -1) for x in wts], 1)
    rows = torch.cat([x.reshape(b * k, -1, f.shape[-1]) for x in rows], 1)
    v, w_ = splat_points(pts, rows, wts, r)
    return v.reshape(b, k, -1, r, r, r), w_.reshape(b, k, 1, r, r, r)


def check_lift(fn: Callable, hidden: bool = False) -> None:
    """Check ``fn(coords (B, K, G, 3, H, W), probs (B, K, G, H, W), feats (B, K, C, H, W),
    masks (B, K, 1, H, W), R, n_cont, types) -> (V_k (B, K, C, R, R, R), W_k (B, K, 1, R, R,
    R))``, eqs. 3-4: every foreground pixel's feature splatted at every point of every type's
    closure with weight ``mask * P^g``, against :func:`splat.lift`."""
    check = "check_lift"
    g = torch.Generator().manual_seed(21 + hidden_seed(hidden))
    cases = [("one view, identity only", *_lift_inputs(g, 1, 1, ("identity",), 2, 4), 4, 16,
              ("identity",)),
             ("two views, reflect_y and rot4_z", *_lift_inputs(g, 1, 2, ("reflect_y", "rot4_z"),
                                                                3, 5), 5, 16,
              ("reflect_y", "rot4_z")),
             ("all five types, n_cont=6", *_lift_inputs(g, 2, 2, TYPES, 2, 4), 4, 6, TYPES),
             ("float32", *(x.float() if x.is_floating_point() else x
                           for x in _lift_inputs(g, 1, 2, TYPES, 2, 4)), 6, 8, TYPES)]
    names = ("coords", "probs", "feats", "masks", "R", "n_cont", "types")
    for case, c, p, f, m, r, n, types in cases:
        args = (c, p, f, m, r, n, types)
        v_k, w_k = unpack(check, call(check, fn, args, case, names), 2, "V_k, W_k", case)
        exp_v, exp_w = lift(c, p, f, m, r, n_cont=n, types=types)
        mistakes = [
            Mistake("splat every point of each type's closure g(C^g), not only C^g itself",
                    wrong=_lift_variant(c, p, f, m, r, n, types, closure_of=False)[1]),
            Mistake("weight each type's points by its probability P^g (eq. 3)",
                    wrong=_lift_variant(c, p, f, m, r, n, types, use_probs=False)[1]),
            Mistake("only foreground pixels are lifted: multiply the weight by the mask",
                    wrong=_lift_variant(c, p, f, m, r, n, types, use_mask=False)[1]),
            Mistake("pass n_cont on to the closure of rot_cont_z",
                    wrong=_lift_variant(c, p, f, m, r, 16, types)[1] if n != 16 and
                    "rot_cont_z" in types else None)]
        inputs = describe(args, names)
        compare(check, "W_k", w_k, exp_w, case, inputs, mistakes, atol=1e-5)
        compare(check, "V_k", v_k, exp_v, case, inputs, [
            Mistake("V_k sums weight * feature (eq. 4); every closure point carries its "
                    "pixel's feature", test=lambda x, e=exp_v: x.shape != e.shape)], atol=1e-5)
    passed(check, [c[0] for c in cases])


def _head(g: torch.Generator, c: int, hidden: int, dtype=torch.float64) -> OccupancyHead:
    head = OccupancyHead(c, hidden).to(dtype)
    with torch.no_grad():
        for prm in head.parameters():
            prm.copy_(0.3 * torch.randn(prm.shape, generator=g, dtype=dtype))
    return head


def check_occupancy_head(fn: Callable, hidden: bool = False) -> None:
    """Check ``fn(volume (B, C, R, R, R), w1 (Hd, C, 3, 3, 3), b1 (Hd,), w2 (1, Hd, 1, 1, 1),
    b2 (1,)) -> logits (B, 1, R, R, R)``: a 3x3x3 convolution (zero padding 1), ReLU, a 1x1x1
    convolution, against :class:`models.heads.OccupancyHead` with those weights."""
    check = "check_occupancy_head"
    g = torch.Generator().manual_seed(22 + hidden_seed(hidden))
    cases = []
    for case, b, c, hd, r, dtype in (("one object, C=2, 4 hidden, R=4", 1, 2, 4, 4, torch.float64),
                                     ("two objects, C=3, 5 hidden, R=5", 2, 3, 5, 5, torch.float64),
                                     ("float32", 1, 4, 3, 6, torch.float32)):
        head = _head(g, c, hd, dtype)
        vol = torch.randn(b, c, r, r, r, generator=g, dtype=torch.float64).to(dtype)
        cases.append((case, head, vol))
    names = ("volume", "w1", "b1", "w2", "b2")
    for case, head, vol in cases:
        conv1, conv2 = head.net[0], head.net[2]
        args = (vol, conv1.weight.detach(), conv1.bias.detach(), conv2.weight.detach(),
                conv2.bias.detach())
        got = call(check, fn, args, case, names)
        with torch.no_grad():
            exp = head(vol)
            pre = conv1(vol)
            no_relu = conv2(pre)
            double_relu = torch.relu(conv2(torch.relu(pre)))
        compare(check, "logits", got, exp, case, describe(args, names), [
            Mistake("the first convolution pads by 1 (padding=1) so the grid keeps its size R",
                    test=lambda x, e=exp: x.dim() == 5 and x.shape[-1] == e.shape[-1] - 2),
            Mistake("apply ReLU between the two convolutions", wrong=no_relu),
            Mistake("the head returns logits: no ReLU (or sigmoid) after the last convolution",
                    wrong=double_relu),
            Mistake("the head returns logits, not probabilities: no sigmoid at the end",
                    wrong=torch.sigmoid(exp))], atol=1e-5)
    passed(check, [c[0] for c in cases])


def check_occupancy_loss(fn: Callable, hidden: bool = False) -> None:
    """Check ``fn(logits (B, 1, R, R, R), target (B, R, R, R) bool) -> scalar``, L_vol, the mean
    binary cross-entropy of the logits, finite for logits of any size, against
    :func:`models.heads.occupancy_loss`."""
    check = "check_occupancy_loss"
    g = torch.Generator().manual_seed(23 + hidden_seed(hidden))
    rnd = lambda *s: torch.randn(*s, generator=g, dtype=torch.float64)  # noqa: E731
    occ = lambda *s: torch.rand(*s, generator=g) < 0.3  # noqa: E731
    cases = [("random (2, 1, 4, 4, 4)", rnd(2, 1, 4, 4, 4), occ(2, 4, 4, 4)),
             ("all empty", rnd(1, 1, 3, 3, 3), torch.zeros(1, 3, 3, 3, dtype=torch.bool)),
             ("large logits (x 100)", 100 * rnd(2, 1, 4, 4, 4), occ(2, 4, 4, 4)),
             ("float32", rnd(1, 1, 5, 5, 5).float(), occ(1, 5, 5, 5))]
    names = ("logits", "target")
    for case, x, t in cases:
        got = call(check, fn, (x, t), case, names)
        exp = occupancy_loss(x, t)
        xd, td = x.double(), t.double()[:, None]
        p = torch.sigmoid(xd)
        compare(check, "L_vol", got, exp, case, describe((x, t), names), [
            Mistake("log(sigmoid(x)) is -inf for large negative logits: use the stable form "
                    "max(x, 0) - x t + log(1 + exp(-|x|))",
                    test=lambda v: not bool(torch.isfinite(v).all())),
            Mistake("the mean over all cells, not the sum", wrong=(torch.clamp_min(xd, 0) - xd * td
                                                                   + torch.log1p(torch.exp(
                                                                       -xd.abs()))).sum()),
            Mistake("binary cross-entropy has two terms: -(t log p + (1 - t) log(1 - p))",
                    wrong=-(td * torch.log(p.clamp_min(1e-300))).mean()),
            Mistake("mind the sign: the cross-entropy is -(t log p + (1 - t) log(1 - p)), "
                    "never negative", test=lambda v: v.dim() == 0 and bool(v < 0)),
            Mistake("one number (a 0-d tensor)", test=lambda v: v.dim() > 0)], atol=1e-6)
    x = cases[0][1].clone().requires_grad_(True)
    out = call(check, fn, (x, cases[0][2]), cases[0][0], names)
    if not isinstance(out, torch.Tensor) or out.grad_fn is None:
        raise CheckFailed(f"{check}: the loss must stay differentiable in the logits")
    passed(check, [c[0] for c in cases], "differentiable")


def _joint_case(g: torch.Generator, b: int, k: int, v: int, h: int, r: int):
    coords = ((torch.rand(b, k, len(TYPES), 3, h, h, generator=g, dtype=torch.float64) - 0.5)
              * 0.9)
    probs = torch.softmax(2 * torch.randn(b, k, len(TYPES), h, h, generator=g,
                                          dtype=torch.float64), 2)
    out = {"coords": coords, "probs": probs,
           "occupancy_logits": torch.randn(b, 1, r, r, r, generator=g, dtype=torch.float64)}
    mask = torch.rand(b, k, 1, h, h, generator=g) < 0.6
    c = cell_centers_1d(r, torch.float64)
    rad = torch.stack(torch.meshgrid(c, c, c, indexing="ij"), -1).norm(dim=-1)
    batch = {"rgb": torch.rand(b, k, 3, h, h, generator=g), "mask": mask,
             "nocs": torch.rand(b, k, 3, h, h, generator=g, dtype=torch.float64),
             "distance_field": (rad - 0.3).abs().expand(b, 1, r, r, r).clone(),
             "occupancy": rad.expand(b, r, r, r) < 0.3,
             "novel_rgb": torch.rand(b, v, 3, h, h, generator=g, dtype=torch.float64)}
    views = torch.rand(b, v, 3, h, h, generator=g, dtype=torch.float64)
    return out, views, batch


def check_joint_loss(fn: Callable, hidden: bool = False) -> None:
    """Check ``fn(out, views, batch, weights) -> dict`` with the terms ``coord`` (L_c with
    every type's coordinate gradient at least 1 / G), ``spurious`` (L_s), ``vol`` (L_vol),
    ``view`` (L_vs, mean L1 of the rendered novel views) and ``total`` (their weighted sum),
    against :class:`methods.JointLoss`'s terms, values and the gradient of ``total``."""
    check = "check_joint_loss"
    g = torch.Generator().manual_seed(24 + hidden_seed(hidden))
    ones = dict.fromkeys(JOINT_TERMS, 1.0)
    cases = [("one object, two views, weights 1", *_joint_case(g, 1, 2, 2, 4, 4), ones),
             ("two objects, other weights", *_joint_case(g, 2, 2, 1, 4, 4),
              dict(coord=2.0, spurious=0.5, vol=1.5, view=0.25))]
    names = ("out", "views", "batch", "weights")
    for case, out, views, batch, weights in cases:
        leaf = out["coords"].clone().requires_grad_(True)
        got = call(check, fn, ({**out, "coords": leaf}, views, batch, weights), case, names)
        if not isinstance(got, dict) or not set(JOINT_TERMS) | {"total"} <= set(got):
            raise CheckFailed(f"{check}: on case '{case}' return a dict with the keys "
                              f"{', '.join(JOINT_TERMS)} and total, got "
                              f"{sorted(got) if isinstance(got, dict) else type(got).__name__}")
        ref_leaf = out["coords"].clone().requires_grad_(True)
        exp = joint_objective({**out, "coords": ref_leaf}, views, batch, weights)
        inputs = describe((out["coords"], views, batch["mask"], weights), names)
        hints = {"view": [Mistake("L_vs is the mean absolute difference (L1), not squared",
                                  wrong=((views - batch["novel_rgb"]) ** 2).mean())],
                 "total": [Mistake("weight each term by weights[term] before summing",
                                   wrong=sum(exp[t] for t in JOINT_TERMS).detach())]}
        for term in (*JOINT_TERMS, "total"):
            compare(check, term, got[term], exp[term].detach(), case, inputs, hints.get(term, ()),
                    atol=1e-6)
        if not isinstance(got["total"], torch.Tensor) or got["total"].grad_fn is None:
            raise CheckFailed(f"{check}: total must stay differentiable (no .item() or numpy)")
        (grad,) = torch.autograd.grad(got["total"], leaf, allow_unused=True)
        (ref,) = torch.autograd.grad(exp["total"], ref_leaf)
        if grad is None:
            raise CheckFailed(f"{check}: total does not depend on out['coords']")
        compare(check, "gradient of total with respect to coords", grad, ref, case, inputs, [
            Mistake("L_c keeps every type's coordinates learning: call coord_loss with "
                    "min_coord_weight = 1 / G (G = 5 types); its value is unchanged, only the "
                    "gradient to the coordinates of unlikely types differs",
                    test=lambda x, e=ref: x.shape == e.shape)], atol=1e-6)
    passed(check, [c[0] for c in cases], "gradient to the coordinates")
