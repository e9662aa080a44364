"""Tests for mva_tutorial.evaluation.workers: whole batches per worker, and the parallel
evaluation's per-object numbers equal to the serial one's."""

from __future__ import annotations

import os

import pytest
import torch

from mva_tutorial.evaluation.workers import evaluate_methods_parallel, split_batches


@pytest.mark.parametrize("n, bs, parts", [(130, 4, 2), (8, 4, 2), (5, 4, 3), (3, 4, 2), (0, 4, 2)])
def test_split_batches_keeps_batches_whole(n, bs, parts):
    idx = list(range(100, 100 + n))
    out = split_batches(idx, bs, parts)
    assert sum(out, []) == idx
    assert all(len(p) % bs == 0 for p in out[:-1])
    assert len(out) <= parts


def test_parallel_evaluation_equals_the_serial_one():
    """Two worker processes (one thread each) give the serial evaluation's per-object lists,
    in the same order."""
    from mva_tutorial.data import MVADataset
    from mva_tutorial.evaluation.scoring import evaluate_methods
    from mva_tutorial.models.methods import build_model

    torch.manual_seed(0)
    models = {"ours": build_model("ours", "tiny").eval()}
    dataset = MVADataset("test", n_views=5, n_novel=5, config="tiny")
    idx = list(range(min(6, len(dataset))))
    before = torch.get_num_threads()
    torch.set_num_threads(1)
    try:
        serial = evaluate_methods(models, dataset, (1, 3), idx, batch_size=2, verbose=False)
    finally:
        torch.set_num_threads(before)
    par = evaluate_methods_parallel(models, ("test", 5, 5, "tiny"), (1, 3), idx, batch_size=2,
                                    workers=2, verbose=False)
    for k in (1, 3):
        assert par["ours"][k]["object_id"] == serial["ours"][k]["object_id"]
        for key in ("iou", "l1x100", "psnr", "ssim"):
            assert par["ours"][k][key] == serial["ours"][k][key], key


@pytest.mark.slow  # starts a worker pool, 10 s
def test_the_workers_start_with_the_huge_page_tunable(monkeypatch):
    """The pool's processes start (and its tasks are submitted) inside
    allocator.large_pages_for_children, and the parent's environment comes back."""
    from concurrent.futures import Future

    from mva_tutorial.evaluation import workers
    from mva_tutorial.evaluation.allocator import HUGE_PAGES_TUNABLE

    seen = []

    class RecordingPool:  # stands in for ProcessPoolExecutor: records, runs nothing
        def __init__(self, *args, **kwargs):
            seen.append(("start", os.environ.get("GLIBC_TUNABLES")))

        def __enter__(self):
            return self

        def __exit__(self, *exc):
            seen.append(("shutdown", os.environ.get("GLIBC_TUNABLES")))

        def submit(self, fn, models, *args):
            seen.append(("submit", os.environ.get("GLIBC_TUNABLES")))
            done = Future()
            done.set_result({name: {1: {"iou": []}} for name in models})
            return done

    monkeypatch.delenv("GLIBC_TUNABLES", raising=False)
    monkeypatch.setattr(workers, "ProcessPoolExecutor", RecordingPool)
    out = evaluate_methods_parallel({"ours": None}, ("test", 1, 1, "tiny"), [1], range(8),
                                    workers=2, verbose=False)
    assert out == {"ours": {1: {"iou": []}}}
    assert seen == [("start", HUGE_PAGES_TUNABLE), ("submit", HUGE_PAGES_TUNABLE),
                    ("submit", HUGE_PAGES_TUNABLE), ("shutdown", HUGE_PAGES_TUNABLE)]
    assert "GLIBC_TUNABLES" not in os.environ


@pytest.mark.slow  # starts two worker pools, 6 s
def test_the_worker_pool_shows_one_bar_over_objects(monkeypatch, capsys):
    """The workers report each finished batch; the parent's one bar counts every object of
    every method and view count, and ``--quiet`` (TQDM_DISABLE) turns it off."""
    import tqdm.auto

    from mva_tutorial.models.methods import build_model

    bars = []

    class Recorded(tqdm.auto.tqdm):
        def __init__(self, *args, **kw):
            super().__init__(*args, **kw)
            self.shown = not self.disable
            bars.append(self)

        def close(self):
            self.final = self.n if not hasattr(self, "final") else self.final
            super().close()

    monkeypatch.setattr(tqdm.auto, "tqdm", Recorded)
    torch.manual_seed(0)
    models = {"ours": build_model("ours", "tiny").eval()}
    monkeypatch.delenv("TQDM_DISABLE", raising=False)
    evaluate_methods_parallel(models, ("test", 5, 5, "tiny"), (1, 2), range(4), batch_size=2,
                              workers=2, verbose=True, image_metrics=False)
    assert [(b.desc, b.final, b.total, b.shown) for b in bars] == [
        ("evaluate 1 methods x 2 view counts", 8, 8, True)]
    assert "evaluate 1 methods x 2 view counts" in capsys.readouterr().err
    monkeypatch.setenv("TQDM_DISABLE", "1")
    evaluate_methods_parallel(models, ("test", 5, 5, "tiny"), (1, 2), range(4), batch_size=2,
                              workers=2, verbose=True, image_metrics=False)
    assert len(bars) == 2 and not bars[-1].shown
    assert "evaluate 1 methods" not in capsys.readouterr().err


def test_the_bar_waits_for_reports_still_on_their_way():
    """A worker's result can reach the parent before its last progress reports do (they travel
    on their own queue): the bar still ends at the total."""
    import queue
    import threading
    from concurrent.futures import Future

    from mva_tutorial.evaluation import workers

    done = Future()
    done.set_result({"piece": 1})
    reports: queue.Queue = queue.Queue()
    reports.put(2)
    late = threading.Timer(0.3, lambda: (reports.put(3), reports.put(3)))
    late.start()

    class Bar:
        n = 0

        def update(self, k):
            self.n += k

    bar = Bar()
    assert workers._gather([done], reports, bar, total=8) == [{"piece": 1}]
    late.join()
    assert bar.n == 8
