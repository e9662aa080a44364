import matplotlib

matplotlib.use("Agg")

import pytest  # noqa: E402
import torch  # noqa: E402

from mva_tutorial.data import MVADataset  # noqa: E402
from mva_tutorial.evaluation.type_report import (
    committed_costs,
    cont_share_by_radius,
    format_report,
    main,
    plot_type_rows,
    type_report,
)
from mva_tutorial.models.methods import build_model  # noqa: E402
from mva_tutorial.models.pretrained import save_checkpoint  # noqa: E402
from mva_tutorial.ops.grid import sample_distance_field  # noqa: E402
from mva_tutorial.ops.symmetry import closure, min_closure_distance  # noqa: E402
from mva_tutorial.training.run_config import TrainConfig  # noqa: E402


@pytest.fixture(scope="module")
def val_items():
    ds = MVADataset("val", 4, 0, config="tiny")
    return [ds[i] for i in range(len(ds))]


def _model(favour: str | None = None, seed: int = 0):
    """A tiny ours; ``favour``: its probability head biased so that P of that type is ~1."""
    torch.manual_seed(seed)
    model = build_model("ours", "tiny").eval()
    if favour is not None:
        head = model.encoder.prob_head
        with torch.no_grad():
            head.weight.zero_()
            head.bias.fill_(-20.0)
            head.bias[model.config.types.index(favour)] = 20.0
    return model


def _naive_costs(model, item, w_s, n=16):
    """Committed costs pixel by pixel: the mean over the foreground pixels of every view of the
    closure distance (L_c) and of the largest distance-field value on the closure (L_s)."""
    out = model.encoder(item["rgb"], item["mask"].float())
    fg = item["mask"][:, 0].bool()
    target = item["nocs"].permute(0, 2, 3, 1)[fg].double() - 0.5  # (N, 3)
    field = item["distance_field"][None].double()
    costs = []
    for g, t in enumerate(model.config.types):
        c = out["coords"][:, g].permute(0, 2, 3, 1)[fg].double()  # (N, 3)
        lc = torch.stack([min_closure_distance(c[i:i + 1], target[i:i + 1], t)[0]
                          for i in range(len(c))]).mean()
        pts = closure(c, t, n)  # (N, M, 3)
        d = sample_distance_field(field, pts.reshape(1, -1, 3)).reshape(pts.shape[:2])
        costs.append(float(lc + w_s * d.amax(1).mean()))
    return torch.tensor(costs, dtype=torch.float64)


def test_committed_costs_equal_a_pixel_by_pixel_reference(val_items):
    model, item = _model(), val_items[0]
    with torch.no_grad():
        r = committed_costs(model, item, n_views=4, spurious_weight=2.0)
        ref = _naive_costs(model, item, 2.0)
    assert r["cost"].shape == r["share"].shape == (5,)
    assert torch.allclose(r["cost"], ref, atol=1e-5), (r["cost"], ref)
    assert torch.allclose(r["cost"], r["coord"] + 2.0 * r["spurious"])
    assert abs(float(r["share"].sum()) - 1) < 1e-5


def test_a_model_committed_to_one_type_agrees_only_where_it_is_cheapest(val_items):
    """A head that puts all its probability on rot4_z: one distinct type, agreement exactly in
    the categories whose cheapest committed type is rot4_z, regret cost - min cost."""
    model = _model("rot4_z")
    report = type_report(model, val_items)
    assert report.distinct == 1
    assert {c["largest"] for c in report.categories.values()} == {"rot4_z"}
    assert report.agreement == sum(c["cheapest"] == "rot4_z" for c in report.categories.values())
    g = model.config.types.index("rot4_z")
    for item in val_items[:3]:
        r = committed_costs(model, item)
        expected = float(r["cost"][g] - r["cost"].min())
        assert report.regret[item["object_id"]] == pytest.approx(expected, abs=1e-6)
    assert report.mean_regret == pytest.approx(sum(report.regret.values()) / len(val_items))
    assert sum(c["objects"] for c in report.categories.values()) == len(val_items)
    text = format_report(report)
    assert "distinct 1" in text and f"agreement {report.agreement} of" in text


def test_a_model_on_each_objects_cheapest_type_has_no_regret(val_items):
    """Regret is 0 exactly when each object's share is all on its own cheapest type: the
    report of a committed head counts its cheapest objects with regret 0."""
    for sym in ("identity", "rot_cont_z"):
        model = _model(sym)
        report = type_report(model, val_items)
        g = model.config.types.index(sym)
        for item in val_items:
            r = committed_costs(model, item)
            zero = report.regret[item["object_id"]] < 1e-6
            assert zero == (int(r["cost"].argmin()) == g)


def test_an_empty_object_is_refused(val_items):
    item = dict(val_items[0], mask=torch.zeros_like(val_items[0]["mask"]))
    with pytest.raises(ValueError, match="no foreground pixel"):
        committed_costs(_model(), item)


def test_the_command_audits_a_checkpoint_and_refuses_a_baseline(tmp_path, capsys):
    model = _model("reflect_y")
    cfg = TrainConfig.from_preset("tiny", weights=dict(coord=1.0, spurious=3.0, vol=1.0,
                                                       view=1.0))
    save_checkpoint(model, tmp_path / "ours.pt", "ours", 1, train_config=cfg)
    assert main(["types", str(tmp_path / "ours.pt")]) == 0
    out = capsys.readouterr().out
    assert "L_c + 3 L_s" in out and "distinct 1" in out and "(13 objects)" in out
    torch.manual_seed(0)
    save_checkpoint(build_model("r2n2", "tiny"), tmp_path / "r2n2.pt", "r2n2", 1,
                    train_config=TrainConfig.from_preset("tiny", method="r2n2"))
    assert main(["types", str(tmp_path / "r2n2.pt")]) == 2
    assert "predicts no symmetry types" in capsys.readouterr().err
    assert main(["types", str(tmp_path / "missing.pt")]) == 2


def test_the_per_type_figure_has_one_row_a_type(val_items):
    model = _model()
    fig, shares = plot_type_rows(model, val_items[0], n_views=4)
    assert len(fig.axes) == (1 + 5) * 8
    assert list(shares) == list(model.config.types) and abs(sum(shares.values()) - 1) < 1e-5
    with pytest.raises(ValueError, match="views must be >= 1"):
        plot_type_rows(model, val_items[0], n_views=0)


def test_the_continuous_share_by_radius_counts_every_foreground_pixel(val_items):
    model = _model()
    r = cont_share_by_radius(model, val_items[:4], bins=6)
    assert len(r["radius"]) == len(r["share"]) == len(r["pixels"]) == 6
    assert sum(r["pixels"]) == sum(int(it["mask"][:4].sum()) for it in val_items[:4])
    assert all(0 <= s <= 1 for s, n in zip(r["share"], r["pixels"]) if n)
    ones = cont_share_by_radius(_model("rot_cont_z"), val_items[:2], bins=6)
    assert all(s > 0.999 for s, n in zip(ones["share"], ones["pixels"]) if n)
    with pytest.raises(ValueError, match="sym must be one of"):
        cont_share_by_radius(build_model("ours_nosym", "tiny"), val_items[:1])
