import matplotlib

matplotlib.use("Agg")

import pytest  # noqa: E402
import torch  # noqa: E402

from mva_tutorial.evaluation.analysis import (
    axis_errors,
    plot_single_view_lifts,
    plot_sym_pred,
    plot_type_maps,
    predict_types,
    single_view_lift,
    type_costs,
    type_shares,
)
from mva_tutorial.models.methods import build_model  # noqa: E402
from mva_tutorial.ops.symmetry import min_closure_distance  # noqa: E402


def test_type_maps():
    model = build_model("ours", "tiny")
    mask = torch.zeros(2, 1, 32, 32, dtype=torch.bool)
    mask[:, :, 8:24, 8:24] = True
    item = {"rgb": torch.rand(2, 3, 32, 32), "mask": mask, "nocs": torch.rand(2, 3, 32, 32),
            "category": "chair", "symmetry": "reflect_y"}
    pred = predict_types(model, item["rgb"], item["mask"])
    assert pred["probs"].shape == (2, 5, 32, 32) and pred["best_coords"].shape == (2, 3, 32, 32)
    assert (pred["best"][~mask[:, 0]] == -1).all() and (pred["best"][mask[:, 0]] >= 0).all()
    # best_coords is the coordinate of the argmax type
    g = pred["best"][0, 10, 10]
    assert torch.equal(pred["best_coords"][0, :, 10, 10], pred["coords"][0, g, :, 10, 10])
    fig, _ = plot_type_maps(model, item)
    assert len(fig.axes) == 1 + 5 + 2


def test_type_shares_sum_to_one_per_category():
    model = build_model("ours", "tiny")
    mask = torch.zeros(3, 1, 32, 32, dtype=torch.bool)
    mask[:, :, 8:24, 8:24] = True
    items = [{"rgb": torch.rand(3, 3, 32, 32), "mask": mask, "category": c}
             for c in ("chair", "chair", "lamp")]
    shares = type_shares(model, items, n_views=2)
    assert set(shares) == {"chair", "lamp", "mean"}
    for row in shares.values():
        assert list(row) == list(model.config.types) and abs(sum(row.values()) - 1) < 1e-5
    empty = [{"rgb": torch.rand(1, 3, 32, 32), "mask": torch.zeros(1, 1, 32, 32, dtype=torch.bool),
              "category": "chair"}]
    with pytest.raises(ValueError, match="no foreground"):
        type_shares(model, empty)
    for item, sym in zip(items, ("reflect_y", "rot4_z", "reflect_y")):
        item["symmetry"] = sym
    by_sym = type_shares(model, items, n_views=2, by="symmetry")
    assert set(by_sym) == {"reflect_y", "rot4_z", "mean"}
    # the lamp and one chair are reflect_y: their group is the mean of those two objects
    one = [type_shares(model, [it], n_views=2)[it["category"]] for it in items]
    for t in model.config.types:
        assert abs(by_sym["reflect_y"][t] - (one[0][t] + one[2][t]) / 2) < 1e-5
    with pytest.raises(ValueError, match="by must be"):
        type_shares(model, items, by="split")


def test_type_costs_match_the_per_type_losses():
    model = build_model("ours", "tiny")
    mask = torch.zeros(2, 1, 32, 32, dtype=torch.bool)
    mask[:, :, 8:24, 10:20] = True
    field = torch.rand(1, 8, 8, 8)
    items = [{"rgb": torch.rand(2, 3, 32, 32), "mask": mask, "nocs": torch.rand(2, 3, 32, 32),
              "distance_field": field, "symmetry": s} for s in ("reflect_y", "reflect_y", "rot4_z")]
    costs = type_costs(model, items, n_views=2)
    assert set(costs) == {"reflect_y", "rot4_z"} and costs["reflect_y"]["objects"] == 2
    row = costs["rot4_z"]
    assert list(row["coord"]) == list(model.config.types)
    assert abs(sum(row["prob"].values()) - 1) < 1e-5
    # coord of one type = the plain mean over the foreground of min_closure_distance
    pred = predict_types(model, items[2]["rgb"], mask)
    fg = mask[:, 0]
    for g, t in enumerate(model.config.types):
        c = pred["coords"][:, g].permute(0, 2, 3, 1)[fg]  # (n, 3)
        tgt = items[2]["nocs"].permute(0, 2, 3, 1)[fg] - 0.5
        expected = float(min_closure_distance(c, tgt, t).mean())
        assert abs(row["coord"][t] - expected) < 1e-5, t
        assert row["spurious"][t] >= 0
    with pytest.raises(ValueError, match="no foreground"):
        type_costs(model, [dict(items[0], mask=torch.zeros_like(mask))])


def test_axis_errors_fold_the_closure_and_compare_with_zero():
    model = build_model("ours", "tiny")
    mask = torch.zeros(2, 1, 32, 32, dtype=torch.bool)
    mask[:, :, 8:24, 10:20] = True
    items = [{"rgb": torch.rand(2, 3, 32, 32), "mask": mask, "nocs": torch.rand(2, 3, 32, 32),
              "category": c} for c in ("car", "car", "lamp")]
    out = axis_errors(model, items, "reflect_y", n_views=2)
    assert set(out) == {"car", "lamp"} and out["car"]["objects"] == 2
    # the per-axis errors, folded over the closure, reproduce L_c's min distance bounds
    pred = predict_types(model, items[2]["rgb"], mask)["coords"][:, 1]  # reflect_y is type 1
    fg = mask[:, 0]
    c, t = pred.permute(0, 2, 3, 1)[fg], items[2]["nocs"].permute(0, 2, 3, 1)[fg] - 0.5
    assert out["lamp"]["zero"] == pytest.approx(t.abs().mean(0).tolist(), abs=1e-6)
    folded_x = (c - t).abs()[:, 0]  # reflect_y leaves x alone
    assert out["lamp"]["error"][0] == pytest.approx(float(folded_x.mean()), abs=1e-6)
    # the y error is never worse than without the fold
    assert out["lamp"]["error"][1] <= float((c - t)[:, 1].abs().mean()) + 1e-6
    with pytest.raises(ValueError, match="sym"):
        axis_errors(model, items, "rot3_z")
    with pytest.raises(ValueError, match="no foreground"):
        axis_errors(model, [dict(items[0], mask=torch.zeros_like(mask))], "identity")


def _item(k=4, size=32):
    torch.manual_seed(0)
    mask = torch.zeros(k, 1, size, size, dtype=torch.bool)
    mask[:, :, 8:24, 10:22] = True
    return {"rgb": torch.rand(k, 3, size, size), "mask": mask,
            "nocs": torch.rand(k, 3, size, size), "category": "table", "symmetry": "rot4_z"}


def test_sym_pred_has_a_coordinate_and_a_probability_map_per_type_and_view():
    model = build_model("ours", "tiny")
    fig, pred = plot_sym_pred(model, _item(), n_views=4)
    assert len(fig.axes) == 4 * (2 + 2 * 5)
    assert pred["coords"].shape == (4, 5, 3, 32, 32)
    with pytest.raises(ValueError, match="views must be >= 1"):
        plot_sym_pred(model, _item(), n_views=0)


@pytest.mark.parametrize("method", ["ours", "ours_nosym", "dnp"])
def test_single_view_lift_is_the_most_probable_coordinate_and_its_closure(method):
    torch.manual_seed(0)
    model = build_model(method, "tiny").eval()
    item = _item(k=1)
    lift = single_view_lift(model, item["rgb"][0], item["mask"][0], item["nocs"][0], n=8)
    n = int(item["mask"].sum())
    assert lift["points"].shape == (n, 3) and lift["type"].shape == (n,)
    out = model(item["rgb"][None, :1], item["mask"][None, :1])
    g = out["probs"][0, 0].argmax(0)[8, 10]
    first = lift["points"][0]  # the first foreground pixel in row-major order is (8, 10)
    assert torch.allclose(first, out["coords"][0, 0, g, :, 8, 10])
    truth = item["nocs"][0].permute(1, 2, 0)[item["mask"][0, 0]] - 0.5
    t = lift["types"][int(lift["type"][0])]
    want = min_closure_distance(lift["points"][:1], truth[:1], t)
    assert torch.allclose(lift["error"][:1], want, atol=1e-5)
    # every closure row is an image of the point under its type (identity: the point itself)
    assert torch.allclose(lift["closure"][:, 0], lift["points"], atol=1e-6)
    assert lift["closure"].shape[1] == (8 if "rot_cont_z" in lift["types"] else 1)


def test_single_view_lift_refuses_r2n2_and_the_figure_draws_every_model():
    item = _item(k=1)
    with pytest.raises(TypeError, match="lifts no pixels"):
        single_view_lift(build_model("r2n2", "tiny"), item["rgb"][0], item["mask"][0])
    models = {m: build_model(m, "tiny") for m in ("ours", "ours_nosym", "dnp")}
    fig = plot_single_view_lifts(models, item)
    assert len(fig.axes) == 2 + 3
    assert "closure error" in fig.axes[2].get_title()
