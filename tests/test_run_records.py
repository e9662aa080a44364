import json

import torch

from mva_tutorial.methods import build_model
from mva_tutorial.pretrained import save_checkpoint
from mva_tutorial.run_config import TrainConfig
from mva_tutorial.run_records import records_markdown, run_record, run_records
from mva_tutorial.train import train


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
