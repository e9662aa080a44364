import json

import pytest
import torch

from mva_tutorial.training.run_config import TrainConfig
from mva_tutorial.training.selection import BestState, joint_score, warmup_score
from mva_tutorial.training.train import train


def _net(value: float) -> torch.nn.Linear:
    net = torch.nn.Linear(2, 1)
    with torch.no_grad():
        net.weight.fill_(value)
    return net


def test_offer_keeps_the_lowest_score_of_a_stage_and_restores_it(tmp_path):
    best = BestState(tmp_path / "m_best.pt")
    assert best.step("joint") is None and best.restore("joint", _net(0.0)) is None
    assert best.offer("joint", 10, -0.40, _net(1.0))
    assert not best.offer("joint", 20, -0.30, _net(2.0))  # worse: not kept
    assert not best.offer("joint", 25, -0.40, _net(2.5))  # a tie keeps the earlier state
    assert best.offer("joint", 30, -0.50, _net(3.0))
    assert not best.offer("joint", 40, float("nan"), _net(4.0))  # never a non-finite score
    target = _net(0.0)
    assert best.restore("joint", target) == 30 and torch.all(target.weight == 3.0)


def test_a_stage_never_restores_the_other_stages_state(tmp_path):
    best = BestState(tmp_path / "m_best.pt")
    best.offer("warmup", 5, 0.9, _net(1.0))
    assert best.step("joint") is None and best.step("warmup") == 5
    assert best.offer("joint", 8, 0.0, _net(2.0))  # the first joint offer replaces it
    assert best.step("warmup") is None and best.step("joint") == 8
    best.clear()
    assert not best.path.exists() and best.step("joint") is None
    with pytest.raises(ValueError, match="stage must be one of"):
        best.step("final")


def test_a_damaged_best_file_is_a_clear_error(tmp_path):
    path = tmp_path / "m_best.pt"
    path.write_bytes(b"not a torch file")
    with pytest.raises(ValueError, match="not a readable best-state file"):
        BestState(path).step("joint")


def test_scores():
    assert warmup_score({"val_coord": 0.25, "val_spurious": 0.5}) == 0.75
    assert joint_score({"val_iou": 0.6}) == -0.6
    with pytest.raises(ValueError):
        warmup_score({})


def _run(tmp_path, select: bool):
    cfg = TrainConfig(method="dnp", config="tiny", steps=6, pretrain_steps=8, batch_size=2,
                      val_every=2, val_objects=4, select=select)
    ckpt = train(cfg, tmp_path)
    log = [json.loads(line) for line in (tmp_path / "dnp_log.jsonl").read_text().splitlines()]
    return ckpt, log


def test_training_selects_the_best_validated_state_of_each_stage(tmp_path):
    """The warm-up ends with the state of its lowest validated terms and the checkpoint holds
    the joint state of the highest validation IoU (its step in the checkpoint and the log)."""
    ckpt, log = _run(tmp_path, select=True)
    warm = {r["step"]: sum(v for k, v in r.items() if k.startswith("val_"))
            for r in log if "val_pose" in r}
    joint = {r["step"]: r["val_iou"] for r in log if "val_iou" in r}
    selected = {r["selected_stage"]: r["step"] for r in log if r.get("event") == "selected"}
    assert selected["warmup"] == min(warm, key=lambda s: (warm[s], s))
    assert selected["joint"] == max(joint, key=lambda s: (joint[s], -s))
    saved = torch.load(ckpt, map_location="cpu", weights_only=False)
    assert saved["step"] == selected["joint"]
    best = torch.load(tmp_path / "dnp_best.pt", map_location="cpu", weights_only=True)
    assert best["step"] == selected["joint"]
    for k, v in best["state_dict"].items():
        if k != "threshold":  # the checkpoint's threshold is chosen after the selection
            # checkpoints store float weights as float16 (pretrained.save_checkpoint)
            w = v.to(saved["state_dict"][k].dtype) if v.is_floating_point() else v
            assert torch.equal(saved["state_dict"][k], w), k


def test_no_select_keeps_the_last_state(tmp_path):
    ckpt, log = _run(tmp_path, select=False)
    assert not any(r.get("event") == "selected" for r in log)
    assert torch.load(ckpt, map_location="cpu", weights_only=False)["step"] == 14


def test_a_warmup_only_run_saves_the_selected_warmup_step(tmp_path):
    cfg = TrainConfig(method="dnp", config="tiny", steps=0, pretrain_steps=8, batch_size=2,
                      val_every=1, val_objects=4)  # warm-up validated at steps 4 and 8
    ckpt = train(cfg, tmp_path)
    log = [json.loads(line) for line in (tmp_path / "dnp_log.jsonl").read_text().splitlines()]
    selected = [r["step"] for r in log if r.get("event") == "selected"]
    assert len(selected) == 1
    assert torch.load(ckpt, map_location="cpu", weights_only=False)["step"] == selected[0]


def test_a_resume_forgets_a_best_state_of_steps_it_trains_again(tmp_path):
    """A best state written after the resume file (a crash between the two) is dropped."""
    from mva_tutorial.training.run_state import setup_run

    cfg = TrainConfig(method="ours", config="tiny", steps=2, pretrain_steps=2, batch_size=2,
                      val_every=1, val_objects=4)
    train(cfg, tmp_path)
    torch.save({"stage": "joint", "step": 99, "score": -1.0, "state_dict": {}},
               tmp_path / "ours_best.pt")
    state = setup_run(cfg, tmp_path, resume=True)  # the resume file is at step 4
    assert state.step == 4 and not (tmp_path / "ours_best.pt").exists()


def test_a_damaged_best_file_is_reported_when_the_run_resumes(tmp_path):
    from mva_tutorial.training.run_state import setup_run

    cfg = TrainConfig(method="ours", config="tiny", steps=1, pretrain_steps=0, batch_size=2,
                      val_every=1, val_objects=4)
    train(cfg, tmp_path)
    (tmp_path / "ours_best.pt").write_bytes(b"garbage")
    with pytest.raises(ValueError, match="(?s)not a readable best-state file.*delete it"):
        setup_run(cfg, tmp_path, resume=True)
