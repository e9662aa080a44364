import pytest
import torch

from mva_tutorial.evaluation import ceiling
from mva_tutorial.models.methods import build_model
from mva_tutorial.training import live_training as ex


def _item(r=16, h=32, seed=0):
    g = torch.Generator().manual_seed(seed)
    nocs = torch.zeros(3, 3, h, h)
    mask = torch.zeros(3, 1, h, h, dtype=torch.bool)
    mask[:, :, 8:24, 8:24] = True
    nocs[:, :, 8:24, 8:24] = 0.3 + 0.4 * torch.rand(3, 3, 16, 16, generator=g)
    occ = torch.zeros(r, r, r, dtype=torch.bool)
    occ[5:11, 5:11, 5:11] = True
    return {"nocs": nocs, "rgb": torch.rand(3, 3, h, h, generator=g), "mask": mask,
            "occupancy": occ, "symmetry": "identity"}


def test_noise_free_lifting_is_notebook_05s():
    items = [_item(seed=0), _item(seed=1)]
    ours = ceiling.noisy_ground_truth_volumes(items, 0.0, n_views=2)
    ref = ex.ground_truth_volumes(items, n_views=2)
    assert torch.allclose(ours["inputs"], ref["inputs"], atol=1e-6)
    assert ours["coord_error"] == 0.0
    assert torch.equal(ours["occupancy"], ref["occupancy"])


def test_noise_sets_the_coordinate_error():
    items = [_item(seed=0)]
    noisy = ceiling.noisy_ground_truth_volumes(items, 0.05, n_views=3)
    # E||n|| of a 3-d Gaussian is sd * sqrt(8 / pi), about 1.6 sd (a little less after clamping)
    assert 0.06 < noisy["coord_error"] < 0.09
    assert not torch.allclose(noisy["inputs"],
                              ceiling.noisy_ground_truth_volumes(items, 0.0)["inputs"])
    with pytest.raises(ValueError, match="noise"):
        ceiling.noisy_ground_truth_volumes(items, -0.1)
    with pytest.raises(ValueError, match="empty"):
        ceiling.noisy_ground_truth_volumes([], 0.1)


def test_model_volumes_match_the_model_and_force_a_type():
    torch.manual_seed(0)
    model = build_model("ours", "tiny")
    items = [_item(seed=0), _item(seed=1), _item(seed=2)]
    vols = ceiling.model_volumes(model, items, n_views=2, batch_size=2)
    want = []
    for chunk in (items[:2], items[2:]):  # the same batches as model_volumes (bit-identical)
        rgb = torch.stack([it["rgb"][:2] for it in chunk])
        mask = torch.stack([it["mask"][:2] for it in chunk]).float()
        with torch.no_grad():
            out = model(rgb, mask)
        want.append(torch.cat([out["V_bar"], torch.log1p(out["W_bar"])], 1))
    want = torch.cat(want)
    assert vols["inputs"].shape == (3, model.config.feat_channels + 1, 16, 16, 16)
    # Two forward passes of this freshly initialised model are not bit-identical from run to run
    # (about 3e-5 in the coordinates, so a cell's splat weight moves by up to ~0.2 %), and
    # V_bar = V / W divides that by W where only a tail of a weight lands (W ~ 1e-5). So
    # compare the weighted features V_bar * W_bar and the weights, with a tolerance relative to
    # their size; wrong batching or views would be off by O(1).
    def weighted(x):
        w = torch.expm1(x[:, -1:])
        return torch.cat([x[:, :-1] * w, w], 1)

    assert torch.allclose(weighted(vols["inputs"]), weighted(want), rtol=1e-2, atol=1e-3)
    forced = ceiling.model_volumes(model, items, n_views=2, force_type="rot_cont_z")
    assert forced["inputs"].shape == vols["inputs"].shape
    assert not torch.allclose(forced["inputs"], vols["inputs"])
    with pytest.raises(ValueError, match="force_type"):
        ceiling.model_volumes(model, items, force_type="rot3_z")


def test_fit_refiner_learns_and_reports_every_threshold():
    items = [_item(seed=s) for s in range(4)]
    vols = ceiling.noisy_ground_truth_volumes(items, 0.0)
    refiner, hist = ceiling.fit_refiner(vols["inputs"], vols["occupancy"], steps=40,
                                        val=(vols["inputs"], vols["occupancy"]), eval_every=20,
                                        widths=(8, 16), channels=8, lr=3e-3)
    assert [h["step"] for h in hist] == [20, 40]
    assert set(hist[-1]["iou"]) == set(ceiling.THRESHOLDS)
    # a constant all-empty guess scores 0; a learned cube is much better than that
    assert max(hist[-1]["iou"].values()) > 0.3
    with pytest.raises(ValueError, match="occupancy"):
        ceiling.fit_refiner(vols["inputs"], vols["occupancy"][:2], steps=1)


def test_closure_lifting_symmetrises_the_ground_truth():
    items = [_item(seed=0), _item(seed=1)]
    plain = ceiling.closure_ground_truth_volumes(items, "identity", n_views=2)
    ref = ceiling.noisy_ground_truth_volumes(items, 0.0, n_views=2)
    assert torch.allclose(plain["inputs"], ref["inputs"], atol=1e-6)
    klein = ceiling.closure_ground_truth_volumes(items, "reflect_xy", n_views=2)["inputs"]
    assert klein.shape == (2, 4, 16, 16, 16)
    for dims in ((2,), (3,), (2, 3)):  # mirror x, mirror y, both: the same volume
        assert torch.allclose(klein.flip(dims), klein, atol=1e-5)
    assert not torch.allclose(plain["inputs"].flip((2,)), plain["inputs"], atol=1e-3)
    circle = ceiling.closure_ground_truth_volumes(items, "rot_cont_z", n_views=2)["inputs"]
    assert torch.allclose(torch.rot90(circle, 1, (2, 3)), circle, atol=1e-5)  # 16 samples
    with pytest.raises(ValueError, match="unknown symmetry type"):
        ceiling.closure_ground_truth_volumes(items, "spin")


def test_cli_only_must_match_a_row():
    with pytest.raises(SystemExit):
        ceiling.main(["--only", "no such row"])


def test_cli_checkpoint_must_exist(tmp_path):
    with pytest.raises(FileNotFoundError, match="no checkpoint"):
        ceiling.main(["--checkpoint", str(tmp_path / "missing.pt"), "--only", "closure"])
