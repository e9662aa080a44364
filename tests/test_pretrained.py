"""Checkpoint verification: the digest covers the weights and the config, and is required."""

import shutil

import pytest
import torch

from mva_tutorial.models.methods import METHODS, build_model
from mva_tutorial.models.pretrained import (
    CHECKPOINT_FORMAT,
    checkpoint_digest,
    load_checkpoint,
    main,
    save_checkpoint,
    state_digest,
    upgrade_checkpoint,
)
from mva_tutorial.paths import checkpoint_dir

# the shipped checkpoints: not a run's resume or best-state file (git-ignored, not shipped)
SHIPPED = sorted(p for p in checkpoint_dir().glob("*.pt")
                 if not p.stem.endswith(("_last", "_best")))


@pytest.fixture()
def tiny_ckpt(tmp_path):
    torch.manual_seed(0)
    return save_checkpoint(build_model("ours", "tiny"), tmp_path / "ours.pt", method="ours",
                           step=3)


def test_every_shipped_checkpoint_carries_a_valid_digest():
    assert SHIPPED, "no shipped checkpoints found"
    for path in SHIPPED:
        ckpt = torch.load(path, weights_only=True)
        assert ckpt["format"] == CHECKPOINT_FORMAT and ckpt["sha256"] == checkpoint_digest(ckpt)
        assert ckpt["method"] in METHODS


def test_flipped_bytes_in_a_shipped_checkpoint_never_load(tmp_path):
    """50 bytes flipped inside the weights of ours.pt: refused, not a silently other model."""
    path = tmp_path / "ours.pt"
    shutil.copyfile(checkpoint_dir() / "ours.pt", path)
    raw = bytearray(path.read_bytes())
    start = len(raw) // 2
    for i in range(start, start + 50):
        raw[i] ^= 0x5A
    path.write_bytes(bytes(raw))
    with pytest.raises(ValueError, match="corrupt|not a loadable checkpoint"):
        load_checkpoint(path)


@pytest.mark.parametrize("field, value", [
    ("threshold", 0.9), ("step", 7), ("method", "ours_nosym"),
    ("model_config", "grid"), ("model_config", "types"),
])
def test_an_edited_config_is_refused(tiny_ckpt, tmp_path, field, value):
    ckpt = torch.load(tiny_ckpt, weights_only=True)
    if field == "model_config":
        cfg = dict(ckpt["model_config"])
        cfg[value] = 64 if value == "grid" else ["identity"]
        ckpt["model_config"] = cfg
    else:
        ckpt[field] = value
    torch.save(ckpt, tmp_path / "edited.pt")
    with pytest.raises(ValueError, match="corrupt: its weights or config"):
        load_checkpoint(tmp_path / "edited.pt")


def test_the_digest_is_required(tiny_ckpt, tmp_path):
    ckpt = torch.load(tiny_ckpt, weights_only=True)
    del ckpt["sha256"]
    torch.save(ckpt, tmp_path / "nodigest.pt")
    with pytest.raises(ValueError, match="carries no checksum"):
        load_checkpoint(tmp_path / "nodigest.pt")


def test_format_1_is_refused_with_the_upgrade_command_and_upgrades(tiny_ckpt, tmp_path, capsys):
    ckpt = torch.load(tiny_ckpt, weights_only=True)
    old = {k: v for k, v in ckpt.items() if k != "sha256"}
    old.update(format=1, state_sha256=state_digest(old["state_dict"]))
    torch.save(old, tmp_path / "v1.pt")
    with pytest.raises(ValueError, match="format 1.*mva_tutorial.models.pretrained upgrade"):
        load_checkpoint(tmp_path / "v1.pt")
    assert main(["upgrade", str(tmp_path / "v1.pt")]) == 0
    model, meta = load_checkpoint(tmp_path / "v1.pt")
    assert meta["format"] == CHECKPOINT_FORMAT and meta["step"] == 3
    sd = torch.load(tiny_ckpt, weights_only=True)["state_dict"]
    assert all(torch.equal(sd[k], meta["state_dict"][k]) for k in sd)
    # a format-1 file whose weights no longer match their own checksum is not upgraded
    bad = dict(old, state_dict=dict(old["state_dict"]))
    key = next(k for k, v in bad["state_dict"].items() if v.is_floating_point() and v.dim())
    bad["state_dict"][key] = bad["state_dict"][key] + 1
    torch.save(bad, tmp_path / "bad.pt")
    with pytest.raises(ValueError, match="cannot be upgraded"):
        upgrade_checkpoint(tmp_path / "bad.pt")
    assert main(["upgrade", str(tmp_path / "bad.pt")]) == 2
    assert "cannot be upgraded" in capsys.readouterr().err


def test_checkpoint_files_get_the_umask_mode(tmp_path):
    import os

    old = os.umask(0o027)
    try:
        path = save_checkpoint(build_model("ours", "tiny"), tmp_path / "m.pt", method="ours",
                               step=0)
    finally:
        os.umask(old)
    assert path.stat().st_mode & 0o777 == 0o640


def test_load_pretrained_gives_the_shipped_model_in_eval_mode_with_its_threshold():
    import mva_tutorial

    model = mva_tutorial.load_pretrained("ours")
    ckpt = torch.load(checkpoint_dir() / "ours.pt", weights_only=True)
    assert not model.training and float(model.threshold) == pytest.approx(ckpt["threshold"])


def test_load_pretrained_refuses_an_unknown_name_with_the_known_ones():
    from mva_tutorial.models.pretrained import load_pretrained

    with pytest.raises(ValueError, match="unknown pretrained model 'nope'.*ours"):
        load_pretrained("nope")


def test_train_command_is_the_reduced_training_of_the_method():
    from mva_tutorial.models.pretrained import train_command

    assert train_command("r2n2", "runs") == ("python -m mva_tutorial train --method r2n2 "
                                             "--config reduced --out runs")


def test_run_files_and_the_out_folder_check(tmp_path):
    from mva_tutorial.models.pretrained import check_out_folder, run_files

    files = run_files(tmp_path, "dnp")
    assert {k: p.name for k, p in files.items()} == {
        "checkpoint": "dnp.pt", "log": "dnp_log.jsonl",
        "running_log": "dnp_log.running.jsonl", "last": "dnp_last.pt", "best": "dnp_best.pt"}
    check_out_folder(tmp_path, "dnp")  # an empty folder: a new run may start
    files["log"].write_text("")
    with pytest.raises(FileExistsError, match="dnp_log.jsonl.*--resume"):
        check_out_folder(tmp_path, "dnp")
    check_out_folder(tmp_path, "dnp", overwrite=True)
    check_out_folder(tmp_path, "dnp", resume=True, overwrite=True)  # continues an --overwrite run


def test_a_resume_file_round_trips_and_refuses_another_config(tmp_path):
    from mva_tutorial.models.pretrained import load_resume, save_resume

    torch.manual_seed(0)
    model = build_model("ours", "tiny")
    opt = torch.optim.Adam(model.parameters())
    sched = torch.optim.lr_scheduler.LambdaLR(opt, lambda s: 1.0)
    path = save_resume(tmp_path / "ours_last.pt", model, {"optimizer": opt, "scheduler": sched}, 7)
    fresh = build_model("ours", "tiny")
    opt2 = torch.optim.Adam(fresh.parameters())
    sched2 = torch.optim.lr_scheduler.LambdaLR(opt2, lambda s: 1.0)
    assert load_resume(path, fresh, {"optimizer": opt2, "scheduler": sched2}, "cpu", "run") == 7
    assert all(torch.equal(a, b) for a, b in zip(model.state_dict().values(),
                                                 fresh.state_dict().values()))
    other = build_model("ours_nosym", "tiny")
    with pytest.raises(ValueError, match="another model config"):
        load_resume(path, other, {}, "cpu", "run")


def test_a_checkpoint_without_an_occlusion_field_loads_as_local(tmp_path):
    """Checkpoints written before the occlusion field hold the "local" occlusion network."""
    from mva_tutorial.models.pretrained import DIGEST_KEY, checkpoint_digest

    model = build_model("ours", "tiny", occlusion="local")
    path = save_checkpoint(model, tmp_path / "ours.pt", "ours", 1)
    ckpt = torch.load(path, map_location="cpu", weights_only=True)
    del ckpt["model_config"]["occlusion"]
    ckpt[DIGEST_KEY] = checkpoint_digest(ckpt)
    torch.save(ckpt, path)
    loaded, _ = load_checkpoint(path)
    assert loaded.config.occlusion == "local" and len(loaded.renderer.score_net.context) == 0
    assert build_model("ours", "tiny").config.occlusion == "ray"  # the default
