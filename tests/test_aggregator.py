import json

import pytest
import torch
from _inputs import random_views

from mva_tutorial.models import ModelConfig, MultiViewAggregator, occupancy_loss
from mva_tutorial.ops.camera import intrinsics, sample_cameras
from mva_tutorial.ops.symmetry import TYPES


def cameras(b: int, v: int, size: int, seed: int = 0):
    """``K (b, v, 3, 3)``, ``cam2world (b, v, 4, 4)`` float64: the paper's random views."""
    c2w = torch.from_numpy(sample_cameras(b * v, seed)).reshape(b, v, 4, 4)
    return torch.from_numpy(intrinsics(size)).expand(b, v, 3, 3).clone(), c2w


@pytest.fixture(scope="module")
def model():
    torch.manual_seed(0)
    return MultiViewAggregator(ModelConfig.tiny()).eval()


def test_forward_shapes(model):
    c = model.config
    rgb, mask = random_views()
    out = model(rgb, mask)
    r, g = c.resolution, len(c.types)
    assert out["coords"].shape == (2, 3, g, 3, 32, 32)
    assert out["probs"].shape == (2, 3, g, 32, 32)
    assert out["feats"].shape == (2, 3, c.feat_channels, 32, 32)
    assert out["V_bar"].shape == (2, c.feat_channels, r, r, r)
    assert out["W_bar"].shape == (2, 1, r, r, r)
    assert out["volume"].shape == (2, c.volume_channels, r, r, r)
    assert out["occupancy_logits"].shape == (2, 1, r, r, r)
    assert out["W_bar"].sum() > 0  # the foreground landed in the grid
    K, c2w = cameras(2, 4, c.image_size)
    img = model.render(out["volume"], K.float(), c2w.float())
    assert img.shape == (2, 4, 3, 32, 32)
    det = model.render(out["volume"], K[:, 0].float(), c2w.float(), details=True)
    assert det["depth"].shape == (2, 4, 1, c.ray_grid, c.ray_grid)
    assert det["weights"].shape == (2, 4, c.depth_samples, c.ray_grid, c.ray_grid)


def test_predictions(model):
    rgb, mask = random_views()
    occ = model.predict_occupancy(rgb, mask)
    r = model.config.resolution
    assert occ.shape == (2, r, r, r) and not occ.requires_grad
    assert ((occ >= 0) & (occ <= 1)).all()
    vox = model.predict_voxels(rgb, mask)
    assert vox.dtype == torch.bool and torch.equal(vox, occ >= 0.5)
    K, c2w = cameras(2, 5, 32)
    views = model.synthesize(rgb, mask, K.float(), c2w.float())
    assert views.shape == (2, 5, 3, 32, 32) and not views.requires_grad


def test_view_order_does_not_matter(model):
    rgb, mask = random_views(k=4, seed=1)
    mask[:, 2, :, :5] = False  # views differ in their masks too
    out = model(rgb, mask)
    perm = torch.tensor([2, 0, 3, 1])
    out_p = model(rgb[:, perm], mask[:, perm])
    for key in ("V_bar", "W_bar", "volume", "occupancy_logits"):
        assert torch.allclose(out[key], out_p[key], atol=1e-5), key
    assert torch.allclose(out["coords"][:, perm], out_p["coords"], atol=1e-6)


@pytest.mark.parametrize("k", [1, 5])
def test_one_to_fiverandom_views(model, k):
    rgb, mask = random_views(b=1, k=k)
    out = model(rgb, mask)
    assert out["volume"].shape[0] == 1 and torch.isfinite(out["volume"]).all()


def test_zero_views_raise(model):
    rgb, mask = random_views(k=1)
    with pytest.raises(ValueError, match="zero views"):
        model(rgb[:, :0], mask[:, :0])


def test_empty_masks_and_views_are_refused_by_name(model):
    """An all-zero mask, or an all-zero view_mask row, would give an empty volume: an error
    that names the object and its views instead (issue: never a silent wrong answer)."""
    rgb, mask = random_views()
    empty = mask.clone()
    empty[1] = 0
    with pytest.raises(ValueError, match=r"object 1 of the batch has no foreground pixel in its "
                                         r"views \[0, 1, 2\]"):
        model(rgb, empty)
    with pytest.raises(ValueError, match="object 0 of the batch has no real view"):
        model(rgb, mask, view_mask=torch.tensor([[False] * 3, [True] * 3]))
    half = mask.clone()
    half[0, :2] = 0  # views 0 and 1 empty, view 2 real: a sound input
    model(rgb, half)
    with pytest.raises(ValueError, match=r"no foreground pixel in its views \[0, 1\]"):
        model(rgb, half, view_mask=torch.tensor([[True, True, False], [True] * 3]))
    with pytest.raises(TypeError, match=r"uint8.*rgb.float\(\) / 255"):
        model((rgb * 255).to(torch.uint8), mask)


def test_empty_masks_give_finite_output(model):
    """Inside the fast path's trusted inputs (no value checks) empty masks stay finite."""
    from mva_tutorial.training.fast_path import fast_step

    rgb, mask = random_views()
    with fast_step({"rgb": rgb, "mask": mask}):
        out = model(rgb, torch.zeros_like(mask))
    assert torch.equal(out["W_bar"], torch.zeros_like(out["W_bar"]))
    for key, v in out.items():
        assert torch.isfinite(v).all(), key
    K, c2w = cameras(2, 2, 32)
    assert torch.isfinite(model.render(out["volume"], K.float(), c2w.float())).all()


def test_an_object_with_no_valid_view_is_finite(model):
    from mva_tutorial.training.fast_path import fast_step

    rgb, mask = random_views()
    with fast_step({"rgb": rgb, "mask": mask}):
        out = model(rgb, mask, view_mask=torch.tensor([[False] * 3, [True] * 3]))
    assert torch.equal(out["V_bar"][0], torch.zeros_like(out["V_bar"][0]))
    assert all(torch.isfinite(v).all() for v in out.values())


def test_view_mask_ignores_paddingrandom_views(model):
    rgb, mask = random_views(b=2, k=3, seed=2)
    vm = torch.tensor([[True, True, False], [True, True, True]])
    out = model(rgb, mask, view_mask=vm)
    ref = model(rgb[:1, :2], mask[:1, :2])
    assert torch.allclose(out["volume"][:1], ref["volume"], atol=1e-5)
    ref1 = model(rgb[1:], mask[1:])
    assert torch.allclose(out["volume"][1:], ref1["volume"], atol=1e-5)


def test_float_and_bool_masks_agree(model):
    rgb, mask = random_views()
    a = model(rgb, mask)["occupancy_logits"]
    b = model(rgb, mask.float())["occupancy_logits"]
    assert torch.allclose(a, b, atol=1e-6)


def _task_loss(model, out):
    K, c2w = cameras(out["volume"].shape[0], 2, model.config.image_size)
    img = model.render(out["volume"], K.float(), c2w.float())
    target = torch.zeros(out["occupancy_logits"].shape[0], *out["occupancy_logits"].shape[2:])
    return occupancy_loss(out["occupancy_logits"], target > 0) + img.mean()


def test_gradients_reach_every_parameter_without_detach():
    torch.manual_seed(1)
    model = MultiViewAggregator(ModelConfig.tiny(detach_coords=False))
    out = model(*random_views(b=1, k=2))
    _task_loss(model, out).backward()  # task losses only: coords get gradients via the splat
    for name, p in model.named_parameters():
        assert p.grad is not None and torch.isfinite(p.grad).all(), name


def test_detached_coordinates_get_gradients_only_from_their_losses():
    torch.manual_seed(2)
    model = MultiViewAggregator(ModelConfig.tiny())  # detach_coords=True, the default
    out = model(*random_views(b=1, k=2))
    _task_loss(model, out).backward(retain_graph=True)
    detached = {"encoder.coord_head.weight", "encoder.coord_head.bias",
                "encoder.prob_head.weight", "encoder.prob_head.bias"}
    for name, p in model.named_parameters():
        if name in detached:
            assert p.grad is None, name
        else:
            assert p.grad is not None and torch.isfinite(p.grad).all(), name
    (out["coords"].sum() + (out["probs"] * torch.rand_like(out["probs"])).sum()).backward()
    for name, p in model.named_parameters():
        assert p.grad is not None and torch.isfinite(p.grad).all(), name


def test_config_round_trip_and_checkpoint():
    cfg = ModelConfig.tiny(types=("identity",), near=1.3)
    d = json.loads(json.dumps(cfg.to_dict()))
    assert ModelConfig.from_dict(d) == cfg
    assert ModelConfig().types == TYPES and ModelConfig().resolution == 32
    torch.manual_seed(3)
    model = MultiViewAggregator(cfg).eval()
    model.set_threshold(0.3)
    state = model.state_dict()
    assert float(state["threshold"]) == pytest.approx(0.3)
    assert cfg.threshold == 0.5  # the caller's config is not edited
    clone = MultiViewAggregator(ModelConfig.from_dict(json.loads(json.dumps(
        model.config.to_dict())))).eval()
    assert clone.config.threshold == pytest.approx(0.3)
    clone = MultiViewAggregator(cfg).eval()
    clone.load_state_dict(state)
    assert float(clone.threshold) == pytest.approx(0.3)
    assert clone.config.threshold == pytest.approx(0.3)  # follows the loaded buffer
    rgb, mask = random_views(b=1, k=2)
    assert torch.equal(model(rgb, mask)["occupancy_logits"], clone(rgb, mask)["occupancy_logits"])
    assert model(rgb, mask)["coords"].shape[2] == 1


def test_bad_configs_and_inputs_raise(model):
    with pytest.raises(ValueError, match="types"):
        ModelConfig(types=("mirror",))
    with pytest.raises(ValueError, match="near"):
        ModelConfig(near=3.0, far=2.0)
    with pytest.raises(ValueError, match="unknown"):
        ModelConfig.from_dict({"resolutoin": 8})
    with pytest.raises(ValueError, match="threshold"):
        model.set_threshold(1.5)
    rgb, mask = random_views()
    with pytest.raises(ValueError, match="mask"):
        model(rgb, mask[:, :2])
    with pytest.raises(ValueError, match="view_mask"):
        model(rgb, mask, view_mask=torch.ones(2, 2, dtype=torch.bool))
    with pytest.raises(TypeError):
        MultiViewAggregator({"resolution": 8})


def test_bad_masks_dtypes_and_empty_batches_are_named(model):
    """Masks must be bool or in [0, 1] (an 8-bit 0/255 mask would weigh pixels 255 times);
    rgb must lie in [0, 1] and match the weights' dtype; B = 0 and V = 0 are errors, not
    reshape tracebacks."""
    rgb, mask = random_views()
    with pytest.raises(ValueError, match=r"mask values must lie in \[0, 1\].*mask > 0"):
        model(rgb, mask.to(torch.uint8) * 255)
    with pytest.raises(ValueError, match=r"mask values must lie in \[0, 1\]"):
        model(rgb, -mask.float())
    with pytest.raises(ValueError, match="mask contains"):
        model(rgb, mask.float() * float("nan"))
    with pytest.raises(ValueError, match=r"rgb must lie in \[0, 1\].*divided by 255"):
        model(rgb * 255, mask)  # an 8-bit image converted to float but not scaled
    with pytest.raises(ValueError, match=r"rgb must lie in \[0, 1\].*mean/std"):
        model(rgb - 0.5, mask)
    ints = model(rgb, mask.to(torch.uint8))["occupancy_logits"]  # 0/1 integers are fine
    assert torch.equal(ints, model(rgb, mask)["occupancy_logits"])
    with pytest.raises(TypeError, match="torch.float64 but the model's weights are torch.float32"):
        model(rgb.double(), mask)
    with pytest.raises(ValueError, match="zero objects"):
        model(rgb[:0], mask[:0])
    out = model(rgb, mask)
    K, c2w = cameras(2, 2, 32)
    with pytest.raises(ValueError, match="zero cameras"):
        model.render(out["volume"], K[:, :0], c2w[:, :0])
    with pytest.raises(ValueError, match="volume contains"):
        model.render(out["volume"] * float("nan"), K, c2w)
    # cameras as numpy arrays, as camera.intrinsics() returns them, are accepted
    views = model.render(out["volume"], K.numpy(), c2w.numpy())
    assert torch.allclose(views, model.render(out["volume"], K, c2w))
