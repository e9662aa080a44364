"""The exercise checkers: the package's own code passes, a stub and plausible wrong answers fail
with a message that says what differed and, for the common mistakes, why."""

import math

import numpy as np
import pytest
import torch

from mva_tutorial.course import capstone, checks
from mva_tutorial.models.heads import occupancy_loss
from mva_tutorial.models.renderer import composite, ray_points
from mva_tutorial.ops import camera
from mva_tutorial.ops.grid import sample_distance_field
from mva_tutorial.ops.metrics import iou
from mva_tutorial.ops.splat import aggregate, cell_weights, lift
from mva_tutorial.ops.symmetry import (
    TYPES,
    closure,
    coord_loss,
    min_closure_distance,
    spurious_loss,
)


@pytest.fixture(autouse=True)
def no_guard(monkeypatch):
    """These tests compare the checkers with the package's own code, which the guard refuses
    while a checker runs (tests/test_grading.py tests the guard)."""
    monkeypatch.setattr(checks.guard, "FORBIDDEN", {})


def ref_threshold_iou(vp, vg, tp, tg, ts):
    scores = [float(iou(vp >= t, vg).mean()) for t in ts]
    best = ts[int(np.argmax(scores))]
    return best, float(iou(tp >= best, tg).mean())


REFERENCE = {
    "closure": closure,
    "cont_distance": lambda p, t: min_closure_distance(p, t, "rot_cont_z"),
    "coord_loss": coord_loss,
    "spurious_loss": lambda c, p, f, m, n=16: spurious_loss(c, p, f, m, n=n),
    "cell_weights": cell_weights,
    "aggregate": aggregate,
    "composite": composite,
    "threshold_iou": ref_threshold_iou,
    "project_points": lambda p, K, T: camera.project(p, K[:, None], T[:, None]),
    "nocs_from_depth": lambda d, K, T, m: (camera.unproject_depth(d, K, T) + 0.5) * m[..., None],
    "lift": lambda c, p, f, m, r, n, t: lift(c, p, f, m, r, n_cont=n, types=t),
    "occupancy_head": lambda v, w1, b1, w2, b2: torch.nn.functional.conv3d(
        torch.relu(torch.nn.functional.conv3d(v, w1, b1, padding=1)), w2, b2),
    "occupancy_loss": occupancy_loss,
    "ray_points": ray_points,
    "dnp_lift": lambda f, d, T, m, K, r: _dnp(f, d, T, m, K, r),
    "joint_loss": capstone.joint_objective,
}


def _dnp(feats, depth, c2w, mask, K, r):
    from mva_tutorial.models.dnp import DepthPoseModel, DnPConfig
    out = DepthPoseModel(DnPConfig.tiny(resolution=r)).double().lift_from(
        feats.double(), depth.double(), c2w.double(), mask, K.double())
    return out["V_bar"], out["W_bar"]


def check_of(name):
    return checks.EXERCISES[name][1]


def fails_with(name, fn, *needles):
    with pytest.raises(checks.CheckFailed) as info:
        check_of(name)(fn)
    msg = str(info.value)
    assert msg.startswith(f"check_{name}:"), msg
    for needle in needles:
        assert needle in msg, f"{needle!r} not in message:\n{msg}"
    assert isinstance(info.value, AssertionError)  # nbgrader / pytest see a failed test
    return msg


def test_every_exercise_has_a_reference_and_a_named_checker():
    assert set(checks.EXERCISES) == set(REFERENCE)
    assert len(checks.EXERCISES) >= 16
    assert set(checks.FORBIDDEN) == set(checks.EXERCISES)
    for name, (nb, fn) in checks.EXERCISES.items():
        assert fn.__name__ == f"check_{name}" and getattr(checks, f"check_{name}") is fn
        assert nb.isdigit() and len(nb) == 2


def test_every_forbidden_name_resolves():
    """The guard names what it forbids by string: a rename elsewhere must fail here, not leave
    an exercise silently unguarded."""
    import importlib
    for exercise, names in checks.FORBIDDEN.items():
        for spec in names:
            module, _, attr = spec.partition(":")
            obj = importlib.import_module(module)
            for part in attr.split("."):
                assert hasattr(obj, part), f"{exercise}: {spec} does not resolve"
                obj = getattr(obj, part)


@pytest.mark.parametrize("name", sorted(REFERENCE))
def test_package_implementation_passes(name, capsys):
    assert check_of(name)(REFERENCE[name]) is None
    out = capsys.readouterr().out.strip()
    assert out.startswith(f"check_{name}: passed (") and out.count("\n") == 0


@pytest.mark.parametrize("name", sorted(REFERENCE))
def test_not_implemented_stub_fails_clearly(name):
    def my_function(*args, **kwargs):
        raise NotImplementedError()

    fails_with(name, my_function, "my_function is not implemented yet", "YOUR CODE HERE")


@pytest.mark.parametrize("name", sorted(REFERENCE))
def test_crash_names_the_case_and_the_error(name):
    def crashes(*args, **kwargs):
        raise IndexError("index 7 is out of bounds")

    fails_with(name, crashes, "raised IndexError on case '", "index 7 is out of bounds")


def test_returning_the_wrong_kind_of_thing():
    fails_with("closure", lambda p, s, n=16: p.tolist(), "should be a tensor, got list")
    fails_with("aggregate", lambda v, w: v.sum(1), "should return 2 values (V_bar, W_bar)")


# --- plausible wrong answers, one diagnosis each ---------------------------------------------

def rotations(p, angles):
    x, y, z = p.unbind(-1)
    return torch.stack([torch.stack([x * math.cos(a) - y * math.sin(a),
                                     x * math.sin(a) + y * math.cos(a), z], -1)
                        for a in angles], -2)


def closure_clockwise(p, sym, n=16):
    if sym in ("identity", "reflect_y"):
        return closure(p, sym, n)
    m = {"rot2_z": 2, "rot4_z": 4, "rot_cont_z": n}[sym]
    return rotations(p, [-2 * math.pi * i / m for i in range(m)])


def closure_reflect_x(p, sym, n=16):
    if sym != "reflect_y":
        return closure(p, sym, n)
    return torch.stack([p, p * torch.tensor([-1.0, 1.0, 1.0], dtype=p.dtype)], -2)


def test_closure_mistakes():
    fails_with("closure", closure_clockwise, "rot4_z", "expected -0.1, got 0.1",
               "wrong order", "counter-clockwise")
    fails_with("closure", closure_reflect_x, "reflect_y", "negate y, not x")
    fails_with("closure", lambda p, s, n=16: closure(p, s, 16), "n=5", "use the argument n")
    fails_with("closure", lambda p, s, n=16: closure(p, s, n).movedim(-2, 0),
               "expected shape (2, 4, 1, 3), got (1, 2, 4, 3)", "second to last")
    fails_with("closure", lambda p, s, n=16: rotations(p, torch.linspace(0, 2 * math.pi, n))
               if s == "rot_cont_z" else closure(p, s, n), "linspace")


def cont_no_height(p, t):
    return (p[..., :2].norm(dim=-1) - t[..., :2].norm(dim=-1)).abs()


def cont_unsafe_sqrt(p, t):
    rp = torch.sqrt(p[..., 0] ** 2 + p[..., 1] ** 2)
    rt = torch.sqrt(t[..., 0] ** 2 + t[..., 1] ** 2)
    return torch.sqrt((rp - rt) ** 2 + (p[..., 2] - t[..., 2]) ** 2)


def test_cont_distance_mistakes():
    fails_with("cont_distance", cont_no_height, "random pairs", "include the height")
    fails_with("cont_distance", lambda p, t: (p - t).norm(dim=-1), "plain distance")
    fails_with("cont_distance", lambda p, t: cont_unsafe_sqrt(p, t) ** 2, "not its square")
    msg = fails_with("cont_distance", cont_unsafe_sqrt, "pred on the z axis", "safe square root")
    assert "NaN or inf" in msg
    fails_with("cont_distance",
               lambda p, t: torch.as_tensor(cont_unsafe_sqrt(p, t).detach().numpy()),
               "has no gradient")


def lc_all_pixels(coords, probs, target, mask):
    t = target.permute(0, 2, 3, 1)
    d = torch.stack([min_closure_distance(coords[:, g].permute(0, 2, 3, 1), t, s)
                     for g, s in enumerate(TYPES)], 1)
    return (probs * d).sum(1).mean()


def lc_nan_when_empty(coords, probs, target, mask):
    t = target.permute(0, 2, 3, 1)
    d = torch.stack([min_closure_distance(coords[:, g].permute(0, 2, 3, 1), t, s)
                     for g, s in enumerate(TYPES)], 1)
    m = mask[:, 0].to(d.dtype)
    return ((probs * d).sum(1) * m).sum() / m.sum()


def lc_unweighted(coords, probs, target, mask):
    return coord_loss(coords, torch.ones_like(probs), target, mask)


def test_coord_loss_mistakes():
    fails_with("coord_loss", lc_all_pixels, "foreground pixels only")
    fails_with("coord_loss", lc_nan_when_empty, "no foreground pixel", "not NaN", "got nan")
    fails_with("coord_loss", lc_unweighted, "by its probability P^g")
    fails_with("coord_loss", lambda c, p, t, m: coord_loss(c, p, t, m).detach(),
               "differentiable")


def ls_mean_over_closure(coords, probs, field, mask, n=16):
    b, _, _, h, w = coords.shape
    per = []
    for g, s in enumerate(TYPES):
        pts = closure(coords[:, g].permute(0, 2, 3, 1), s, n)
        per.append(sample_distance_field(field, pts.reshape(b, -1, 3)).reshape(b, h, w, -1)
                   .mean(-1))
    m = mask[:, 0].to(coords.dtype)
    return ((probs * torch.stack(per, 1)).sum(1) * m).sum() / m.sum().clamp_min(1)


def test_spurious_loss_mistakes():
    fails_with("spurious_loss", ls_mean_over_closure, "take the max of D over the closure")
    fails_with("spurious_loss", lambda c, p, f, m, n=16: spurious_loss(c, p, f, m, n=16),
               "n=6 circle samples", "pass n on")


def weights_zyx(points, r):
    return cell_weights(points, r).permute(0, 1, 4, 3, 2)


def weights_no_half(points, r):
    c = -0.5 + torch.arange(r, dtype=points.dtype) / r
    h = (1 - r * (points[..., None] - c).abs()).clamp_min(0)
    return h[:, :, 0, :, None, None] * h[:, :, 1, None, :, None] * h[:, :, 2, None, None, :]


def test_cell_weights_mistakes():
    fails_with("cell_weights", weights_zyx, "wrong axis order")
    fails_with("cell_weights", weights_no_half, "not at -0.5 + i / R")
    fails_with("cell_weights", lambda p, r: cell_weights(p, r) * 2, "sum to 1")


def aggregate_nan(v, w):
    return v.sum(1) / w.sum(1), w.sum(1)


def aggregate_mean_of_averages(v, w):
    return (v / w.clamp_min(1e-6)).mean(1), w.sum(1)


def test_aggregate_mistakes():
    msg = fails_with("aggregate", aggregate_nan, "wrong V_bar", "two views, some cells empty",
                     "got nan", "division by zero in empty cells")
    assert "expected 0" in msg
    fails_with("aggregate", aggregate_mean_of_averages, "not the per-view averages")
    fails_with("aggregate", lambda v, w: (v.sum(1) / w.sum(1).clamp_min(1e-6), w.mean(1)),
               "wrong W_bar", "not their mean")
    fails_with("aggregate", lambda v, w: (v.sum(0) / w.sum(0).clamp_min(1e-6), w.sum(0)),
               "expected shape (1, 3, 4, 4, 4), got (2, 3, 4, 4, 4)", "the views are axis 1")


def composite_unnormalised(f, s, d):
    w = s[:, 0].exp()
    return (f * w[:, None]).sum(2), w, (w * d[None, :, None, None]).sum(1, keepdim=True)


def composite_naive_softmax(f, s, d):
    e = s[:, 0].exp()
    w = e / e.sum(1, keepdim=True)
    return (f * w[:, None]).sum(2), w, (w * d[None, :, None, None]).sum(1, keepdim=True)


def composite_channel_softmax(f, s, d):
    w = torch.softmax(s, dim=1)[:, 0]
    return (f * w[:, None]).sum(2), w, (w * d[None, :, None, None]).sum(1, keepdim=True)


def test_composite_mistakes():
    fails_with("composite", composite_unnormalised, "wrong weights", "unnormalised weights")
    fails_with("composite", composite_naive_softmax, "large scores", "exp overflows")
    fails_with("composite", composite_channel_softmax, "the channel axis of scores")
    fails_with("composite", lambda f, s, d: (composite(f, s, d)[0], composite(f, s, d)[1],
                                             composite(f, s, d)[2][:, 0]), "keepdim=True")


def threshold_on_test(vp, vg, tp, tg, ts):
    scores = [float(iou(tp >= t, tg).mean()) for t in ts]
    best = ts[int(np.argmax(scores))]
    return best, max(scores)


def threshold_nan_empty(vp, vg, tp, tg, ts):
    def mean_iou(p, g, t):
        a, b = (p >= t).flatten(1), g.flatten(1)
        return float(((a & b).sum(1).float() / (a | b).sum(1).float()).mean())
    scores = [mean_iou(vp, vg, t) for t in ts]
    best = ts[int(np.argmax(scores))]
    return best, mean_iou(tp, tg, best)


def threshold_strict(vp, vg, tp, tg, ts):
    scores = [float(iou(vp > t, vg).mean()) for t in ts]
    best = ts[int(np.argmax(scores))]
    return best, float(iou(tp > best, tg).mean())


def test_threshold_iou_mistakes():
    msg = fails_with("threshold_iou", threshold_on_test, "prefer different thresholds",
                     "expected 0.25", "got 0.75", "chose the threshold on the test split")
    assert "validation mean IoU" in msg
    fails_with("threshold_iou", threshold_nan_empty, "both empty", "got nan",
               "IoU of two empty grids")
    fails_with("threshold_iou", threshold_strict, "equal to a threshold", "not >")


def my_composite(features, scores, depths):
    """A from-scratch solution (the one notebook 07's exercise expects), not the package's."""
    s = scores[:, 0]
    e = torch.exp(s - s.amax(dim=1, keepdim=True))
    weights = e / e.sum(dim=1, keepdim=True)
    feature = (features * weights[:, None]).sum(dim=2)
    return feature, weights, (weights * depths[None, :, None, None]).sum(dim=1, keepdim=True)


def test_from_scratch_composite_passes(capsys):
    checks.check_composite(my_composite)
    assert "check_composite: passed" in capsys.readouterr().out


# --- the exercises of notebooks 02, 03, 05, 07, 08 and 09 ---------------------------------------

def test_project_points_mistakes():
    def no_flip(p, K, T):
        uv, d = camera.project(p, K[:, None], T[:, None])
        return torch.stack([uv[..., 0], 2 * K[:, None, 1, 2] - uv[..., 1]], -1), d

    fails_with("project_points", no_flip, "row 0 is the top of the image")


def test_nocs_from_depth_mistakes():
    fails_with("nocs_from_depth", lambda d, K, T, m: camera.unproject_depth(d, K, T)
               * m[..., None], "plus 0.5")


def test_lift_mistakes():
    def no_closure(c, p, f, m, r, n, t):  # every type's point splatted once, as identity
        b, k, g, _, h, w = c.shape
        return lift(c.transpose(2, 3).reshape(b, k, 1, 3, g * h, w).transpose(2, 3)
                    .reshape(b, k, 1, 3, g * h, w), p.reshape(b, k, 1, g * h, w),
                    f.repeat(1, 1, 1, g, 1), m.repeat(1, 1, 1, g, 1), r, types=("identity",))

    fails_with("lift", no_closure, "splat every point of each type's closure")


def test_occupancy_loss_mistakes():
    fails_with("occupancy_loss", lambda x, t: -(t[:, None] * torch.log(torch.sigmoid(x)) + (
        ~t[:, None]) * torch.log(1 - torch.sigmoid(x))).mean(), "stable form")


def test_occupancy_head_mistakes():
    fails_with("occupancy_head", lambda v, w1, b1, w2, b2: torch.nn.functional.conv3d(
        torch.nn.functional.conv3d(v, w1, b1, padding=1), w2, b2), "apply ReLU between")


def test_ray_points_mistakes():
    fails_with("ray_points", lambda K, T, g, d, s: ray_points(K, T, g, d, g),
               "scale fx, fy, cx, cy by grid / image_size")


def test_joint_loss_mistakes():
    def no_floor(out, views, batch, weights):
        terms = capstone.joint_objective(out, views, batch, weights)
        terms["coord"] = coord_loss(out["coords"].flatten(0, 1), out["probs"].flatten(0, 1),
                                    batch["nocs"].flatten(0, 1) - 0.5, batch["mask"].flatten(0, 1))
        terms["total"] = sum(weights[t] * terms[t] for t in capstone.JOINT_TERMS)
        return terms

    fails_with("joint_loss", no_floor, "min_coord_weight = 1 / G")

    def unweighted(out, views, batch, weights):
        terms = capstone.joint_objective(out, views, batch, weights)
        terms["total"] = sum(terms[t] for t in capstone.JOINT_TERMS)
        return terms

    fails_with("joint_loss", unweighted, "weight each term by weights[term]")


def test_hidden_cases_differ_from_the_visible_ones(capsys):
    seen = []

    def spy(p, s, n=16):
        seen.append(p.clone())
        return closure(p, s, n)

    checks.check_closure(spy)
    visible = len(seen)
    checks.check_closure(spy, hidden=True)
    assert len(seen) == 2 * visible
    assert any(not torch.equal(a, b) for a, b in zip(seen[:visible], seen[visible:]))


# --- mistakes the checks once tolerated, and hints they lacked ------------------------------------

def test_a_larger_division_floor_than_eps_fails_aggregate():
    def floored(v_k, w_k):
        w = w_k.sum(1)
        return v_k.sum(1) / w.clamp_min(0.1), w

    fails_with("aggregate", floored, "little weight", "a floor of 0.1")


def test_the_last_maximum_on_a_tie_fails_threshold_iou():
    def last_max(vp, vg, tp, tg, ts):
        scores = [float(iou(vp >= t, vg).mean()) for t in ts]
        best = ts[len(scores) - 1 - int(np.argmax(scores[::-1]))]
        return best, float(iou(tp >= best, tg).mean())

    fails_with("threshold_iou", last_max, "tie on validation", "take the first of them")


def test_the_first_objects_intrinsics_for_every_object_fail_project_points():
    def first_k(p, K, T):
        return camera.project(p, K[:1, None].expand(K.shape[0], 1, 3, 3), T[:, None])

    fails_with("project_points", first_k, "own intrinsics K[b]")


def test_an_unnormalised_coord_loss_gets_its_hint():
    def summed(c, p, t, m):
        t_ = t.permute(0, 2, 3, 1)
        d = torch.stack([min_closure_distance(c[:, i].permute(0, 2, 3, 1), t_, s)
                         for i, s in enumerate(TYPES)], 1)
        return ((p * d).sum(1) * m[:, 0]).sum()

    fails_with("coord_loss", summed, "divide the masked sum by their number")


def test_a_negated_cross_entropy_gets_the_sign_hint():
    fails_with("occupancy_loss", lambda x, t: -occupancy_loss(x, t), "mind the sign")


def test_a_softmax_over_the_wrong_axis_gets_only_the_axis_hint():
    def over_h(features, scores, depths):
        w = torch.softmax(scores[:, 0], dim=2)  # over H, not D
        return (features * w[:, None]).sum(2), w, (w * depths[None, :, None, None]).sum(1, True)

    msg = fails_with("composite", over_h, "axis of size 1", "the depth axis D")
    assert "unnormalised" not in msg
