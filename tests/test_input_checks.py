"""Inputs that would give a silent, wrong answer give one clear error each: another image
size than the model's, intrinsics of another image size, integer or negative probabilities,
an empty batch, negative splat weights, repeated types and bare-string type lists, and query
cameras of a shape ``synthesize`` does not take."""

import pytest
import torch

from mva_tutorial.models.aggregator import ModelConfig
from mva_tutorial.models.methods import build_model
from mva_tutorial.ops import camera as C
from mva_tutorial.ops.splat import lift, splat_points
from mva_tutorial.ops.symmetry import check_types, closure_size, coord_loss, spurious_loss

METHODS = ("ours", "ours_nosym", "dnp", "r2n2")


@pytest.fixture(scope="module")
def tiny_models():
    torch.manual_seed(0)
    return {m: build_model(m, "tiny").eval() for m in METHODS}  # 32 x 32 images


def _views(size, b=1, k=2):
    rgb = torch.rand(b, k, 3, size, size, generator=torch.Generator().manual_seed(0))
    mask = torch.zeros(b, k, 1, size, size, dtype=torch.bool)
    mask[..., size // 4: 3 * size // 4, size // 4: 3 * size // 4] = True
    return rgb, mask


@pytest.mark.parametrize("method", METHODS)
@pytest.mark.parametrize("size", [16, 48, 64])
def test_views_of_another_size_are_refused(tiny_models, method, size):
    model = tiny_models[method]
    assert model.config.image_size == 32
    rgb, mask = _views(size)
    with pytest.raises(ValueError, match=f"{size} x {size} but this model takes 32 x 32.*"
                                         "interpolate"):
        model.predict_occupancy(rgb, mask)
    model.predict_occupancy(*_views(32))  # its own size works


@pytest.mark.parametrize("method", METHODS)
def test_synthesize_refuses_intrinsics_of_another_image_size(tiny_models, method):
    model = tiny_models[method]
    rgb, mask = _views(32)
    c2w = torch.tensor(C.sample_cameras(2, 0), dtype=torch.float32)[None]  # (1, 2, 4, 4)
    for size in (64, 128, 16):
        K = torch.tensor(C.intrinsics(size), dtype=torch.float32)[None]
        with pytest.raises(ValueError, match=f"intrinsics of a {size}-pixel image"):
            model.synthesize(rgb, mask, K, c2w)
    K = torch.tensor(C.intrinsics(32), dtype=torch.float32)[None]
    assert model.synthesize(rgb, mask, K, c2w).shape == (1, 2, 3, 32, 32)


@pytest.mark.parametrize("method", METHODS)
def test_synthesize_takes_one_camera_per_object_and_refuses_other_shapes(tiny_models, method):
    model = tiny_models[method]
    rgb, mask = _views(32)
    c2w = torch.tensor(C.sample_cameras(2, 0), dtype=torch.float32)[None]  # (1, 2, 4, 4)
    K = torch.tensor(C.intrinsics(32), dtype=torch.float32)[None]
    one = model.synthesize(rgb, mask, K, c2w[:, 0])  # (1, 4, 4): no view axis, as documented
    assert one.shape == (1, 3, 32, 32)
    assert torch.allclose(one, model.synthesize(rgb, mask, K, c2w)[:, 0], atol=1e-5)
    for bad in (c2w[0, 0], c2w[..., :3, :], c2w[None]):
        with pytest.raises(ValueError, match=r"cam2world must be \(B, V, 4, 4\) or \(B, 4, 4\)"):
            model.synthesize(rgb, mask, K, bad)


def _loss_inputs(b=1, g=2, h=4, w=4):
    gen = torch.Generator().manual_seed(0)
    coords = torch.rand(b, g, 3, h, w, generator=gen) - 0.5
    probs = torch.softmax(torch.rand(b, g, h, w, generator=gen), 1)
    target = torch.rand(b, 3, h, w, generator=gen) - 0.5
    mask = torch.ones(b, 1, h, w, dtype=torch.bool)
    field = torch.rand(b, 1, 8, 8, 8, generator=gen)
    return coords, probs, target, mask, field


TYPES2 = ("identity", "rot2_z")


@pytest.mark.parametrize("loss", ["coord", "spurious"])
def test_losses_refuse_integer_negative_and_empty_probabilities(loss):
    coords, probs, target, mask, field = _loss_inputs()

    def call(c, p, m=mask, types=TYPES2):
        if loss == "coord":
            return coord_loss(c, p, target[: c.shape[0]], m, types)
        return spurious_loss(c, p, field[: c.shape[0]], m, types=types)

    assert float(call(coords, probs)) >= 0
    with pytest.raises(TypeError, match="probs must be a floating tensor"):
        call(coords, (probs > 0.5).long())
    with pytest.raises(ValueError, match=r"probs must lie in \[0, 1"):
        call(coords, probs - 0.6)
    with pytest.raises(ValueError, match="zero objects"):
        call(coords[:0], probs[:0], mask[:0])
    with pytest.raises(TypeError, match="bare string"):
        call(coords[:, :1], probs[:, :1], types="identity")
    with pytest.raises(ValueError, match="must not repeat"):
        call(coords, probs, types=("identity", "identity"))


def test_closure_size_refuses_a_non_positive_n():
    for n in (0, -3):
        with pytest.raises(ValueError, match="must be >= 1"):
            closure_size("rot_cont_z", n)
    for n in (True, 2.5):
        with pytest.raises(TypeError, match="must be an int"):
            closure_size("rot_cont_z", n)
    assert closure_size("rot_cont_z", 3) == 3


def test_types_are_checked_as_a_list():
    assert check_types(["identity"]) == ("identity",)
    with pytest.raises(TypeError, match="bare string"):
        check_types("identity")
    with pytest.raises(TypeError, match="bare string"):
        ModelConfig(types="identity")
    with pytest.raises(ValueError, match="must not repeat"):
        ModelConfig(types=("rot2_z", "rot2_z"))
    with pytest.raises(ValueError, match="non-empty subset"):
        check_types(())


def _lift_inputs(b=1, k=2, g=1, c=3, h=4, w=4):
    gen = torch.Generator().manual_seed(0)
    return (torch.rand(b, k, g, 3, h, w, generator=gen) - 0.5, torch.ones(b, k, g, h, w),
            torch.rand(b, k, c, h, w, generator=gen), torch.ones(b, k, 1, h, w, dtype=torch.bool))


def test_lift_refuses_empty_batches_bad_probabilities_and_bare_types():
    coords, probs, feats, masks = _lift_inputs()
    v, w = lift(coords, probs, feats, masks, 8, types=("identity",))
    assert v.shape == (1, 2, 3, 8, 8, 8) and w.shape == (1, 2, 1, 8, 8, 8)
    for sl, what in ((slice(0, 0), "zero objects"),):
        with pytest.raises(ValueError, match=what):
            lift(coords[sl], probs[sl], feats[sl], masks[sl], 8, types=("identity",))
    with pytest.raises(ValueError, match="zero views"):
        lift(coords[:, :0], probs[:, :0], feats[:, :0], masks[:, :0], 8, types=("identity",))
    with pytest.raises(ValueError, match=r"probs must lie in \[0, 1"):
        lift(coords, -probs, feats, masks, 8, types=("identity",))
    with pytest.raises(TypeError, match="probs must be a floating tensor"):
        lift(coords, probs.long(), feats, masks, 8, types=("identity",))
    with pytest.raises(TypeError, match="bare string"):
        lift(coords, probs, feats, masks, 8, types="identity")


def test_splat_refuses_negative_and_non_finite_weights():
    gen = torch.Generator().manual_seed(0)
    pts, feats = torch.rand(1, 5, 3, generator=gen) - 0.5, torch.rand(1, 5, 2, generator=gen)
    weights = torch.rand(1, 5, generator=gen)
    splat_points(pts, feats, weights, 4)
    with pytest.raises(ValueError, match="weights must lie in >= 0"):
        splat_points(pts, feats, weights - 0.5, 4)
    with pytest.raises(ValueError, match="weights must lie in"):
        splat_points(pts, feats, weights * float("nan"), 4)
    with pytest.raises(TypeError, match="weights must be a floating tensor"):
        splat_points(pts, feats, weights.long(), 4)


def test_trusted_inputs_is_scoped_to_its_context_and_thread():
    """The value checks are skipped only inside trusted_inputs(), in the thread that entered
    it: another thread running at the same time still checks its inputs."""
    import threading

    from mva_tutorial.ops.input_checks import check_finite, trusted_inputs, value_checks_on

    seen = []
    bad = torch.tensor([float("nan")])
    with trusted_inputs():
        check_finite(bad, "x")  # skipped here
        t = threading.Thread(target=lambda: seen.append(value_checks_on()))
        t.start()
        t.join()
        with trusted_inputs(False):
            assert value_checks_on()
        assert not value_checks_on()
    assert seen == [True] and value_checks_on()
    with pytest.raises(ValueError, match="non-finite"):
        check_finite(bad, "x")
