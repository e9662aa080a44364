"""Tests for mva_tutorial.evaluation.scoring: the metrics of a batch against their definitions,
several view counts against a k-view dataset, and the refusal of a model of another size."""

from __future__ import annotations

import numpy as np
import pytest
import torch
from _inputs import tiny_model

from mva_tutorial.data import MVADataset
from mva_tutorial.evaluation.scoring import (
    batch_metrics,
    check_compatible,
    evaluate_methods,
    evaluate_model,
    format_means,
)
from mva_tutorial.models.methods import build_model


def test_evaluate_methods_with_k_views_equals_a_k_view_dataset(tiny_test):
    model = tiny_model("ours")
    res = evaluate_methods({"ours": model}, tiny_test, views=(2, 5), indices=[0, 1, 2],
                             verbose=False)
    assert set(res["ours"]) == {2, 5}
    for k in (2, 5):
        ref = evaluate_model(model, MVADataset("test", k, 5, config="tiny"), limit=3)
        for key in ("iou", "l1x100", "psnr", "ssim"):
            np.testing.assert_allclose(res["ours"][k][key], ref[key], rtol=1e-5, atol=1e-6)
        assert res["ours"][k]["category"] == ref["category"]
    with pytest.raises(ValueError, match="views"):
        evaluate_methods({"ours": model}, tiny_test, views=(0, 2), verbose=False)


def test_a_model_of_another_size_is_refused_with_the_reason(tiny_test):
    big = build_model("r2n2", "default")
    with pytest.raises(ValueError, match="--config"):
        evaluate_methods({"r2n2": big}, tiny_test, views=(1,), indices=[0], verbose=False)


@pytest.mark.filterwarnings("ignore:divide by zero:RuntimeWarning")  # PSNR of a perfect render
def test_image_metrics_match_their_definitions(tiny_test):
    """L1 x100, PSNR and SSIM of the novel views against values computed here from their
    definitions: a perfect render gives L1 0 and SSIM 1; a known distortion gives the L1 and
    PSNR (data range 1, averaged over the views) of the formula."""
    model = tiny_model("ours")
    batch = torch.utils.data.default_collate([tiny_test[i] for i in range(2)])
    gt = batch["novel_rgb"]  # (B, V, 3, H, W)
    rendered = {"views": gt}
    # an instance attribute only
    model.render = lambda volume, K, cam2world, corner_cache=None: rendered["views"]
    res = batch_metrics(model, batch, image_metrics=True)
    np.testing.assert_allclose(res["l1x100"], 0.0, atol=1e-6)
    np.testing.assert_allclose(res["ssim"], 1.0, atol=1e-6)
    rendered["views"] = 0.8 * gt + 0.15  # still in [0, 1], so the clamp changes nothing
    res = batch_metrics(model, batch, image_metrics=True)
    err = (rendered["views"] - gt).double()
    l1 = 100 * err.abs().mean((1, 2, 3, 4))
    psnr = (10 * torch.log10(1.0 / err.pow(2).mean((2, 3, 4)))).mean(1)
    np.testing.assert_allclose(res["l1x100"], l1.numpy(), rtol=1e-5)
    np.testing.assert_allclose(res["psnr"], psnr.numpy(), rtol=1e-5)
    assert all(0 < s < 1 for s in res["ssim"])
    rendered["views"] = gt + 2.0  # out of range: clamped to white before any metric
    res = batch_metrics(model, batch, image_metrics=True)
    np.testing.assert_allclose(res["l1x100"], (100 * (1 - gt).mean((1, 2, 3, 4))).numpy(),
                               rtol=1e-5)


def test_check_compatible_names_both_sizes(tiny_test):
    batch = torch.utils.data.default_collate([tiny_test[0]])
    check_compatible(tiny_model("ours"), batch, "ours")  # the tiny model on the tiny data
    with pytest.raises(ValueError, match=r"big: the model works on .* the dataset has"):
        check_compatible(build_model("ours", "default"), batch, "big")


def test_format_means_names_the_method_views_and_means():
    res = {"iou": [0.5, 0.7], "l1x100": [1.0, 3.0], "psnr": [20.0, 22.0], "ssim": [0.9, 0.7]}
    assert format_means("ours", 4, res, False) == "  ours views=4: IoU 0.600"
    assert format_means("ours", 4, res, True) == ("  ours views=4: IoU 0.600  L1x100 2.00  "
                                                  "PSNR 21.00  SSIM 0.800")
