"""Checkers for the camera exercises: projection and NOCS from depth (02), ray sampling in the
frustum (07) and DnP's camera-centric lifting from depth and pose (08)."""

from __future__ import annotations

from collections.abc import Callable

import torch

from ...models.renderer import ray_depths, ray_points
from ...ops import camera
from ...ops.splat import aggregate, lift
from .core import CheckFailed, Mistake, compare, describe, hidden_seed, passed, unpack
from .guard import call


def _cameras(g: torch.Generator, n: int, image_size: int, dtype=torch.float64):
    """``K (n, 3, 3)`` for ``image_size`` pixels and ``cam2world (n, 4, 4)`` of random cameras;
    past the first, each camera's focal length and principal point differ (so a function that
    uses the first object's K for every object fails)."""
    seed = int(torch.randint(0, 10_000, (1,), generator=g))
    c2w = torch.as_tensor(camera.sample_cameras(n, seed), dtype=dtype)
    K = torch.as_tensor(camera.intrinsics(image_size), dtype=dtype).expand(n, 3, 3).clone()
    if n > 1:
        scale = 0.8 + 0.45 * torch.rand(n, generator=g, dtype=dtype)
        scale[0] = 1.0
        K[:, 0, 0] *= scale
        K[:, 1, 1] *= scale
        K[1:, :2, 2] += 0.5
    return K, c2w


def _points_near_origin(g: torch.Generator, *shape, dtype=torch.float64) -> torch.Tensor:
    return (torch.rand(*shape, 3, generator=g, dtype=dtype) - 0.5) * 0.8


def check_project_points(fn: Callable, hidden: bool = False) -> None:
    """Check ``fn(points (B, N, 3), K (B, 3, 3), cam2world (B, 4, 4)) -> (uv (B, N, 2),
    depth (B, N))``, the pinhole projection of world points, against :func:`camera.project`."""
    check = "check_project_points"
    g = torch.Generator().manual_seed(11 + hidden_seed(hidden))
    K1, T1 = _cameras(g, 1, 64)
    K3, T3 = _cameras(g, 3, 32)
    cases = [("the origin", torch.zeros(1, 1, 3, dtype=torch.float64), K1, T1),
             ("random points, one camera", _points_near_origin(g, 1, 20), K1, T1),
             ("three cameras, 32-pixel images", _points_near_origin(g, 3, 7), K3, T3),
             ("float32", _points_near_origin(g, 3, 5).float(), K3.float(), T3.float())]
    names = ("points", "K", "cam2world")
    for case, p, K, T in cases:
        args = (p, K, T)
        got = unpack(check, call(check, fn, args, case, names), 2, "uv, depth", case)
        uv, d = camera.project(p.double(), K.double()[:, None], T.double()[:, None])
        cam = (torch.linalg.inv(T.double())[:, None] @ torch.cat(
            [p.double(), torch.ones_like(p[..., :1]).double()], -1)[..., None])[..., :3, 0]
        flipped = torch.stack([uv[..., 0], K.double()[:, None, 1, 2] * 2 - uv[..., 1]], -1)
        inputs = describe(args, names)
        compare(check, "depth", got[1], d, case, inputs, [
            Mistake("the camera looks along its -z axis: depth is -z in camera coordinates",
                    wrong=cam[..., 2]),
            Mistake("transform the points into the camera with the inverse of cam2world "
                    "(world -> camera), not cam2world itself",
                    wrong=-(T.double()[:, None] @ torch.cat(
                        [p.double(), torch.ones_like(p[..., :1]).double()], -1)[..., None])[
                        ..., 2, 0])])
        compare(check, "uv", got[0], uv, case, inputs, [
            Mistake("row 0 is the top of the image: v = fy * (-y_cam) / depth + cy, so the "
                    "camera's +y goes up the image", wrong=flipped),
            Mistake("uv is (u, v) = (column, row): u from x, v from y", wrong=uv.flip(-1)),
            Mistake("use each object's own intrinsics K[b], not the first object's for all",
                    wrong=camera.project(p.double(), K.double()[:1, None].expand_as(
                        K.double()[:, None]), T.double()[:, None])[0])],
            atol=1e-4)
    passed(check, [c[0] for c in cases])


def _nocs_reference(depth, K, c2w, mask):
    pts = camera.unproject_depth(depth.double(), K.double(), c2w.double()) + 0.5
    return pts * mask.double()[..., None]


def check_nocs_from_depth(fn: Callable, hidden: bool = False) -> None:
    """Check ``fn(depth (B, H, W), K (B, 3, 3), cam2world (B, 4, 4), mask (B, H, W)) ->
    nocs (B, H, W, 3)``: each foreground pixel centre unprojected to the world (canonical)
    point it sees, plus 0.5 (NOCS in [0, 1]^3), and 0 on the background."""
    check = "check_nocs_from_depth"
    g = torch.Generator().manual_seed(12 + hidden_seed(hidden))
    cases = []
    for case, b, h in (("one 8 x 8 view", 1, 8), ("two 6 x 6 views", 2, 6),
                       ("float32, three 4 x 4 views", 3, 4)):
        K, T = _cameras(g, b, h)
        depth = 2.0 + 0.6 * (torch.rand(b, h, h, generator=g, dtype=torch.float64) - 0.5)
        mask = torch.rand(b, h, h, generator=g) < 0.7
        if case.startswith("float32"):
            K, T, depth = K.float(), T.float(), depth.float()
        cases.append((case, depth * mask, K, T, mask))
    names = ("depth", "K", "cam2world", "mask")
    for case, d, K, T, m in cases:
        args = (d, K, T, m)
        got = call(check, fn, args, case, names)
        exp = _nocs_reference(d, K, T, m)
        h, w = d.shape[-2:]
        corner = camera.unproject(camera.pixel_grid(h, w, like=d.double()) - 0.5,
                                  d.double(), K.double()[:, None, None], T.double()[:, None, None])
        compare(check, "nocs", got, exp, case, describe(args, names), [
            Mistake("NOCS is the centred canonical point plus 0.5 (in [0, 1]^3)", wrong=exp - 0.5
                    * m.double()[..., None]),
            Mistake("set the background pixels (mask false) to 0", wrong=exp + (~m).double()[
                ..., None] * (_nocs_reference(d, K, T, torch.ones_like(m)) - exp)),
            Mistake("unproject the pixel centres (u, v) = (j + 0.5, i + 0.5), not the corners",
                    wrong=(corner + 0.5) * m.double()[..., None]),
            Mistake("the pixel grid is (u, v) = (column, row): u runs along the width",
                    wrong=exp.transpose(1, 2))], atol=1e-5)
    passed(check, [c[0] for c in cases])


def check_ray_points(fn: Callable, hidden: bool = False) -> None:
    """Check ``fn(K (B, 3, 3), cam2world (B, 4, 4), grid, depths (D,), image_size) ->
    (B, D, grid, grid, 3)``: the renderer's sample points in the camera frustum, with K given
    for ``image_size`` pixels and rays through the centres of a ``grid x grid`` image,
    against :func:`models.renderer.ray_points`."""
    check = "check_ray_points"
    g = torch.Generator().manual_seed(13 + hidden_seed(hidden))
    K1, T1 = _cameras(g, 1, 64)
    K2, T2 = _cameras(g, 2, 32)
    cases = [("one camera, 4 x 4 rays of a 64-pixel image, 3 depths", K1, T1, 4,
              ray_depths(1.25, 2.75, 3, torch.float64), 64),
             ("two cameras, 8 x 8 rays of a 32-pixel image", K2, T2, 8,
              ray_depths(1.0, 3.0, 5, torch.float64), 32),
             ("as many rays as pixels", K2, T2, 32, ray_depths(1.5, 2.5, 2, torch.float64), 32),
             ("float32", K2.float(), T2.float(), 4, ray_depths(1.25, 2.75, 4), 32)]
    names = ("K", "cam2world", "grid", "depths", "image_size")
    for case, K, T, n, d, size in cases:
        args = (K, T, n, d, size)
        got = call(check, fn, args, case, names)
        exp = ray_points(K.double(), T.double(), n, d.double(), size)
        unscaled = ray_points(K.double(), T.double(), n, d.double(), n)
        compare(check, "points", got, exp, case, describe(args, names), [
            Mistake(f"K is given for {size}-pixel images: scale fx, fy, cx, cy by grid / "
                    f"image_size = {n}/{size} for the {n} x {n} ray grid",
                    wrong=unscaled if n != size else None),
            Mistake("the depth axis comes second: (B, D, grid, grid, 3)",
                    wrong=exp.permute(0, 2, 3, 1, 4)),
            Mistake("rows are v, columns are u: point [b, d, i, j] is on the ray through pixel "
                    "(u, v) = (j + 0.5, i + 0.5)", wrong=exp.transpose(2, 3))], atol=1e-5)
    passed(check, [c[0] for c in cases])


def _dnp_reference(feats, depth, c2w, mask, K, r):
    b, k, _, h, w = feats.shape
    pts = camera.unproject_depth(depth[:, :, 0].double(), K.double()[:, None], c2w.double())
    coords = pts.permute(0, 1, 4, 2, 3)[:, :, None].to(feats.dtype)  # (B, K, 1, 3, H, W)
    probs = torch.ones(b, k, 1, h, w, dtype=feats.dtype)
    v_k, w_k = lift(coords, probs, feats, mask.to(feats.dtype), r, types=("identity",))
    return aggregate(v_k, w_k)


def check_dnp_lift(fn: Callable, hidden: bool = False) -> None:
    """Check ``fn(feats (B, K, C, H, W), depth (B, K, 1, H, W), cam2world (B, K, 4, 4),
    mask (B, K, 1, H, W), K (B, 3, 3), R) -> (V_bar (B, C, R, R, R), W_bar (B, 1, R, R, R))``:
    DnP's lifting, each foreground pixel unprojected with its depth and its view's camera and
    splatted (no symmetry), the views averaged (eq. 5)."""
    check = "check_dnp_lift"
    g = torch.Generator().manual_seed(14 + hidden_seed(hidden))
    cases = []
    for case, b, k, c, h, r in (("one view", 1, 1, 2, 6, 4), ("two objects, three views", 2, 3,
                                                             3, 6, 5),
                                ("float32", 1, 2, 2, 8, 6)):
        K, T = _cameras(g, b * k, h)
        K, T = K[::k].contiguous(), T.reshape(b, k, 4, 4)
        depth = 2.0 + 0.5 * (torch.rand(b, k, 1, h, h, generator=g, dtype=torch.float64) - 0.5)
        mask = torch.rand(b, k, 1, h, h, generator=g) < 0.6
        feats = torch.randn(b, k, c, h, h, generator=g, dtype=torch.float64)
        if case == "float32":
            feats, depth, T, K = feats.float(), depth.float(), T.float(), K.float()
        cases.append((case, feats, depth, T, mask, K, r))
    names = ("feats", "depth", "cam2world", "mask", "K", "R")
    for case, f, d, T, m, K, r in cases:
        args = (f, d, T, m, K, r)
        v_bar, w_bar = unpack(check, call(check, fn, args, case, names), 2, "V_bar, W_bar", case)
        exp_v, exp_w = _dnp_reference(f, d, T, m, K, r)
        inputs = describe(args, names)
        compare(check, "W_bar", w_bar, exp_w, case, inputs, [
            Mistake("splat only the foreground pixels (weight = mask)",
                    test=lambda x, e=exp_w: x.shape == e.shape and float(x.sum()) > float(e.sum())
                    * 1.2),
            Mistake("W_bar is the sum of the views' weights (B, 1, R, R, R), not their mean",
                    wrong=exp_w / f.shape[1] if f.shape[1] > 1 else None)], atol=1e-5)
        compare(check, "V_bar", v_bar, exp_v, case, inputs, [
            Mistake("average the views: V_bar = sum_k V_k / max(sum_k W_k, EPS)",
                    test=lambda x, e=exp_v: x.shape == e.shape and bool(torch.isnan(x).any()))],
                atol=1e-5)
    if not all(isinstance(x, torch.Tensor) for x in (v_bar, w_bar)):
        raise CheckFailed(f"{check}: return tensors")
    passed(check, [c[0] for c in cases])
