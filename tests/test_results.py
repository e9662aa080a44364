"""Tests for mva_tutorial.evaluation.results: one EvaluationResults, made up here (no model),
written into a folder and summarised."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import pytest

from mva_tutorial.evaluation.results import EvaluationResults, write_results


def _results(**kw) -> EvaluationResults:
    per_object = {"iou": [0.5, 0.7], "l1x100": [2.0, 4.0], "psnr": [20.0, 22.0],
                  "ssim": [0.8, 0.9], "category": ["chair", "table"],
                  "object_id": ["a", "b"]}
    args = dict(metrics={"ours": {1: per_object, 4: per_object}}, methods=["ours", "dnp"],
                views=[1, 4], split="test", config="tiny", objects=2, split_objects=26,
                subset=True, missing=["dnp"], checkpoints=Path("ck"))
    return EvaluationResults(**{**args, **kw})


def test_write_results_writes_every_file_and_dashes_for_a_missing_method(tmp_path):
    files = write_results(tmp_path, _results(), verbose=False)
    assert sorted(Path(f).name for f in files) == sorted(
        ["iou.csv", "l1.csv", "psnr.csv", "ssim.csv", "tables.md", "iou_vs_views.png",
         "l1_vs_views.png"])
    with open(tmp_path / "iou.csv") as f:
        rows = list(csv.DictReader(f))
    assert {(r["views"], r["category"]) for r in rows} >= {("1", "mean"), ("4", "chair")}
    assert {r["method"] for r in rows} == {"ours"}
    md = (tmp_path / "tables.md").read_text()
    assert "the test split of the `tiny` dataset, a subset (2 of 26 objects)" in md
    assert "dnp: no checkpoint in ck (train it with: python -m mva_tutorial train --method dnp" \
        in md
    assert "| dnp (this run, 4 views) | -" in md


def test_the_view_order_test_adds_its_csv_and_nothing_evaluated_writes_no_plot(tmp_path):
    order = {"ours": {"mean_abs": 0.0, "max_abs": 0.0, "mean_prob_change": 0.0, "objects": 2,
                      "orders": 3,
                      "iou": [[0.5] * 3] * 2}}
    names = [Path(f).name for f in write_results(tmp_path / "a", _results(order=order),
                                                 verbose=False)]
    assert "order_sensitivity.csv" in names
    names = [Path(f).name for f in write_results(tmp_path / "b", _results(metrics={}),
                                                 verbose=False)]
    assert "iou_vs_views.png" not in names and "tables.md" in names


def test_summary_is_json_with_the_means_by_views(tmp_path):
    res = _results()
    s = res.summary(write_results(tmp_path, res, verbose=False), 1.5)
    json.dumps(s)
    assert s["evaluated"] == ["ours"] and s["missing"] == ["dnp"] and s["objects"] == 2
    assert s["mean_iou"]["ours"][4] == pytest.approx(0.6)
    assert s["mean_l1x100"]["ours"][1] == pytest.approx(3.0)
    assert "tables.md" in s["files"] and s["seconds"] == 1.5


def test_the_whole_split_is_named_so():
    assert _results(subset=False).title().endswith("the whole split")
