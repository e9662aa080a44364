import torch
from _inputs import tiny_model

import mva_tutorial.evaluation.view_order as V
from mva_tutorial.data import MVADataset
from mva_tutorial.ops.metrics import occupancy_probs


def test_view_orders_are_distinct_permutations_other_than_the_original():
    orders = V.view_orders(4, 5, seed=1)
    assert len(orders) == 5 and len({tuple(o) for o in orders}) == 5
    assert all(sorted(o) == [0, 1, 2, 3] and o != [0, 1, 2, 3] for o in orders)
    assert V.view_orders(2, 3) == [[1, 0]]  # only one other order exists
    assert V.view_orders(1, 3) == []


def _median_threshold(model, ds, idx):
    probs, _, _ = occupancy_probs(model, torch.utils.data.Subset(ds, idx))
    model.set_threshold(float(probs.median()))


def test_ours_ignores_the_view_order_and_r2n2_does_not():
    tiny_test = MVADataset("test", n_views=5, n_novel=5, config="tiny")
    idx = [0, 1, 2, 3]
    ours, r2n2 = tiny_model("ours"), tiny_model("r2n2")
    for m in (ours, r2n2):  # a threshold where the binarisation is sensitive at all
        _median_threshold(m, tiny_test, idx)
    o = V.order_sensitivity(ours, tiny_test, n_views=4, n_orders=3, indices=idx)
    r = V.order_sensitivity(r2n2, tiny_test, n_views=4, n_orders=3, indices=idx)
    assert o["objects"] == r["objects"] == 4 and o["orders"] == 3
    assert o["max_abs"] < 1e-4 and o["mean_prob_change"] < 1e-5
    assert r["mean_prob_change"] > 1e-5 and r["max_abs"] > 0
