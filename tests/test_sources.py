"""``--data shapenet:PATH[:SYNSETS]`` (mva_tutorial.data.sources): the option parsed, the
layout recognised (v1 and v2), a folder that is not a ShapeNetCore tree named with what it
should hold, and the same commands as the procedural data (train, evaluate, data build) on a
few procedural meshes written as a ShapeNetCore tree (tests/_shapenet_tree.py): no ShapeNet,
no GPU."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from _shapenet_tree import SYNSETS, write_shapenet_tree

from mva_tutorial.data import load_manifest
from mva_tutorial.data.sources import DataSource, parse_data, prepare_data, shapenet_layout

REPO = Path(__file__).resolve().parents[1]


def test_parse_data():
    assert parse_data(None) == parse_data("procedural") == DataSource("procedural")
    src = parse_data("shapenet:/data/sn:03001627")
    assert src.path == Path("/data/sn") and src.synsets == ("03001627",)
    assert parse_data("shapenet:/data/sn").synsets is None
    assert str(parse_data("shapenet:/data/sn:03001627,04379243")) == \
        "shapenet:/data/sn:03001627,04379243"
    for bad in ("shapenet:", "shapenet", "procedural:x", 3):
        with pytest.raises(ValueError, match="--data must be"):
            parse_data(bad)
    with pytest.raises(ValueError, match="8-digit synset ids"):
        parse_data("shapenet:/data/sn:chair")


def test_both_layouts_are_recognised_and_anything_else_is_named(tmp_path):
    assert shapenet_layout(write_shapenet_tree(tmp_path / "v2", 1, "v2")) == "v2"
    assert shapenet_layout(write_shapenet_tree(tmp_path / "v1", 1, "v1")) == "v1"
    with pytest.raises(FileNotFoundError, match="no such folder"):
        shapenet_layout(tmp_path / "missing")
    (tmp_path / "flat").mkdir()
    (tmp_path / "flat" / "chair.obj").write_text("v 0 0 0\n")
    with pytest.raises(FileNotFoundError, match=r"not a ShapeNetCore tree.*one folder per synset"):
        shapenet_layout(tmp_path / "flat")
    with pytest.raises(FileNotFoundError, match="looks like one synset's folder: name its parent"):
        shapenet_layout(tmp_path / "v2" / "03001627")


@pytest.fixture(scope="module")
def tree(tmp_path_factory):
    # 6 models a synset: 4 train, 1 val, 1 test each, so 8 training objects: one batch of the
    # paper preset
    return write_shapenet_tree(tmp_path_factory.mktemp("shapenet") / "ShapeNetCore.v2", 6)


@pytest.mark.slow  # renders a ShapeNet tree, 5 s
def test_the_tree_builds_once_with_the_papers_splits(tree, tmp_path, monkeypatch):
    monkeypatch.setenv("MVA_TUTORIAL_CACHE", str(tmp_path / "cache"))
    root = prepare_data(f"shapenet:{tree}", "tiny")
    manifest = load_manifest(root)
    by_split = {s: [o for o in manifest["objects"] if o["split"] == s]
                for s in ("train", "val", "test")}
    assert {s: len(v) for s, v in by_split.items()} == {"train": 8, "val": 2, "test": 2}
    assert {o["category"] for o in manifest["objects"]} == set(SYNSETS.values())
    assert prepare_data(f"shapenet:{tree}", "tiny") == root  # cached: not rendered again
    one = prepare_data(f"shapenet:{tree}:03001627", "tiny")
    assert one != root and {o["category"] for o in load_manifest(one)["objects"]} == {"chair"}


def _run(args, cache, timeout=900):
    env = {**os.environ, "MVA_TUTORIAL_CACHE": str(cache),
           "PYOPENGL_PLATFORM": "egl"}
    return subprocess.run([sys.executable, "-m", "mva_tutorial", *args], cwd=REPO, env=env,
                          capture_output=True, text=True, timeout=timeout)


@pytest.mark.slow
def test_train_evaluate_and_data_build_on_a_shapenet_tree(tree, tmp_path):
    cache = tmp_path / "cache"
    data = f"shapenet:{tree}"
    built = _run(["data", "build", "--config", "tiny", "--data", data, "--quiet"], cache)
    assert built.returncode == 0, built.stderr[-3000:]
    assert "ShapeNet renders in" in built.stdout
    runs = tmp_path / "runs"
    trained = _run(["train", "--config", "tiny", "--data", data, "--steps", "2",
                    "--pretrain-steps", "2", "--out", str(runs), "--quiet"], cache)
    assert trained.returncode == 0, trained.stderr[-3000:]
    log = [json.loads(line) for line in (runs / "ours_log.jsonl").read_text().splitlines()]
    assert log[0]["config"]["data"] == data
    res = tmp_path / "res"
    evaluated = _run(["evaluate", "--config", "tiny", "--data", data, "--methods", "ours",
                      "--checkpoints", str(runs), "--views", "1,4", "--out", str(res),
                      "--order-per-category", "0", "--quiet"], cache)
    assert evaluated.returncode == 0, evaluated.stderr[-3000:]
    rows = (res / "iou.csv").read_text().splitlines()
    assert any(r.startswith("ours,4,chair,") for r in rows), rows[:5]
    bad = _run(["train", "--config", "tiny", "--data", f"shapenet:{tmp_path}", "--out",
                str(tmp_path / "r2"), "--quiet"], cache)
    assert bad.returncode == 2 and "not a ShapeNetCore tree" in bad.stderr
    assert "Traceback" not in bad.stderr


def _run_group(cmd, env, timeout):
    """``cmd`` in a process group of its own, killed whole (by its id) if it overruns."""
    import signal

    proc = subprocess.Popen(cmd, cwd=REPO, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True, start_new_session=True)
    try:
        out, err = proc.communicate(timeout=timeout)
    except subprocess.TimeoutExpired:
        os.killpg(proc.pid, signal.SIGKILL)
        out, err = proc.communicate()
        raise AssertionError(f"{cmd[:6]} ran past {timeout} s:\n{err[-3000:]}") from None
    return subprocess.CompletedProcess(cmd, proc.returncode, out, err)


@pytest.mark.slow
def test_the_paper_preset_trains_and_evaluates_on_a_shapenet_tree(tree, tmp_path):
    """The ``paper`` preset (224 x 224, 56 x 56 rays of 64 samples) on the fixture:
    ``train --data shapenet:FIXTURE --config paper --steps 2`` (its batch of 8, the warm-up
    counted in epochs: 2 epochs of one batch), one evaluation, then two steps at batch 1 under
    torchrun with two gloo processes."""
    cache = tmp_path / "cache"
    data = f"shapenet:{tree}"
    env = {**os.environ, "MVA_TUTORIAL_CACHE": str(cache), "PYOPENGL_PLATFORM": "egl",
           "OMP_NUM_THREADS": "1"}
    runs = tmp_path / "runs"
    trained = _run_group([sys.executable, "-m", "mva_tutorial", "train", "--data", data,
                          "--config", "paper", "--steps", "2", "--quiet", "--out", str(runs)],
                         env, 1500)
    assert trained.returncode == 0, trained.stderr[-3000:]
    log = [json.loads(line) for line in (runs / "ours_log.jsonl").read_text().splitlines()]
    start = log[0]["config"]
    assert start["config"] == "paper" and start["batch_size"] == 8
    assert (start["pretrain_steps"], start["steps"]) == (2, 2)  # 2 epochs of 1 batch; --steps
    common = ["--config", "paper", "--data", data, "--batch-size", "1", "--steps", "2",
              "--pretrain-steps", "2", "--quiet"]
    from mva_tutorial.models.pretrained import load_checkpoint

    model, _ = load_checkpoint(runs / "ours.pt")
    c = model.config
    assert (c.image_size, c.ray_grid, c.depth_samples, c.resolution) == (224, 56, 64, 32)
    res = tmp_path / "res"
    evaluated = _run_group([sys.executable, "-m", "mva_tutorial", "evaluate", "--config",
                            "paper", "--data", data, "--methods", "ours", "--checkpoints",
                            str(runs), "--views", "4", "--limit", "1", "--out", str(res),
                            "--order-per-category", "0", "--quiet"], env, 900)
    assert evaluated.returncode == 0, evaluated.stderr[-3000:]
    assert (res / "iou.csv").is_file()
    ddp = _run_group([sys.executable, "-m", "torch.distributed.run", "--nproc_per_node=2",
                      "--master_port=29531", "-m", "mva_tutorial", "train", *common, "--out",
                      str(tmp_path / "ddp")], env, 1500)
    assert ddp.returncode == 0, ddp.stderr[-3000:]
    assert (tmp_path / "ddp" / "ours.pt").is_file()
    assert not list((tmp_path / "ddp").glob("params_rank*"))  # rank 0 alone writes
