"""Tests for the method-comparison widget of notebook 08 (mva_tutorial.viz.widgets)."""

from __future__ import annotations

import ipywidgets as widgets
import matplotlib.pyplot as plt
import numpy as np
import pytest
import torch

from mva_tutorial.data import MVADataset
from mva_tutorial.models.methods import build_model
from mva_tutorial.ops.metrics import iou
from mva_tutorial.viz import widgets as W


@pytest.fixture(scope="module")
def item():
    return MVADataset("test", n_views=5, n_novel=2, config="tiny")[3]


@pytest.fixture(scope="module")
def models():
    out = {}
    for i, m in enumerate(("ours", "r2n2")):
        torch.manual_seed(i)
        out[m] = build_model(m, "tiny").eval()
        out[m].set_threshold(0.5)
    return out


def test_surface_cells_match_a_naive_neighbour_loop():
    g = np.random.default_rng(0)
    occ = g.random((6, 6, 6)) > 0.4
    ref = np.zeros_like(occ)
    for i, j, k in np.argwhere(occ):
        for d in ((1, 0, 0), (-1, 0, 0), (0, 1, 0), (0, -1, 0), (0, 0, 1), (0, 0, -1)):
            a, b, c = i + d[0], j + d[1], k + d[2]
            if not (0 <= a < 6 and 0 <= b < 6 and 0 <= c < 6) or not occ[a, b, c]:
                ref[i, j, k] = True
    np.testing.assert_array_equal(W._surface_cells(occ), ref)


def test_method_predictions_use_the_first_views_and_each_threshold(item, models):
    preds = W.method_predictions(models, item, 2, novel=1)
    assert set(preds) == {"ours", "r2n2"}
    for name, p in preds.items():
        m = models[name]
        with torch.no_grad():
            probs = m.predict_occupancy(item["rgb"][None, :2], item["mask"][None, :2])[0]
        np.testing.assert_allclose(p["probs"], probs.numpy(), atol=1e-6)
        np.testing.assert_array_equal(p["voxels"], probs.numpy() >= 0.5)
        assert p["iou"] == pytest.approx(float(iou(probs[None] >= 0.5,
                                                   item["occupancy"][None])[0]))
        assert p["view"].shape == (32, 32, 3) and 0 <= p["view"].min() <= p["view"].max() <= 1
    assert W.iou_text({"ours": 0.61234, "r2n2": 0.5}, 1) == "IoU (1 view): ours 0.612 | r2n2 0.500"


def test_draw_method_comparison_has_a_ground_truth_row_and_one_row_per_method(item, models):
    fig, preds = W.draw_method_comparison(models, item, 3)
    assert len(fig.axes) == 2 * (1 + len(models))
    titles = [ax.get_title() for ax in fig.axes]
    assert titles[0].startswith("ground truth") and any(t.startswith("ours: IoU") for t in titles)
    assert f"{preds['r2n2']['iou']:.3f}" in " ".join(titles)


def test_explorer_starts_at_four_views_and_redraws_on_the_slider(item, models):
    box = W.method_comparison_explorer(models, item)
    slider, label, out = box.slider, box.label, box.output
    assert isinstance(slider, widgets.IntSlider) and slider.description == "views"
    assert (slider.min, slider.max, slider.value) == (1, 5, 4)
    assert slider.continuous_update is False
    assert isinstance(label, widgets.Label) and isinstance(out, widgets.Output)
    assert box.children == (slider, label, out)
    assert box.state["draws"] == 1 and box.state["n_views"] == 4
    four = label.value
    assert four.startswith("IoU") and "4 views" in four and "ours" in four and "r2n2" in four
    slider.value = 1
    assert box.state["draws"] == 2 and box.state["n_views"] == 1
    want = {m: p["iou"] for m, p in W.method_predictions(models, item, 1).items()}
    assert box.state["ious"] == pytest.approx(want)
    assert label.value == W.iou_text(want, 1) != four
    slider.value = 4
    assert label.value == four and box.state["draws"] == 3  # cached, same numbers
    assert plt.get_fignums() == []


def test_explorer_validates_its_arguments(item, models):
    with pytest.raises(ValueError, match="non-empty"):
        W.method_comparison_explorer({}, item)
    with pytest.raises(ValueError, match="n_views"):
        W.method_comparison_explorer(models, item, n_views=6)
    with pytest.raises(ValueError, match="novel"):
        W.method_comparison_explorer(models, item, novel=2)
