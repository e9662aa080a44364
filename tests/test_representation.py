"""Tests for mva_tutorial.evaluation.representation: saliency by back-propagation, closure distances
and closest-coordinate matches (tiny untrained models on the tiny dataset)."""

from __future__ import annotations

import numpy as np
import pytest
import torch

from mva_tutorial.data import MVADataset
from mva_tutorial.evaluation import representation as R
from mva_tutorial.models.methods import build_model
from mva_tutorial.ops.symmetry import TYPES


@pytest.fixture(scope="module")
def item():
    return MVADataset("test", n_views=3, n_novel=2, config="tiny")[0]


def _model(method: str, **kw):
    torch.manual_seed(0)
    return build_model(method, "tiny", **kw).eval()


def test_region_mask_accepts_ranges_and_arrays_and_rejects_bad_ones():
    m = R.region_mask((1, 3, 2, 5), 4, 6)
    assert m.shape == (4, 6) and m.sum() == 6 and m[1:3, 2:5].all()
    arr = np.zeros((4, 6), bool)
    arr[0, 0] = True
    assert R.region_mask(arr, 4, 6).sum() == 1
    with pytest.raises(ValueError, match="row0"):
        R.region_mask((3, 3, 0, 1), 4, 6)
    with pytest.raises(ValueError, match="shape"):
        R.region_mask(np.ones((3, 3)), 4, 6)
    with pytest.raises(ValueError, match="no pixel"):
        R.region_mask(np.zeros((4, 6)), 4, 6)


@pytest.mark.parametrize("method", ["ours", "dnp", "r2n2"])
def test_region_gradient_matches_finite_differences_in_float64(item, method):
    # Random images: constant regions (the background) give exact ties in max-pooling, where
    # a finite difference sees a kink that the gradient does not.
    kw = {} if method == "r2n2" else {"detach_coords": False}  # the whole path, coordinates too
    model = _model(method, **kw).double()
    g = torch.Generator().manual_seed(1)
    rgb = torch.rand(item["rgb"].shape, generator=g, dtype=torch.float64)
    K, c2w = item["K"].double(), item["novel_cam2world"][0].double()
    region = (8, 20, 6, 18)
    grad = R.region_gradient(model, rgb, item["mask"], K, c2w, region)
    assert grad.shape == rgb.shape
    assert all(p.grad is None for p in model.parameters())  # only the images get a gradient

    def score(x):
        with torch.no_grad():
            img = model.render(model(x[None], item["mask"][None])["volume"], K[None],
                               c2w[None, None])[0, 0]
            return img[:, 8:20, 6:18].sum()

    d = torch.randn(rgb.shape, generator=g, dtype=torch.float64)
    eps = 1e-6
    fd = (score(rgb + eps * d) - score(rgb - eps * d)) / (2 * eps)
    assert float((grad * d).sum()) == pytest.approx(float(fd), rel=1e-4, abs=1e-6)


def test_input_saliency_of_the_default_model_reaches_every_view(item):
    model = _model("ours")  # coordinates detached: the gradient flows through the features
    s = R.input_saliency(model, item["rgb"], item["mask"], item["K"],
                         item["novel_cam2world"][1], (4, 28, 4, 28))
    assert isinstance(s, np.ndarray) and s.shape == (3, 32, 32)
    assert np.isfinite(s).all() and (s >= 0).all() and (s.reshape(3, -1).max(1) > 0).all()
    top = R.top_pixels(s, 10)
    assert top.shape == (10, 3)
    vals = s[top[:, 0], top[:, 1], top[:, 2]]
    assert (np.diff(vals) <= 0).all() and vals[0] == s.max()
    with pytest.raises(ValueError):
        R.input_saliency(model, item["rgb"][0], item["mask"], item["K"],
                         item["novel_cam2world"][1], (0, 2, 0, 2))


def test_closure_distance_matches_the_naive_pairwise_reference():
    g = torch.Generator().manual_seed(2)
    ys = torch.rand(40, 3, generator=g, dtype=torch.float64) - 0.5
    y_types = [TYPES[i % len(TYPES)] for i in range(40)]
    for x_type in TYPES:
        x = torch.rand(3, generator=g, dtype=torch.float64) - 0.5
        fast = R.closure_distance(x, x_type, ys, y_types)
        ref = R.closure_distance_reference(x, x_type, ys, y_types, n_ref=7200)
        # exact over y's circle vs 7200 samples of it: never larger, and at most an arc of
        # r * pi / 7200 < 3.1e-4 (r < 0.71) smaller
        assert (fast <= ref + 1e-12).all()
        np.testing.assert_allclose(fast.numpy(), ref.numpy(), atol=3.1e-4)
        finite = [t != "rot_cont_z" for t in y_types]
        np.testing.assert_allclose(fast[finite].numpy(), ref[finite].numpy(), atol=1e-12)
    x = torch.tensor([0.1, 0.2, 0.0], dtype=torch.float64)
    mirrored = torch.tensor([[0.1, -0.2, 0.0]], dtype=torch.float64)
    assert float(R.closure_distance(x, "reflect_y", mirrored, ["identity"])[0]) < 1e-12
    assert float(R.closure_distance(x, "identity", mirrored, ["identity"])[0]) == \
        pytest.approx(0.4)
    with pytest.raises(ValueError, match="types"):
        R.closure_distance(x, "identity", mirrored, [])


def test_closest_coordinate_matches_are_the_true_nearest_closures(item):
    model = _model("ours")
    rows, cols = np.nonzero(item["mask"][0, 0].numpy())
    pixel = (int(rows[len(rows) // 2]), int(cols[len(cols) // 2]))
    res = R.closest_coordinate_matches(model, item["rgb"], item["mask"], 0, pixel, k=4)
    assert res["view"] == 0 and res["pixel"] == pixel and res["query_type"] in TYPES
    pred = R.predicted_coordinates(model, item["rgb"], item["mask"])
    x = pred["coords"][0, :, pixel[0], pixel[1]]
    np.testing.assert_allclose(res["query_coord"], x.numpy())
    assert set(res["matches"]) == {1, 2}
    for v, m in res["matches"].items():
        assert m["pixels"].shape == (4, 2) and (np.diff(m["distances"]) >= 0).all()
        assert item["mask"][v, 0][m["pixels"][:, 0], m["pixels"][:, 1]].all()
        # brute force over every foreground pixel of view v
        r, c = np.nonzero(item["mask"][v, 0].numpy())
        ys = pred["coords"][v][:, r, c].T
        types = [pred["types"][int(i)] for i in pred["type_index"][v, r, c]]
        ref = R.closure_distance_reference(x, res["query_type"], ys, types, n_ref=7200)
        assert m["distances"][0] == pytest.approx(float(ref.min()), abs=3.1e-4)


def test_closest_coordinate_matches_validates_its_query(item):
    model = _model("ours_nosym")
    bg = np.argwhere(~item["mask"][0, 0].numpy())[0]
    with pytest.raises(ValueError, match="background"):
        R.closest_coordinate_matches(model, item["rgb"], item["mask"], 0, tuple(bg))
    with pytest.raises(ValueError, match="outside"):
        R.closest_coordinate_matches(model, item["rgb"], item["mask"], 0, (99, 0))
    with pytest.raises(ValueError, match="view"):
        R.closest_coordinate_matches(model, item["rgb"], item["mask"], 3, (0, 0))
    with pytest.raises(ValueError, match="no per-pixel coordinates"):
        R.predicted_coordinates(_model("r2n2"), item["rgb"], item["mask"])
    assert R.predicted_coordinates(model, item["rgb"], item["mask"])["types"] == ("identity",)


def test_plots_draw_every_view(item):
    model = _model("ours")
    region = (4, 16, 4, 16)
    s = R.input_saliency(model, item["rgb"], item["mask"], item["K"],
                         item["novel_cam2world"][0], region)
    rendered = model.synthesize(item["rgb"][None], item["mask"][None], item["K"][None],
                                item["novel_cam2world"][None, :1])[0, 0]
    fig = R.plot_saliency(item["rgb"], s, rendered, region, top=20)
    assert len(fig.axes) == 1 + 3  # the rendered view and the 3 inputs
    rows, cols = np.nonzero(item["mask"][1, 0].numpy())
    res = R.closest_coordinate_matches(model, item["rgb"], item["mask"], 1,
                                       (int(rows[0]), int(cols[0])), k=3)
    fig = R.plot_coordinate_matches(item["rgb"], res)
    assert len(fig.axes) == 3
