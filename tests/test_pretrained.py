"""Checkpoint verification: the digest covers the weights and the config, and is required."""

import shutil

import pytest
import torch

from mva_tutorial.models.methods import METHODS, build_model
from mva_tutorial.models.pretrained import (
    CHECKPOINT_FORMAT,
    checkpoint_digest,
    load_checkpoint,
    save_checkpoint,
    state_digest,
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


def test_another_format_is_refused_with_what_to_do(tiny_ckpt, tmp_path):
    ckpt = torch.load(tiny_ckpt, weights_only=True)
    old = {k: v for k, v in ckpt.items() if k != "sha256"}
    old.update(format=1, state_sha256=state_digest(old["state_dict"]))
    torch.save(old, tmp_path / "v1.pt")
    with pytest.raises(ValueError, match=f"format 1, this package reads format "
                                         f"{CHECKPOINT_FORMAT}; retrain it"):
        load_checkpoint(tmp_path / "v1.pt")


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


def test_a_config_without_its_occlusion_field_never_loads_as_another_network(tmp_path):
    """A config missing a field takes the field's default; for the renderer's occlusion network
    that default ("ray") has other weights than "local", so such a file is refused by its
    shapes, never loaded as the wrong network."""
    from mva_tutorial.models.pretrained import DIGEST_KEY, checkpoint_digest

    model = build_model("ours", "tiny", occlusion="local")
    path = save_checkpoint(model, tmp_path / "ours.pt", "ours", 1)
    ckpt = torch.load(path, map_location="cpu", weights_only=True)
    del ckpt["model_config"]["occlusion"]
    ckpt[DIGEST_KEY] = checkpoint_digest(ckpt)
    torch.save(ckpt, path)
    with pytest.raises(ValueError):
        load_checkpoint(path)
    assert build_model("ours", "tiny").config.occlusion == "ray"  # the default
