"""Tests for mva_tutorial.evaluation.evaluate: IoU, subsets, multi-view evaluation, view-order
sensitivity, checkpoint loading with missing methods, and the results/ folder on the tiny dataset.

No test depends on a shipped checkpoint: tiny checkpoints are trained (two steps) or saved from
freshly built tiny models into a temporary folder, and the evaluation runs on ``config="tiny"``.
"""

from __future__ import annotations

import csv
import json

import numpy as np
import pytest
import torch
from _inputs import tiny_model

from mva_tutorial.data.shapes import CATEGORIES
from mva_tutorial.evaluation import evaluate as E
from mva_tutorial.models.pretrained import save_checkpoint
from mva_tutorial.ops import metrics
from mva_tutorial.training.run_config import preset


@pytest.fixture(scope="module")
def ckpt_dir(tmp_path_factory):
    """ours trained for two steps by ``train.train``; r2n2 saved untrained; nothing else."""
    from mva_tutorial.training import train

    d = tmp_path_factory.mktemp("ckpts")
    train.train(train.TrainConfig(method="ours", config="tiny", steps=2, batch_size=2,
                                  val_every=2, val_objects=4), d)
    torch.set_num_threads(1)  # train sets two threads; the tiny evaluations below need one
    save_checkpoint(tiny_model("r2n2"), d / "r2n2.pt", method="r2n2", step=0)
    return d


def test_iou_matches_a_set_based_reference():
    g = torch.Generator().manual_seed(0)
    pred, gt = torch.rand(3, 5, 5, 5, generator=g) > 0.5, torch.rand(3, 5, 5, 5, generator=g) > 0.6
    pred[2], gt[2] = False, False
    ref = []
    for p, t in zip(pred, gt):
        a, b = set(map(tuple, np.argwhere(p.numpy()))), set(map(tuple, np.argwhere(t.numpy())))
        ref.append(len(a & b) / len(a | b) if a | b else 1.0)
    np.testing.assert_allclose(metrics.iou(pred, gt).numpy(), ref, rtol=1e-6)
    with pytest.raises(ValueError):
        metrics.iou(pred[0], gt[0])


def test_subset_indices_takes_the_first_objects_of_every_category(tiny_test):
    idx = metrics.subset_indices(tiny_test, per_category=1)
    cats = [tiny_test.entries[i]["category"] for i in idx]
    assert sorted(cats) == sorted(set(e["category"] for e in tiny_test.entries))
    assert idx == sorted(idx)
    assert metrics.subset_indices(tiny_test, limit=3) == [0, 1, 2]
    assert len(metrics.subset_indices(tiny_test)) == len(tiny_test)
    with pytest.raises(ValueError, match="per_category"):
        metrics.subset_indices(tiny_test, per_category=0)


def test_load_models_skips_missing_checkpoints_with_one_line_each(ckpt_dir, capsys):
    models, missing = E.load_models(("ours", "dnp", "r2n2", "ours_nosym"), ckpt_dir)
    assert set(models) == {"ours", "r2n2"} and missing == ["dnp", "ours_nosym"]
    lines = capsys.readouterr().out.strip().splitlines()
    assert len(lines) == 2
    assert lines[0].startswith("dnp: no shipped checkpoint (train it with: python -m "
                               "mva_tutorial train --method dnp")
    thr = float(models["ours"].threshold)  # chosen on validation by train
    assert min(abs(thr - t) for t in metrics.THRESHOLDS) < 1e-6
    with pytest.raises(ValueError, match="unknown"):
        E.load_models(("nope",), ckpt_dir)


def _read(path):
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


@pytest.mark.slow
def test_cli_writes_the_results_folder_with_dashes_for_missing_methods(ckpt_dir, tmp_path,
                                                                       capsys):
    out = tmp_path / "results"
    assert E.main(["--methods", "ours,dnp,r2n2", "--views", "1,4", "--split", "test",
                   "--out", str(out), "--checkpoints", str(ckpt_dir), "--config", "tiny",
                   "--per-category", "1", "--order-per-category", "1", "--orders", "2"]) == 0
    printed = capsys.readouterr().out
    assert "dnp: no shipped checkpoint" in printed and "Table 1" in printed
    assert "ours views=1: IoU" in printed and "r2n2 views=4: IoU" in printed
    rows = _read(out / "iou.csv")
    assert list(rows[0]) == ["method", "views", "category", "iou"]
    assert list(_read(out / "l1.csv")[0]) == ["method", "views", "category", "l1x100"]
    cats = set(CATEGORIES) | {"mean"}
    for m in ("ours", "r2n2"):
        for k in ("1", "4"):
            mine = {r["category"]: float(r["iou"]) for r in rows
                    if r["method"] == m and r["views"] == k}
            assert set(mine) == cats
            assert mine["mean"] == pytest.approx(np.mean([mine[c] for c in CATEGORIES]),
                                                 abs=1e-3)
    assert not any(r["method"] == "dnp" for r in rows)
    md = (out / "tables.md").read_text()
    table1 = md.split("Table 1")[1].split("Table 2")[0]
    dnp_row = next(line for line in table1.splitlines() if line.startswith("| dnp"))
    assert dnp_row.count("| - ") == len(CATEGORIES) + 1
    assert "| 0.645 |" in table1 and "n/a" not in table1  # the paper's whole Table 1
    assert "| DnP (paper, ShapeNet) | 0.576 |" in table1
    assert "The paper's findings at this scale" in md and "| holds here? |" in md
    assert "View-order sensitivity" in md
    trained = md.split("## How each method was trained")[1]  # a row per evaluated checkpoint
    assert "| ours |" in trained and "| r2n2 |" in trained and "| dnp |" not in trained
    for png in ("iou_vs_views.png", "l1_vs_views.png"):
        assert (out / png).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    order = {r["method"]: r for r in _read(out / "order_sensitivity.csv")}
    assert set(order) == {"ours", "r2n2"} and float(order["ours"]["max_abs"]) < 1e-4
    summary = json.loads((out / "summary_evaluate.json").read_text())
    assert summary["evaluated"] == ["ours", "r2n2"] and summary["missing"] == ["dnp"]
    assert summary["objects"] == len(CATEGORIES)
    assert not list(out.glob("*.tmp"))


def test_reproduce_tables_with_train_retrains_every_method_first(tmp_path, monkeypatch):
    from mva_tutorial.training import train

    calls = []

    def fake_train(cfg, out, device="cpu", **kw):
        calls.append((cfg.method, cfg.config, cfg.steps))
        return save_checkpoint(tiny_model(cfg.method), out / f"{cfg.method}.pt", cfg.method, 0)

    monkeypatch.setattr(train, "train", fake_train)
    s = E.reproduce_tables(tmp_path / "res", train=True, methods=("ours", "dnp"), views=(1,),
                           checkpoints=tmp_path / "ck", config="tiny", limit=2,
                           order_per_category=0, verbose=False)
    # each method its equal-budget joint steps (run_config.BUDGET_STEPS)
    assert calls == [("ours", "reduced", preset("reduced").steps_of("ours")[1]),
                     ("dnp", "reduced", preset("reduced").steps_of("dnp")[1])]
    assert s["evaluated"] == ["dnp", "ours"] and s["missing"] == [] and s["objects"] == 2
    json.dumps(s)  # the summary goes into summary.json


def test_reproduce_tables_without_any_checkpoint_writes_empty_tables(tmp_path, capsys):
    torch.set_num_threads(2)
    s = E.reproduce_tables(tmp_path / "res", methods=("dnp",), views=(4,),
                           checkpoints=tmp_path / "none", config="tiny", limit=1)
    assert torch.get_num_threads() == 2  # the evaluation's one thread is undone
    torch.set_num_threads(1)
    assert s["evaluated"] == [] and s["missing"] == ["dnp"]
    assert "dnp: no shipped checkpoint" in capsys.readouterr().out
    assert len(_read(tmp_path / "res" / "iou.csv")) == 0
    assert "| dnp (this run, 4 views) | -" in (tmp_path / "res" / "tables.md").read_text()


@pytest.mark.parametrize("argv, message", [
    (["--views", "0,1"], "--views must lie in 1..5"),
    (["--limit", "-1"], "--limit must be >= 1"),
    (["--methods", ""], "--methods is empty"),
    (["--checkpoints", "/nonexistent/folder"], "is not a folder"),
])
def test_cli_refuses_bad_arguments_before_any_work(argv, message, tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        E.main(argv + ["--out", str(tmp_path / "out")])
    assert exc.value.code == 2 and message in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_cli_unknown_method_and_device_are_one_line(tmp_path, capsys):
    assert E.main(["--methods", "foo", "--out", str(tmp_path)]) == 2
    assert "unknown method 'foo'" in capsys.readouterr().err
    assert E.main(["--device", "gpu", "--out", str(tmp_path)]) == 2
    assert "not a torch device" in capsys.readouterr().err


class _FixedProbs:
    """A stand-in model whose occupancy probabilities are given: 0.45 on the true cells, 0.32
    on a band of false cells, 0.1 elsewhere."""

    def eval(self):
        return self

    def predict_occupancy(self, rgb, mask):
        return self.probs[: rgb.shape[0]]


def test_choose_threshold_takes_the_first_best_threshold_of_the_grid():
    R = 8
    occ = torch.zeros(3, R, R, R, dtype=torch.bool)
    occ[:, 2:5, 2:5, 2:5] = True
    probs = torch.full(occ.shape, 0.1)
    probs[occ] = 0.45
    probs[:, 6] = 0.32  # false positives for every threshold <= 0.30
    items = [{"rgb": torch.zeros(1, 3, 4, 4), "mask": torch.ones(1, 1, 4, 4),
              "occupancy": occ[i], "category": "chair"} for i in range(3)]
    model = _FixedProbs()
    model.probs = probs
    thr, best = metrics.choose_threshold(model, items)
    assert thr == 0.35 and best == pytest.approx(1.0)  # 0.35, 0.40, 0.45 tie: the first wins
    low = metrics.iou(probs >= 0.30, occ).mean()
    assert low < 0.5  # the band is larger than the object, so a low threshold loses
    thr, best = metrics.choose_threshold(model, items, thresholds=(0.1, 0.3, 0.5))
    assert thr == 0.3 and best == pytest.approx(float(low))


def test_cli_with_no_checkpoint_at_all_exits_non_zero_and_writes_nothing(tmp_path, capsys):
    (tmp_path / "empty").mkdir()
    assert E.main(["--checkpoints", str(tmp_path / "empty"), "--config", "tiny",
                   "--out", str(tmp_path / "out")]) == 1
    assert "no checkpoint of ours" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_cli_unknown_config_is_refused_before_out_is_made(tmp_path, capsys):
    with pytest.raises(SystemExit) as exc:
        E.main(["--config", "huge", "--out", str(tmp_path / "out")])
    err = capsys.readouterr().err
    assert exc.value.code == 2 and "invalid choice: 'huge'" in err
    assert "'paper', 'reduced', 'small', 'tiny'" in err  # the presets of every --config
    assert not (tmp_path / "out").exists()


def test_a_preset_name_evaluates_its_data(tmp_path, ckpt_dir):
    """A preset name evaluates its preset's data (tiny: the tiny dataset), as in train."""
    s = E.reproduce_tables(tmp_path / "res", methods=("ours",), views=(1,),
                           checkpoints=ckpt_dir, config="tiny", limit=1, order_per_category=0,
                           verbose=False, workers=1)
    assert s["config"] == "tiny" and s["evaluated"] == ["ours"]


def test_a_full_disk_is_one_line_and_exit_2(ckpt_dir, tmp_path, capsys):
    from _full_disk import full_tmpfs, last_line

    with full_tmpfs(tmp_path) as full:
        code = E.main(["--methods", "ours", "--views", "1", "--split", "test", "--out",
                       str(full / "results"), "--checkpoints", str(ckpt_dir), "--config",
                       "tiny", "--per-category", "1", "--order-per-category", "1",
                       "--orders", "2"])
        err = capsys.readouterr().err
        assert code == 2, err[-2000:]
        assert "Traceback" not in err
        assert f"error: no space left on {full} while writing {full / 'results'}/" in \
            last_line(err), last_line(err)
        assert not [p.name for p in (full / "results").iterdir() if p.name.startswith(".")]
