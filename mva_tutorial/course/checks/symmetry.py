"""Checkers for the exercises of notebook 01: closures, the continuous distance, L_c and L_s."""

from __future__ import annotations

import math
from collections.abc import Callable

import torch

from ...ops.grid import cell_centers_torch, sample_distance_field
from ...ops.symmetry import TYPES, closure, coord_loss, min_closure_distance, spurious_loss
from .core import CheckFailed, Mistake, compare, describe, hidden_seed, passed
from .guard import call


def _rotations(points: torch.Tensor, angles) -> torch.Tensor:
    x, y, z = points.unbind(-1)
    imgs = [torch.stack([x * math.cos(a) - y * math.sin(a), x * math.sin(a) + y * math.cos(a),
                         z], -1) for a in angles]
    return torch.stack(imgs, -2)


def _closure_mistakes(p: torch.Tensor, sym: str, n: int, exp: torch.Tensor) -> list[Mistake]:
    m = exp.shape[-2]
    out = [
        Mistake("the closure axis goes second to last: the result is (..., M, 3), e.g. "
                "torch.stack(images, dim=-2)", wrong=exp.movedim(-2, 0) if p.dim() > 1 else None),
        Mistake("index 0 of the closure must be the point itself (the rotation by 0)",
                wrong=exp.roll(-1, dims=-2) if m > 1 else None),
    ]
    if sym == "reflect_y":
        for axis, name in ((0, "x"), (2, "z")):
            flip = torch.ones(3, dtype=p.dtype)
            flip[axis] = -1
            out.append(Mistake(f"reflect_y maps (x, y, z) to (x, -y, z): negate y, not {name}",
                               wrong=torch.stack([p, p * flip], -2)))
    if sym == "rot2_z":
        out.append(Mistake("rot2_z turns about the z axis: (x, y, z) -> (-x, -y, z), z stays",
                           wrong=torch.stack([p, -p], -2)))
    if sym in ("rot2_z", "rot4_z", "rot_cont_z"):
        cw = _rotations(p, [-2 * math.pi * i / m for i in range(m)])
        out.append(Mistake("the right points in the wrong order: point i is the rotation by "
                           "+2 pi i / M (counter-clockwise about z, seen from above)", wrong=cw))
    if sym == "rot_cont_z":
        lin = _rotations(p, torch.linspace(0, 2 * math.pi, n).tolist())
        out.append(Mistake("torch.linspace(0, 2 pi, n) repeats angle 0 at 2 pi: use the angles "
                           "2 pi i / n for i = 0, ..., n - 1", wrong=lin))
        out.append(Mistake(f"use the argument n for rot_cont_z (this case has n={n}); the result "
                           "should have n points", test=lambda g: g.shape[-2] == 16 and n != 16))
    return out


def check_closure(fn: Callable, hidden: bool = False) -> None:
    """Check ``fn(points (..., 3), sym, n=16) -> (..., M, 3)`` against :func:`symmetry.closure`.

    Cases: one point for every type, random batches ``(2, 4, 3)`` in float64, a point on the z
    axis, and ``rot_cont_z`` with ``n = 16`` and ``n = 5``.
    """
    check = "check_closure"
    g = torch.Generator().manual_seed(0 + hidden_seed(hidden))
    p1 = torch.tensor([0.3, 0.1, 0.2])
    cases = [(f"one point, {s}", p1, s, 16) for s in TYPES]
    cases += [(f"random (2, 4, 3) float64, {s}",
               torch.rand(2, 4, 3, generator=g, dtype=torch.float64) - 0.5, s, 16) for s in TYPES]
    cases += [("rot_cont_z with n=5", torch.rand(6, 3, generator=g) - 0.5, "rot_cont_z", 5),
              ("a point on the z axis, rot4_z", torch.tensor([[0.0, 0.0, 0.4]]), "rot4_z", 16)]
    for case, p, sym, n in cases:
        args = (p, sym, n)
        got = call(check, fn, args, case, ("points", "sym", "n"))
        exp = closure(p, sym, n)
        compare(check, "closure", got, exp, case, describe(args, ("points", "sym", "n")),
                _closure_mistakes(p, sym, n, exp), atol=1e-6)
    passed(check, ["one point and a random batch for every type", "rot_cont_z with n=5",
                   "a point on the z axis"], n=len(cases))


def _cont_reference(pred: torch.Tensor, target: torch.Tensor) -> torch.Tensor:
    return min_closure_distance(pred, target, "rot_cont_z")


def _cont_mistakes(p: torch.Tensor, t: torch.Tensor) -> list[Mistake]:
    rp, rt = p[..., :2].norm(dim=-1), t[..., :2].norm(dim=-1)
    dz = p[..., 2] - t[..., 2]
    return [
        Mistake("include the height difference: sqrt((r_pred - r_target)^2 + (z_pred - "
                "z_target)^2)", wrong=(rp - rt).abs()),
        Mistake("return the distance, not its square (take the square root)",
                wrong=(rp - rt) ** 2 + dz ** 2),
        Mistake("this is the plain distance ||pred - target|| (no symmetry); the closure of pred "
                "is a whole circle about z, so compare radii and heights",
                wrong=(p - t).norm(dim=-1)),
        Mistake("compare the radii r = sqrt(x^2 + y^2), not their squares x^2 + y^2",
                wrong=((rp ** 2 - rt ** 2) ** 2 + dz ** 2).sqrt()),
        Mistake("the radius about the z axis uses x and y only, not the full 3D norm",
                wrong=((p.norm(dim=-1) - t.norm(dim=-1)) ** 2 + dz ** 2).sqrt()),
    ]


def check_cont_distance(fn: Callable, hidden: bool = False) -> None:
    """Check ``fn(pred (..., 3), target (..., 3)) -> (...)``, the exact distance from
    ``target`` to the closure of ``pred`` under ``rot_cont_z``, against
    :func:`symmetry.min_closure_distance`, and that its gradient is finite on the z axis."""
    check = "check_cont_distance"
    g = torch.Generator().manual_seed(1 + hidden_seed(hidden))
    rnd = lambda *s: torch.rand(*s, generator=g, dtype=torch.float64) - 0.5  # noqa: E731
    t = rnd(50, 3)
    turned = closure(t, "rot_cont_z", 7)[:, 3]  # t rotated by 3/7 of a turn: distance 0
    axis = rnd(50, 3) * torch.tensor([0.0, 0.0, 1.0], dtype=torch.float64)
    cases = [("random pairs (50, 3)", rnd(50, 3), rnd(50, 3)),
             ("a batch (2, 5, 3) in float32", rnd(2, 5, 3).float(), rnd(2, 5, 3).float()),
             ("pred = target rotated about z", turned, t),
             ("pred on the z axis", axis, t),
             ("both on the z axis", axis, axis.flip(0))]
    names = ("pred", "target")
    for case, p, q in cases:
        got = call(check, fn, (p, q), case, names)
        compare(check, "distance", got, _cont_reference(p, q), case, describe((p, q), names),
                _cont_mistakes(p.double(), q.double()), atol=1e-6)
    # gradients: equal to the package's off the axis, finite on it
    for case, p, q in [("random pairs", cases[0][1], t), ("pred on the z axis", axis, t)]:
        leaf = p.clone().requires_grad_(True)
        out = call(check, fn, (leaf, q), case, names)
        if not isinstance(out, torch.Tensor) or not out.requires_grad:
            raise CheckFailed(f"{check}: on case '{case}' the result has no gradient: compute it "
                              "with torch operations on pred (no numpy, .item() or no_grad)")
        (grad,) = torch.autograd.grad(out.sum(), leaf, allow_unused=True)
        if grad is None or not bool(torch.isfinite(grad).all()):
            raise CheckFailed(
                f"{check}: on case '{case}' the gradient with respect to pred is NaN or inf. "
                "torch.sqrt has an infinite derivative at 0, and on the z axis r = "
                "sqrt(x^2 + y^2) is 0. Use a safe square root, e.g. "
                "torch.where(sq > 0, torch.sqrt(torch.where(sq > 0, sq, 1.0)), 0.0)")
        if case == "random pairs":
            ref_leaf = p.clone().requires_grad_(True)
            (ref,) = torch.autograd.grad(_cont_reference(ref_leaf, q).sum(), ref_leaf)
            compare(check, "gradient with respect to pred", grad, ref, case,
                    describe((p, q), names), atol=1e-6)
    passed(check, [c[0] for c in cases], "gradient finite on the z axis")


def _loss_cases(g: torch.Generator, dtype=torch.float64):
    """Random L_c / L_s inputs: coords (2, 5, 3, 3, 4), probs, target, masks of unequal size."""
    b, n_types, h, w = 2, len(TYPES), 3, 4
    coords = (torch.rand(b, n_types, 3, h, w, generator=g, dtype=dtype) - 0.5) * 0.9
    probs = torch.softmax(3 * torch.randn(b, n_types, h, w, generator=g, dtype=dtype), 1)
    target = (torch.rand(b, 3, h, w, generator=g, dtype=dtype) - 0.5) * 0.9
    mask = torch.zeros(b, 1, h, w, dtype=torch.bool)
    mask[0, 0, 0, :2] = True  # image 0: 2 foreground pixels, image 1: 9
    mask[1, 0] = torch.rand(h, w, generator=g) < 0.75
    mask[1, 0, 0, 0] = True
    return coords, probs, target, mask


def _weighted(dist: torch.Tensor, probs: torch.Tensor, mask: torch.Tensor) -> list[Mistake]:
    """Wrong reductions of a per-type distance ``dist (B, G, H, W)`` (shared by L_c and L_s)."""
    m = mask[:, 0].double()
    pp = (probs * dist).sum(1)
    fg = lambda x: (x * m).sum() / m.sum().clamp_min(1.0)  # noqa: E731
    per_image = ((pp * m).sum((1, 2)) / m.sum((1, 2)).clamp_min(1.0)).mean()
    return [
        Mistake("average over the foreground pixels only (mask true), not over all pixels",
                wrong=pp.mean() if bool(m.sum() < m.numel()) else None),
        Mistake("divide by the number of foreground pixels of the whole batch (one mean over "
                "all of them), not image by image", wrong=per_image),
        Mistake("weight each type's distance by its probability P^g before summing over g",
                wrong=fg(dist.sum(1))),
        Mistake("sum over the types g (weighted by P^g), don't average over them",
                wrong=fg((probs * dist).mean(1))),
        Mistake("the loss is a mean over the foreground pixels: divide the masked sum by their "
                "number (at least 1)", wrong=(pp * m).sum()),
        Mistake("no foreground pixel: the loss must be 0, not NaN (0 / 0); divide by "
                "max(number of foreground pixels, 1)", test=lambda x: bool(torch.isnan(x).any())),
        Mistake("return one number (a 0-d tensor), the mean over all foreground pixels",
                test=lambda x: x.dim() > 0),
    ]


def check_coord_loss(fn: Callable, hidden: bool = False) -> None:
    """Check ``fn(coords (B, G, 3, H, W), probs (B, G, H, W), target (B, 3, H, W),
    mask (B, 1, H, W)) -> scalar`` (L_c over :data:`TYPES`) against :func:`symmetry.coord_loss`.
    """
    check = "check_coord_loss"
    g = torch.Generator().manual_seed(2 + hidden_seed(hidden))
    coords, probs, target, mask = _loss_cases(g)
    onehot = torch.nn.functional.one_hot(torch.arange(12).reshape(1, 3, 4) % 5, 5)
    onehot = onehot.permute(0, 3, 1, 2).double().expand(2, -1, -1, -1)
    cases = [("random, masks of unequal size", coords, probs, target, mask),
             ("the same with a float mask", coords, probs, target, mask.double()),
             ("one-hot probabilities", coords, onehot, target, mask),
             ("float32", coords.float(), probs.float(), target.float(), mask),
             ("no foreground pixel", coords, probs, target, torch.zeros_like(mask))]
    names = ("coords", "probs", "target", "mask")
    for case, c, p, t, m in cases:
        got = call(check, fn, (c, p, t, m), case, names)
        exp = coord_loss(c, p, t, m)
        t_ = t.double().permute(0, 2, 3, 1)
        dist = torch.stack([min_closure_distance(c[:, i].double().permute(0, 2, 3, 1), t_, s)
                            for i, s in enumerate(TYPES)], 1)
        plain = (c.double() - t.double()[:, None]).norm(dim=2)
        m_ = m[:, 0].double()
        fg = lambda x, m_=m_: (x * m_).sum() / m_.sum().clamp_min(1.0)  # noqa: E731
        mistakes = _weighted(dist, p.double(), m) + [
            Mistake("use the distance to the nearest closure point, min_closure_distance(C^g, t, "
                    "type g), not ||C^g - t||", wrong=fg((p.double() * plain).sum(1))),
            Mistake("L_c uses the distance, not its square", wrong=fg((p.double() * dist ** 2)
                                                                      .sum(1)))]
        compare(check, "L_c", got, exp, case, describe((c, p, t, m), names), mistakes)
    leaf = coords.clone().requires_grad_(True)
    out = call(check, fn, (leaf, probs, target, mask), cases[0][0], names)
    if not isinstance(out, torch.Tensor) or out.grad_fn is None:
        raise CheckFailed(f"{check}: the loss must stay differentiable in coords (no .item(), "
                          "numpy or torch.no_grad())")
    passed(check, [c[0] for c in cases], "differentiable")


def _sphere_field(size: int, radii) -> torch.Tensor:
    """Distance fields ``(B, 1, S, S, S)`` of spheres of the given radii (a stand-in shape)."""
    r = cell_centers_torch(size, torch.float64).norm(dim=-1)
    return torch.stack([(r - rad).abs() for rad in radii])[:, None]


def check_spurious_loss(fn: Callable, hidden: bool = False) -> None:
    """Check ``fn(coords (B, G, 3, H, W), probs (B, G, H, W), distance_field (B, 1, S, S, S),
    mask (B, 1, H, W), n=16) -> scalar`` (L_s over :data:`TYPES`) against
    :func:`symmetry.spurious_loss`."""
    check = "check_spurious_loss"
    g = torch.Generator().manual_seed(3 + hidden_seed(hidden))
    coords, probs, _, mask = _loss_cases(g)
    field = _sphere_field(8, (0.3, 0.2))
    cases = [("random, masks of unequal size", coords, probs, field, mask, 16),
             ("n=6 circle samples", coords, probs, field, mask, 6),
             ("float32", coords.float(), probs.float(), field.float(), mask, 16),
             ("no foreground pixel", coords, probs, field, torch.zeros_like(mask), 16)]
    names = ("coords", "probs", "distance_field", "mask", "n")
    for case, c, p, f, m, n in cases:
        args = (c, p, f, m, n)
        got = call(check, fn, args, case, names)
        exp = spurious_loss(c, p, f, m, n=n)
        b, _, _, h, w = c.shape
        red = {}
        for nn in {n, 16}:
            per = []
            for i, s in enumerate(TYPES):
                pts = closure(c[:, i].double().permute(0, 2, 3, 1), s, nn)  # (B, H, W, M, 3)
                per.append(sample_distance_field(f.double(), pts.reshape(b, -1, 3))
                           .reshape(b, h, w, -1))
            red[nn] = per
        per = red[n]
        m_ = m[:, 0].double()
        fg = lambda x, m_=m_: (x * m_).sum() / m_.sum().clamp_min(1.0)  # noqa: E731
        pd = p.double()
        stack = lambda red_fn, per=per: torch.stack([red_fn(d) for d in per], 1)  # noqa: E731
        mistakes = _weighted(stack(lambda d: d.amax(-1)), pd, m) + [
            Mistake("L_s charges the worst closure point: take the max of D over the closure, "
                    "not the mean", wrong=fg((pd * stack(lambda d: d.mean(-1))).sum(1))),
            Mistake("max over the closure, not min (the min is small for any type whose "
                    "closure touches the shape once)", wrong=fg((pd * stack(lambda d: d.amin(-1)))
                                                             .sum(1))),
            Mistake("evaluate D at every point of the closure g(C^g), not only at C^g itself",
                    wrong=fg((pd * stack(lambda d: d[..., 0])).sum(1))),
            Mistake(f"pass n on to the closure (this case has n={n})",
                    wrong=fg((pd * torch.stack([d.amax(-1) for d in red[16]], 1)).sum(1))
                    if n != 16 else None)]
        compare(check, "L_s", got, exp, case, describe(args, names), mistakes)
    passed(check, [c[0] for c in cases])
