import math

import pytest
import torch

from mva_tutorial.ops.grid import sample_distance_field
from mva_tutorial.ops.symmetry import (
    KNOWN_TYPES,
    TYPES,
    closure,
    closure_size,
    coord_loss,
    min_closure_distance,
    nearest_in_closure,
    spurious_loss,
    symmetry_matrices,
)


@pytest.fixture(autouse=True)
def _seed():
    """Every test draws its random inputs from the same seed, whatever ran before it."""
    torch.manual_seed(0)


@pytest.mark.parametrize("sym", KNOWN_TYPES)
def test_closure_size_and_contains_point(sym):
    p = torch.rand(7, 5, 3) - 0.5
    c = closure(p, sym, n=12)
    m = closure_size(sym, n=12)
    assert c.shape == (7, 5, m, 3)
    assert torch.equal(c[..., 0, :], p)  # index 0 is the point itself
    assert m == {"identity": 1, "reflect_y": 2, "rot2_z": 2, "rot4_z": 4, "rot_cont_z": 12,
                 "reflect_xy": 4}[sym]


@pytest.mark.parametrize("sym", KNOWN_TYPES)
def test_closure_is_closed(sym):
    """Applying any transformation of the type to the closure gives the same set back."""
    p = torch.rand(20, 3, dtype=torch.float64) - 0.5
    c = closure(p, sym, n=8)  # (20, M, 3)
    for a in symmetry_matrices(sym, n=8, dtype=torch.float64):
        moved = c @ a.T  # (20, M, 3)
        d = torch.cdist(moved, c)  # every moved point is one of the closure points
        assert d.amin(-1).max() < 1e-12
    # distinct points (a generic point has a closure of M distinct points)
    if c.shape[1] > 1:
        d = torch.cdist(c, c) + torch.eye(c.shape[1], dtype=c.dtype) * 10
        assert d.amin() > 1e-6


def test_rot_cont_closure_angles():
    p = torch.tensor([[0.3, 0.0, 0.1]])
    c = closure(p, "rot_cont_z", n=16)[0]
    ang = torch.atan2(c[:, 1], c[:, 0]) % (2 * math.pi)
    expected = 2 * math.pi * torch.arange(16) / 16
    assert torch.allclose(ang, expected, atol=1e-6)
    assert torch.allclose(c[:, 2], torch.full((16,), 0.1))


def test_closure_specific_values():
    p = torch.tensor([0.1, 0.2, 0.3])
    assert torch.allclose(closure(p, "reflect_y")[1], torch.tensor([0.1, -0.2, 0.3]))
    assert torch.allclose(closure(p, "rot2_z")[1], torch.tensor([-0.1, -0.2, 0.3]))
    assert torch.allclose(closure(p, "rot4_z")[1], torch.tensor([-0.2, 0.1, 0.3]))
    # the Klein four-group of the two mirrors: it holds rot2_z's and reflect_y's closures
    klein = closure(p, "reflect_xy")
    assert torch.allclose(klein, torch.tensor([[0.1, 0.2, 0.3], [0.1, -0.2, 0.3],
                                               [-0.1, 0.2, 0.3], [-0.1, -0.2, 0.3]]))
    for sub in ("reflect_y", "rot2_z"):
        assert torch.cdist(closure(p, sub), klein).amin(-1).max() < 1e-7
    assert "reflect_xy" not in TYPES  # the paper's five stay the default everywhere


@pytest.mark.parametrize("sym", KNOWN_TYPES)
def test_min_distance_zero_on_orbit(sym):
    p = torch.rand(50, 3, dtype=torch.float64) - 0.5
    orbit = closure(p, sym, n=16)
    for m in range(orbit.shape[1]):
        d = min_closure_distance(p, orbit[:, m], sym)
        assert d.abs().max() < 1e-9


@pytest.mark.parametrize("sym", [t for t in KNOWN_TYPES if t != "rot_cont_z"])
def test_min_distance_matches_brute_force(sym):
    p, t = torch.rand(2, 100, 3, dtype=torch.float64) - 0.5
    brute = (closure(p, sym) - t[:, None]).norm(dim=-1).amin(-1)
    assert torch.allclose(min_closure_distance(p, t, sym), brute)


@pytest.mark.parametrize("sym", KNOWN_TYPES)
def test_nearest_in_closure_is_on_the_orbit_at_the_min_distance(sym):
    p, t = torch.rand(2, 100, 3, dtype=torch.float64) - 0.5
    near = nearest_in_closure(p, t, sym)
    assert torch.allclose((near - t).norm(dim=-1), min_closure_distance(p, t, sym))
    # it is an image of p: same height, same radius (and for the finite types in the closure)
    assert torch.allclose(near[:, 2], p[:, 2])
    assert torch.allclose(near[:, :2].norm(dim=-1), p[:, :2].norm(dim=-1))
    if sym != "rot_cont_z":
        assert ((closure(p, sym) - near[:, None]).norm(dim=-1).amin(-1) < 1e-12).all()
    on_axis = torch.tensor([[0.0, 0.0, 0.2]], dtype=torch.float64)  # every image equally near
    near = nearest_in_closure(p[:1], on_axis, sym)
    assert torch.isfinite(near).all()
    assert torch.allclose((near - on_axis).norm(dim=-1), min_closure_distance(p[:1], on_axis, sym))
    with pytest.raises(ValueError, match="same shape"):
        nearest_in_closure(p, t[:3], sym)


def test_continuous_distance_agrees_with_dense_sampling():
    g = torch.Generator().manual_seed(3)
    p, t = torch.rand(2, 200, 3, dtype=torch.float64, generator=g) - 0.5
    n = 20000
    dense = (closure(p, "rot_cont_z", n=n) - t[:, None]).norm(dim=-1).amin(-1)
    exact = min_closure_distance(p, t, "rot_cont_z")
    assert (exact <= dense + 1e-12).all()  # the exact min is never above a sampled one
    # and the sampled one is above it by at most the sampling gap: with the nearest sample
    # at most pi / n from the best angle, dense^2 - exact^2 = 2 r_p r_t (1 - cos dphi)
    r_p, r_t = p[:, :2].norm(dim=-1), t[:, :2].norm(dim=-1)
    gap = 2 * r_p * r_t * (1 - math.cos(math.pi / n))
    assert (dense**2 - exact**2 <= gap + 1e-12).all()
    assert torch.allclose(exact, dense, atol=1e-5)


def test_continuous_gradient_finite_on_axis():
    p = torch.tensor([[0.0, 0.0, 0.2]], dtype=torch.float64, requires_grad=True)
    t = torch.tensor([[0.3, 0.1, -0.1]], dtype=torch.float64)
    min_closure_distance(p, t, "rot_cont_z").sum().backward()
    # the distance is sqrt(r_t^2 + (p_z - t_z)^2): d/dp_z = (p_z - t_z) / d, and 0 across the
    # axis (the safe subgradient at r_p = 0)
    d = math.sqrt(0.1 + 0.3**2)
    assert torch.allclose(p.grad, torch.tensor([[0.0, 0.0, 0.3 / d]], dtype=torch.float64))
    # and the target on the axis too: the distance is |p|, its gradient p / |p|
    p2 = torch.tensor([[0.2, 0.1, 0.0]], dtype=torch.float64, requires_grad=True)
    min_closure_distance(p2, torch.zeros(1, 3, dtype=torch.float64), "rot_cont_z").sum().backward()
    assert torch.allclose(p2.grad, p2.detach() / p2.detach().norm())


def _loss_inputs(b=2, g=5, h=6, w=5, dtype=torch.float64):
    coords = (torch.rand(b, g, 3, h, w, dtype=dtype) - 0.5) * 0.9
    probs = torch.softmax(torch.randn(b, g, h, w, dtype=dtype), dim=1)
    target = torch.rand(b, 3, h, w, dtype=dtype) - 0.5
    mask = torch.rand(b, 1, h, w) > 0.3
    return coords, probs, target, mask


def test_coord_loss_value_matches_definition():
    coords, probs, target, mask = _loss_inputs()
    loss = coord_loss(coords, probs, target, mask)
    total, count = 0.0, 0
    for b in range(2):
        for i in range(6):
            for j in range(5):
                if not mask[b, 0, i, j]:
                    continue
                count += 1
                for g, sym in enumerate(TYPES):
                    d = min_closure_distance(coords[b, g, :, i, j], target[b, :, i, j], sym)
                    total += float(probs[b, g, i, j] * d)
    assert math.isclose(float(loss), total / count, rel_tol=1e-10)


def test_coord_loss_zero_on_orbit_and_background_ignored():
    _, _, target, mask = _loss_inputs(g=1)
    t = target.permute(0, 2, 3, 1)
    for sym in TYPES:
        orbit = closure(t, sym, n=16)[..., -1, :]  # the last closure point
        coords = orbit.permute(0, 3, 1, 2)[:, None]  # (B, 1, 3, H, W)
        probs = torch.ones(2, 1, 6, 5, dtype=torch.float64)
        # garbage on the background must not count
        bg = ~mask.expand(-1, 3, -1, -1)[:, None]
        coords = torch.where(bg, torch.full_like(coords, 0.4), coords)
        loss = coord_loss(coords, probs, target, mask, types=(sym,))
        assert float(loss) < 1e-9, sym
    empty = torch.zeros_like(mask)
    c, p, t, _ = _loss_inputs()
    assert float(coord_loss(c, p, t, empty)) == 0.0


def test_coord_loss_gradcheck():
    coords, probs, target, mask = _loss_inputs(h=3, w=3)
    coords.requires_grad_(True)
    probs.requires_grad_(True)
    assert torch.autograd.gradcheck(
        lambda c, p: coord_loss(c, p, target, mask), (coords, probs), eps=1e-6, atol=1e-5
    )



def test_coord_loss_min_coord_weight_floors_only_the_coordinate_gradient():
    coords, probs, target, mask = _loss_inputs(h=3, w=3)
    grads = {}
    for w in (0.0, 0.2):
        c, p = coords.clone().requires_grad_(True), probs.clone().requires_grad_(True)
        loss = coord_loss(c, p, target, mask, min_coord_weight=w)
        loss.backward()
        grads[w] = (float(loss.detach()), c.grad, p.grad)
    value0, gc0, gp0 = grads[0.0]
    value, gc, gp = grads[0.2]
    assert math.isclose(value, value0, rel_tol=1e-12)  # the value is equation 1's
    assert torch.allclose(gp, gp0)  # so is the gradient to the probabilities
    # to the coordinates: max(P, w) / P times equation 1's (equation 1's is P * d')
    scale = (probs.clamp_min(0.2) / probs)[:, :, None]  # (B, G, 1, H, W)
    assert torch.allclose(gc, gc0 * scale)
    assert not torch.allclose(gc, gc0)
    # one type (P = 1): the floor 1 / G = 1 changes nothing
    one = torch.ones_like(probs[:, :1])
    c1, c2 = coords[:, :1].clone().requires_grad_(True), coords[:, :1].clone().requires_grad_(True)
    coord_loss(c1, one, target, mask, types=("identity",)).backward()
    coord_loss(c2, one, target, mask, types=("identity",), min_coord_weight=1.0).backward()
    assert torch.equal(c1.grad, c2.grad)
    with pytest.raises(ValueError, match="min_coord_weight"):
        coord_loss(coords, probs, target, mask, min_coord_weight=1.5)

def _sphere_field(s=16, radius=0.3, dtype=torch.float64):
    c = -0.5 + (torch.arange(s, dtype=dtype) + 0.5) / s
    x, y, z = torch.meshgrid(c, c, c, indexing="ij")
    return ((x**2 + y**2 + z**2).sqrt() - radius).abs()[None, None]


def test_spurious_loss_on_and_off_surface():
    """A point on a sphere under rot_cont_z stays on the sphere; a reflected point does too;
    but on an asymmetric shape the spurious closure points cost."""
    field = _sphere_field(s=32).expand(2, 1, -1, -1, -1)
    direction = torch.randn(2, 3, 4, 4, dtype=torch.float64)
    on_sphere = 0.3 * direction / direction.norm(dim=1, keepdim=True)
    coords = on_sphere[:, None].expand(-1, 5, -1, -1, -1)
    probs = torch.full((2, 5, 4, 4), 0.2, dtype=torch.float64)
    mask = torch.ones(2, 1, 4, 4, dtype=torch.bool)
    loss = spurious_loss(coords, probs, field, mask)
    assert float(loss) < 0.02  # only the trilinear interpolation error of the field

    # shape = a small ball off the axis at +x: rotated copies are far from it
    s = 16
    c = -0.5 + (torch.arange(s, dtype=torch.float64) + 0.5) / s
    x, y, z = torch.meshgrid(c, c, c, indexing="ij")
    ball = (((x - 0.3) ** 2 + y**2 + z**2).sqrt() - 0.1).abs()[None, None].expand(2, 1, -1, -1, -1)
    pts = torch.zeros(2, 1, 3, 4, 4, dtype=torch.float64)
    pts[:, :, 0] = 0.3 + 0.1  # on the ball's surface at its +x pole
    probs1 = torch.ones(2, 1, 4, 4, dtype=torch.float64)
    l_id = spurious_loss(pts, probs1, ball, mask, types=("identity",))
    l_rot = spurious_loss(pts, probs1, ball, mask, types=("rot2_z",))
    assert float(l_id) < 0.03
    assert float(l_rot) > 0.5


def test_spurious_loss_value_matches_definition():
    """Only foreground pixels count (the loss gathers them before sampling the field)."""
    coords, probs, _, mask = _loss_inputs()
    field = torch.rand(2, 1, 8, 8, 8, dtype=torch.float64)
    loss = spurious_loss(coords, probs, field, mask, n=6)
    total, count = 0.0, 0
    for b in range(2):
        for i, j in mask[b, 0].nonzero().tolist():
            count += 1
            for g, sym in enumerate(TYPES):
                pts = closure(coords[b, g, :, i, j], sym, 6)  # (M, 3)
                d = sample_distance_field(field[b:b + 1], pts[None])[0].max()
                total += float(probs[b, g, i, j] * d)
    assert 0 < count < mask[:, 0].numel()
    assert math.isclose(float(loss), total / count, rel_tol=1e-10)


def test_spurious_loss_gradcheck():
    coords, probs, _, mask = _loss_inputs(h=3, w=2)
    field = torch.rand(2, 1, 8, 8, 8, dtype=torch.float64)
    coords.requires_grad_(True)
    probs.requires_grad_(True)
    assert torch.autograd.gradcheck(
        lambda c, p: spurious_loss(c, p, field, mask, n=6), (coords, probs), eps=1e-6, atol=1e-5
    )


def test_float32_and_nosym_types():
    coords, probs, target, mask = _loss_inputs(dtype=torch.float32)
    assert coord_loss(coords, probs, target, mask).dtype == torch.float32
    one = coord_loss(coords[:, :1], torch.ones_like(probs[:, :1]), target, mask,
                     types=("identity",))
    assert torch.isfinite(one)


def test_bad_inputs_give_clear_errors():
    coords, probs, target, mask = _loss_inputs()
    with pytest.raises(ValueError, match="coords must have shape"):
        coord_loss(coords[:, :, :2], probs, target, mask)
    with pytest.raises(ValueError, match="G=5 types"):
        coord_loss(coords, probs, target, mask, types=("identity",))
    with pytest.raises(ValueError, match="mask must have shape"):
        coord_loss(coords, probs, target, mask[:, :, :3])
    bad = coords.clone()
    bad[0, 0, 0, 0, 0] = float("nan")
    with pytest.raises(ValueError, match="non-finite"):
        coord_loss(bad, probs, target, mask)
    with pytest.raises(ValueError, match="non-finite"):
        min_closure_distance(torch.tensor([float("inf"), 0, 0]), torch.zeros(3), "rot4_z")
    with pytest.raises(ValueError, match="unknown symmetry type"):
        closure(torch.zeros(3), "rot3_z")
    with pytest.raises(ValueError, match=r"\(\.\.\., 3\)"):
        closure(torch.zeros(4, 2), "identity")
    with pytest.raises(ValueError, match="distance_field"):
        spurious_loss(coords, probs, torch.rand(2, 8, 8, 8), mask)
