"""Tests for mva_tutorial.viz.widgets: the pure drawing function and the view-count widget."""

from __future__ import annotations

import ipywidgets as widgets
import matplotlib.pyplot as plt
import numpy as np
import pytest
from test_coverage import _box_item

from mva_tutorial.ops.coverage import aggregate_ground_truth
from mva_tutorial.viz import widgets as W


def _scatter_points(collection) -> int:
    return len(collection._offsets3d[0])


def test_draw_aggregation_returns_the_measured_coverage_and_draws_every_evidence_cell():
    item = _box_item()
    for n, sym in ((1, False), (1, True), (3, False)):
        fig, c = W.draw_aggregation(item, n, sym)
        res = aggregate_ground_truth(item, n, sym)
        assert c == pytest.approx(res["coverage"])
        ax = fig.axes[0]
        missing, seen = ax.collections
        assert _scatter_points(seen) == res["evidence"].sum()
        assert _scatter_points(missing) == (res["surface"] & ~res["evidence"]).sum()
        assert f"{100 * c:.1f} %" in ax.get_title()
        # the colours drawn are the mean colours V_bar of the cells
        fig.canvas.draw()  # 3D collections settle their (depth-sorted) colours when drawn
        face = seen.get_facecolors()[:, :3]
        i, j, k = np.nonzero(res["evidence"])
        np.testing.assert_allclose(np.sort(face, 0), np.sort(res["V_bar"][:, i, j, k].T, 0),
                                   atol=1e-3)
        plt.close(fig)


def test_draw_aggregation_uses_a_given_axis_and_rejects_a_2d_one():
    fig = plt.figure()
    ax = fig.add_subplot(1, 2, 2, projection="3d")
    out, _ = W.draw_aggregation(_box_item(), 2, ax=ax)
    assert out is fig and len(ax.collections) == 2
    with pytest.raises(TypeError, match="3D"):
        W.draw_aggregation(_box_item(), 2, ax=plt.figure().add_subplot())


def test_explorer_starts_at_four_views_and_redraws_when_the_slider_moves():
    item = _box_item()
    box = W.view_count_explorer(item)
    assert isinstance(box, widgets.VBox)
    slider, check, label, out = box.slider, box.checkbox, box.label, box.output
    assert isinstance(slider, widgets.IntSlider) and slider.description == "views"
    assert (slider.min, slider.max, slider.value) == (1, 5, 4)
    assert isinstance(out, widgets.Output) and isinstance(label, widgets.Label)
    assert slider in box.children[0].children and label in box.children and out in box.children
    assert box.state["draws"] == 1 and box.state["n_views"] == 4  # drawn on construction
    four = label.value
    assert four.startswith("coverage") and "4 views" in four
    assert box.state["coverage"] == pytest.approx(aggregate_ground_truth(item, 4)["coverage"])

    slider.value = 1
    assert box.state["draws"] == 2 and box.state["n_views"] == 1
    one = aggregate_ground_truth(item, 1)["coverage"]
    assert box.state["coverage"] == pytest.approx(one)
    assert label.value == W.coverage_text(one, 1, False) != four

    check.value = True
    assert box.state["draws"] == 3 and box.state["use_symmetry"] is True
    assert box.state["coverage"] > one  # the reflection fills the opposite face
    assert label.value.startswith("coverage") and "symmetry on" in label.value
    assert plt.get_fignums() == []  # every redraw closes its figure


def test_explorer_validates_its_arguments():
    item = _box_item()
    with pytest.raises(ValueError, match="n_views"):
        W.view_count_explorer(item, n_views=6)
    with pytest.raises(TypeError, match="n_views must be an int, got bool"):
        W.view_count_explorer(item, n_views=True)
    with pytest.raises(ValueError, match="unknown"):
        W.view_count_explorer(dict(item, symmetry="unknown"), use_symmetry=True)
    assert W.coverage_text(0.831, 1, True) == ("coverage: 83.1 % of surface cells (1 view, "
                                              "symmetry on)")
