"""Tests for what every method's model shares (models/base.py): the interface of the two
baselines of the paper's section 4 (DnP, models/dnp.py, and 3D-R2N2, models/r2n2.py), the one
config validator of every model config, the method registry, the training losses and the
checkpoints. The baselines' own parts: test_dnp.py, test_r2n2.py."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
import torch
from _inputs import random_views

from mva_tutorial.models import ModelConfig, pretrained
from mva_tutorial.models.dnp import DnPConfig, depth_loss, pose_loss
from mva_tutorial.models.methods import (
    METHODS,
    build_model,
    loss_weights,
    model_config,
    training_loss,
    warmup_loss,
)
from mva_tutorial.models.r2n2 import R2N2Config, R2N2Model
from mva_tutorial.ops import camera as C

BASELINES = ("dnp", "r2n2")


def _cameras(b, v, size, seed=0):
    c2w = torch.tensor(C.sample_cameras(b * v, seed), dtype=torch.float32).reshape(b, v, 4, 4)
    return torch.tensor(C.intrinsics(size), dtype=torch.float32).expand(b, 3, 3), c2w


def _batch(b=2, k=3, v=2, size=32, r=16, seed=0):
    g = torch.Generator().manual_seed(seed)
    rgb, mask = random_views(b, k, size, seed)
    K, c2w = _cameras(b, k, size, seed)
    _, novel = _cameras(b, v, size, seed + 1)
    return {"rgb": rgb, "mask": mask, "K": K, "cam2world": c2w,
            "depth": 2 + 0.2 * torch.rand(b, k, 1, size, size, generator=g) * mask,
            "occupancy": torch.rand(b, r, r, r, generator=g) > 0.8,
            "novel_cam2world": novel, "novel_rgb": torch.rand(b, v, 3, size, size, generator=g)}


@pytest.fixture(scope="module", params=BASELINES)
def method(request):
    return request.param


@pytest.fixture(scope="module")
def models():
    torch.manual_seed(0)
    return {m: build_model(m, "tiny").eval() for m in BASELINES}


# ----------------------------------------------------------------------------- interface


def test_forward_shapes_and_interface(models, method):
    model = models[method]
    c = model.config
    rgb, mask = random_views()
    out = model(rgb, mask)
    r = c.resolution
    assert out["volume"].shape == (2, c.volume_channels, r, r, r)
    assert out["occupancy_logits"].shape == (2, 1, r, r, r)
    if method == "dnp":
        assert out["depth"].shape == (2, 3, 1, 32, 32) and out["pose"].shape == (2, 3, 6)
        assert out["cam2world"].shape == (2, 3, 4, 4)
        assert out["coords"].shape == (2, 3, 1, 3, 32, 32) and out["W_bar"].sum() > 0
        assert ((out["depth"] > 2 - c.depth_range) & (out["depth"] < 2 + c.depth_range)).all()
    else:
        s = c.state_grid
        assert out["states"].shape == (2, 3, c.state_channels, s, s, s)
        assert torch.equal(out["states"][:, -1], out["state"])
    K, c2w = _cameras(2, 4, c.image_size)
    assert model.render(out["volume"], K, c2w).shape == (2, 4, 3, 32, 32)
    det = model.render(out["volume"], K, c2w, details=True)
    assert det["depth"].shape == (2, 4, 1, c.ray_grid, c.ray_grid)
    occ = model.predict_occupancy(rgb, mask)
    assert occ.shape == (2, r, r, r) and not occ.requires_grad
    assert torch.equal(model.predict_voxels(rgb, mask), occ >= 0.5)
    views = model.synthesize(rgb, mask, K, c2w)
    assert views.shape == (2, 4, 3, 32, 32) and not views.requires_grad


def test_config_round_trip_and_threshold(method):
    spec = METHODS[method]
    c = spec.config_class.tiny()
    assert spec.config_class.from_dict(c.to_dict()) == c
    with pytest.raises(ValueError, match="unknown"):
        spec.config_class.from_dict({**c.to_dict(), "colour": 1})
    model = spec.model_class(c)
    model.set_threshold(0.3)
    assert c.threshold == 0.5, "set_threshold must not edit the caller's config"
    other = spec.model_class(c)
    other.load_state_dict(model.state_dict())
    assert other.config.threshold == pytest.approx(0.3) == float(other.threshold)
    with pytest.raises(ValueError, match="threshold"):
        model.set_threshold(1.5)
    with pytest.raises(TypeError, match="config must be"):
        spec.model_class(object())


def test_config_errors():
    with pytest.raises(ValueError, match="state_grid"):
        R2N2Config(resolution=32, decoder_widths=(16, 8))
    with pytest.raises(ValueError, match="resolution must be >= 1"):
        DnPConfig(resolution=0)
    with pytest.raises(ValueError, match="near < far"):
        R2N2Config.tiny(near=3.0)
    with pytest.raises(ValueError, match="non-empty"):
        DnPConfig(pose_widths=())


@pytest.mark.parametrize("config_class", [ModelConfig, DnPConfig, R2N2Config])
def test_every_config_refuses_bools_and_zero_widths(config_class):
    """One validator (ConfigIO.check_fields) for every model config: a bool is not a count and
    a zero width or size is refused, with the field named."""
    widths = "encoder_widths" if config_class is R2N2Config else "unet3d_widths"
    with pytest.raises(TypeError, match="resolution must be an int, got bool"):
        config_class(resolution=True)
    with pytest.raises(ValueError, match="image_size must be >= 1"):
        config_class(image_size=0)
    with pytest.raises(ValueError, match=rf"{widths}\[1\] must be >= 1"):
        config_class(**{widths: (8, 0)})
    with pytest.raises(TypeError, match=rf"{widths}\[0\] must be an int"):
        config_class(**{widths: (True, 8)})
    with pytest.raises(ValueError, match="non-empty"):
        config_class(**{widths: ()})
    c = config_class.tiny()
    assert all(isinstance(v, tuple) for v in (getattr(c, f) for f in c.tuple_fields))
    assert config_class.from_dict(c.to_dict()) == c  # lists from JSON become tuples again


@pytest.mark.parametrize("k", [1, 2, 5])
def test_any_number_ofrandom_views(models, method, k):
    rgb, mask = random_views(b=1, k=k)
    out = models[method](rgb, mask)
    assert out["volume"].shape[0] == 1 and torch.isfinite(out["volume"]).all()


def test_zero_views_and_bad_input(models, method):
    rgb, mask = random_views(k=1)
    with pytest.raises(ValueError, match="zero views"):
        models[method](rgb[:, :0], mask[:, :0])
    with pytest.raises(ValueError, match="mask"):
        models[method](rgb, mask[..., :5])
    with pytest.raises(ValueError, match="non-finite"):
        models[method](rgb * float("nan"), mask)


# ----------------------------------------------------------------------------- training


def test_gradient_reaches_all_parameters(method):
    torch.manual_seed(0)
    model = build_model(method, "tiny")
    terms = training_loss(method, model)(_batch())
    assert set(terms) == set(METHODS[method].weights)
    sum(terms.values()).backward()
    missing = [n for n, p in model.named_parameters()
               if p.grad is None or not p.grad.abs().sum() > 0]
    assert not missing, missing


@pytest.mark.parametrize("name", ["ours", "ours_nosym", "ours_cont"])
def test_gradient_reaches_every_parameter_of_ours(name):
    """The joint loss of ours reaches every parameter with a non-zero gradient (the encoder's
    coordinate and probability heads through L_c and L_s, since the splat is detached), except
    ours_nosym's probability head: with one type P = 1 and nothing depends on it."""
    torch.manual_seed(0)
    model = build_model(name, "tiny")
    batch = _batch(size=32, r=16)
    g = torch.Generator().manual_seed(1)
    batch["nocs"] = torch.rand(2, 3, 3, 32, 32, generator=g)
    batch["distance_field"] = torch.rand(2, 1, 16, 16, 16, generator=g)
    terms = training_loss(name, model)(batch)
    sum(terms.values()).backward()
    missing = {n for n, p in model.named_parameters()
               if p.grad is None or not p.grad.abs().sum() > 0}
    expected = ({n for n, _ in model.named_parameters() if "prob_head" in n}
                if name in ("ours_nosym", "ours_cont") else set())
    assert missing == expected


@pytest.mark.parametrize("name", ["ours", "ours_nosym", "ours_cont", "dnp", "r2n2"])
def test_training_loss_terms_equal_their_definitions_per_view(name):
    """Every term of each method's training loss, recomputed here view by view from the model's
    outputs: L_c / L_s on each view with its own object's NOCS (centred) and distance field,
    depth and pose on each view, L_vol as a plain BCE, L_vs as the L1 of each object's renders.
    A wiring mistake (the field repeated in the wrong order, NOCS not centred) changes them."""
    import torch.nn.functional as F

    from mva_tutorial.ops.symmetry import coord_loss, spurious_loss

    torch.manual_seed(0)
    model = build_model(name, "tiny").eval()
    batch = _batch(size=32, r=16)
    g = torch.Generator().manual_seed(2)
    batch["nocs"] = torch.rand(2, 3, 3, 32, 32, generator=g)
    batch["distance_field"] = torch.rand(2, 1, 16, 16, 16, generator=g)
    with torch.no_grad():
        terms = training_loss(name, model)(batch)
        out = model(batch["rgb"], batch["mask"], **({"K": batch["K"]} if name == "dnp" else {}))
        want = {"vol": F.binary_cross_entropy_with_logits(
            out["occupancy_logits"][:, 0], batch["occupancy"].float())}
        want["view"] = torch.stack([
            (model.render(out["volume"][b:b + 1], batch["K"][b:b + 1],
                          batch["novel_cam2world"][b:b + 1]) - batch["novel_rgb"][b:b + 1]).abs()
            for b in range(2)]).mean()
        views = [(b, k) for b in range(2) for k in range(3)]
        if name.startswith("ours"):
            c, types = model.config, model.config.types
            coords = torch.stack([out["coords"][b, k] for b, k in views])
            probs = torch.stack([out["probs"][b, k] for b, k in views])
            mask = torch.stack([batch["mask"][b, k] for b, k in views])
            target = torch.stack([batch["nocs"][b, k] - 0.5 for b, k in views])
            field = torch.stack([batch["distance_field"][b] for b, k in views])
            want["coord"] = coord_loss(coords, probs, target, mask, types=types,
                                       min_coord_weight=1 / len(types))
            want["spurious"] = spurious_loss(coords, probs, field, mask, n=c.n_cont, types=types)
        if name == "dnp":
            want["depth"] = depth_loss(out["depth"], batch["depth"], batch["mask"])
            want["pose"] = pose_loss(out["pose"], batch["cam2world"], model.config.distance)
    assert set(terms) == set(want)
    for k in want:
        torch.testing.assert_close(terms[k], want[k], rtol=1e-5, atol=1e-6, msg=k)


@pytest.mark.parametrize("name", ["ours", "ours_nosym", "ours_cont", "dnp", "r2n2"])
def test_warmup_trains_the_per_pixel_networks_on_their_own_terms(name):
    """The warm-up stage: the per-pixel terms of the joint loss, from the per-pixel networks
    alone (the same values as in the joint loss), and gradients reach nothing else."""
    torch.manual_seed(0)
    model = build_model(name, "tiny")
    warm = warmup_loss(name, model)
    if name == "r2n2":  # no per-pixel supervision, no warm-up
        assert warm is None
        return
    batch = _batch(size=32, r=16)
    g = torch.Generator().manual_seed(1)
    batch["nocs"] = torch.rand(2, 3, 3, 32, 32, generator=g)
    batch["distance_field"] = torch.rand(2, 1, 16, 16, 16, generator=g)
    terms = warm(batch)
    per_pixel = {"coord", "spurious"} if name.startswith("ours") else {"depth", "pose"}
    assert set(terms) == per_pixel
    joint = training_loss(name, model)(batch)
    for k in per_pixel:
        assert torch.allclose(terms[k], joint[k], atol=1e-6), k
    model.zero_grad(set_to_none=True)
    sum(terms.values()).backward()
    reached = {n for n, p in model.named_parameters()
               if p.grad is not None and p.grad.abs().sum() > 0}
    nets = ("encoder.",) if name.startswith("ours") else ("depth_net.", "pose_net.")
    unused = (("feat_head", "prob_head") if name in ("ours_nosym", "ours_cont")
              else ("feat_head",))  # G = 1: P = 1
    expected = {n for n, _ in model.named_parameters()
                if n.startswith(nets) and not any(u in n for u in unused)}
    assert reached == expected


def test_registry_and_weights():
    assert set(METHODS) == {"ours", "ours_nosym", "ours_cont", "dnp", "r2n2"}
    assert model_config("ours_nosym", "tiny").types == ("identity",)
    assert model_config("ours_cont", "tiny").types == ("rot_cont_z",)
    assert isinstance(build_model("r2n2", "tiny"), R2N2Model)
    assert loss_weights("r2n2") == {"vol": 1.0, "view": 1.0}
    with pytest.raises(ValueError, match="exactly its loss terms"):
        loss_weights("dnp", {"vol": 1.0, "view": 1.0})
    with pytest.raises(ValueError, match="unknown method"):
        build_model("nerf")
    with pytest.raises(ValueError, match="size"):
        build_model("dnp", "huge")


@pytest.fixture(scope="module")
def trained(tmp_path_factory):
    from mva_tutorial.training.run_config import TrainConfig
    from mva_tutorial.training.train import train

    out = tmp_path_factory.mktemp("baselines")
    ckpts = {}
    for m in BASELINES:
        cfg = TrainConfig(method=m, config="tiny", steps=2, batch_size=2, val_every=2,
                          val_objects=2)
        ckpts[m] = train(cfg, out)
    return out, ckpts


def test_training_writes_loadable_checkpoints(trained, method):
    import json

    out, ckpts = trained
    model, meta = pretrained.load_checkpoint(ckpts[method])
    assert meta["method"] == method and meta["step"] == 2
    assert meta["model_class"] == type(model).__name__ == METHODS[method].model_class.__name__
    assert meta["train_config"]["weights"] == METHODS[method].weights
    saved = METHODS[method].config_class.from_dict(meta["model_config"])
    assert model.config == dataclasses.replace(saved, threshold=model.config.threshold)
    assert not model.training and 0 < float(model.threshold) < 1
    log = [json.loads(line) for line in (out / f"{method}_log.jsonl").read_text().splitlines()]
    steps = [r for r in log if "loss" in r]
    assert steps and all(set(r) >= set(METHODS[method].weights) for r in steps)
    rgb, mask = random_views(k=2)
    assert model.predict_voxels(rgb, mask).shape == (2, 16, 16, 16)


def test_evaluate_treats_baselines_alike(trained, method):
    from mva_tutorial.data import MVADataset
    from mva_tutorial.evaluation import evaluate_model

    model, _ = pretrained.load_checkpoint(trained[1][method])
    res = evaluate_model(model, MVADataset("val", 2, 2, config="tiny"), limit=2)
    assert len(res["iou"]) == 2 and all(np.isfinite(res["psnr"]))


def test_checkpoint_of_another_class_is_refused(trained, tmp_path):
    state = torch.load(trained[1]["dnp"], weights_only=True)
    swapped = dict(state, method="r2n2")
    swapped["sha256"] = pretrained.checkpoint_digest(swapped)  # sealed: the class check speaks
    torch.save(swapped, tmp_path / "swapped.pt")
    with pytest.raises(ValueError, match="holds a DepthPoseModel"):
        pretrained.load_checkpoint(tmp_path / "swapped.pt")


def test_no_detach_is_refused_for_r2n2():
    from mva_tutorial.training.run_config import TrainConfig
    from mva_tutorial.training.train import train

    with pytest.raises(ValueError, match="no-detach"):
        train(TrainConfig(method="r2n2", config="tiny", detach_coords=False), "/tmp/never")


def test_load_pretrained_knows_the_four_names(monkeypatch, tmp_path):
    monkeypatch.setattr(pretrained, "checkpoint_dir", lambda: tmp_path)
    for name in METHODS:
        with pytest.raises(FileNotFoundError, match=f"--method {name} --config reduced"):
            pretrained.load_pretrained(name)
        pretrained.save_checkpoint(build_model(name, "tiny"), tmp_path / f"{name}.pt",
                                   method=name, step=0)
        model = pretrained.load_pretrained(name)
        assert isinstance(model, METHODS[name].model_class) and not model.training
    with pytest.raises(ValueError, match="choose one of"):
        pretrained.load_pretrained("nerf")
