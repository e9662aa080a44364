import json

import torch

from mva_tutorial.models.methods import build_model
from mva_tutorial.models.pretrained import save_checkpoint
from mva_tutorial.training.run_config import TrainConfig
from mva_tutorial.training.run_records import records_markdown, run_record, run_records
from mva_tutorial.training.train import train


def test_a_trained_run_records_its_protocol(tmp_path):
    cfg = TrainConfig(method="ours", config="tiny", steps=2, pretrain_steps=2, batch_size=2,
                      val_every=1, val_objects=4)
    ckpt = train(cfg, tmp_path)
    r = run_record(ckpt)
    assert r["method"] == "ours" and r["train_views"] == "4" and r["n_novel"] == 5
    assert (r["warmup_steps"], r["joint_steps"]) == (2, 2) and r["occlusion"] == "ray"
    assert r["cpu"] == torch.backends.cpu.get_cpu_capability() and r["minutes"] is not None
    assert set(r["selected"]) == {"warmup", "joint"} and r["step"] == r["selected"]["joint"]
    table = records_markdown(run_records(tmp_path, ["ours", "dnp"]))  # no dnp: one row
    assert table.count("\n") == 2 and "| ours | 4 | 5 | 2 | 2 |" in table


def test_a_checkpoint_without_log_or_new_fields(tmp_path):
    """A checkpoint of the 1-5 variant without a log: no CPU, no minutes; a cut-off log line
    is skipped."""
    model = build_model("r2n2", "tiny")
    path = save_checkpoint(model, tmp_path / "r2n2.pt", "r2n2", 7,
                           train_config=TrainConfig(method="r2n2", train_views=(1, 5)))
    r = run_record(path)
    assert (r["train_views"], r["step"], r["cpu"], r["minutes"]) == ("1-5", 7, "?", None)
    (tmp_path / "r2n2_log.jsonl").write_text(json.dumps({"event": "done", "seconds": 60}) +
                                             "\n{cut off")
    assert run_record(path)["minutes"] == 1.0
    assert records_markdown([]) == ""


def test_a_resumed_run_counts_the_minutes_of_every_piece(tmp_path):
    cfg = TrainConfig(method="ours", config="tiny", steps=1, pretrain_steps=2, batch_size=2,
                      val_every=1, val_objects=4)
    train(cfg, tmp_path)
    log = [json.loads(x) for x in (tmp_path / "ours_log.jsonl").read_text().splitlines()]
    first = next(r["seconds"] for r in log if r.get("event") == "done")
    more = TrainConfig(**{**cfg.__dict__, "steps": 3})
    train(more, tmp_path, resume=True)
    log = [json.loads(x) for x in (tmp_path / "ours_log.jsonl").read_text().splitlines()]
    done = [r["seconds"] for r in log if r.get("event") == "done"]
    assert len(done) == 2 and done[-1] > first  # the second piece adds to the first
    r = run_record(tmp_path / "ours.pt")
    assert r["minutes"] == round(done[-1] / 60, 1) and r["joint_steps"] == 3


def test_a_method_without_warmup_records_none(tmp_path):
    """3D-R2N2's train_config may carry pretrain_steps (the preset's); it has no warm-up."""
    model = build_model("r2n2", "tiny")
    path = save_checkpoint(model, tmp_path / "r2n2.pt", "r2n2", 3,
                           train_config=TrainConfig(method="r2n2", pretrain_steps=5000))
    assert run_record(path)["warmup_steps"] == 0
