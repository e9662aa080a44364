import json
import os
import subprocess
import sys

import pytest
import torch

from mva_tutorial.models.methods import build_model
from mva_tutorial.models.pretrained import checkpoint_digest, load_checkpoint, save_checkpoint
from mva_tutorial.training.run_config import TrainConfig
from mva_tutorial.training.train import train


def _cfg(**kw):
    base = dict(method="ours", config="tiny", steps=3, batch_size=2, val_every=3, val_objects=4)
    base.update(kw)
    return TrainConfig(**base)


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run")
    ckpt = train(_cfg(), out)
    return out, ckpt


def test_training_writes_checkpoint_and_log(tiny_run):
    out, ckpt = tiny_run
    assert ckpt.exists() and (out / "ours_last.pt").exists()
    log = [json.loads(line) for line in (out / "ours_log.jsonl").read_text().splitlines()]
    assert log[0]["event"] == "start"
    assert any("val_iou" in r for r in log) and any(r.get("event") == "threshold" for r in log)
    steps = [r for r in log if "loss" in r]
    assert steps and all(set(r) >= {"coord", "spurious", "vol", "view"} for r in steps
                         if r["stage"] == "joint")
    for r in steps:  # the logged loss is the weighted sum of the logged terms (weights 1 here)
        terms = [r[k] for k in ("coord", "spurious", "vol", "view") if k in r]
        assert r["loss"] == pytest.approx(sum(terms), rel=1e-5)
    model, meta = load_checkpoint(ckpt)
    assert meta["step"] == 3 and meta["method"] == "ours" and len(meta["manifest_hash"]) == 64
    assert 0 < float(model.threshold) < 1
    assert not model.training


def test_resume_continues(tiny_run, tmp_path):
    out, _ = tiny_run
    for name in ("ours_last.pt", "ours_log.jsonl"):
        (tmp_path / name).write_bytes((out / name).read_bytes())
    ckpt = train(_cfg(steps=5), tmp_path, resume=True)
    _, meta = load_checkpoint(ckpt)
    assert meta["step"] == 5
    log = [json.loads(line) for line in (tmp_path / "ours_log.jsonl").read_text().splitlines()]
    resumed = [r for r in log if r.get("event") == "resume"]
    assert len(resumed) == 1 and resumed[0]["step"] == 3  # the log says where it continued


def test_nosym_method_trains(tmp_path):
    ckpt = train(_cfg(method="ours_nosym", steps=2, val_every=2), tmp_path)
    model, _ = load_checkpoint(ckpt)
    assert model.config.types == ("identity",)


def test_types_option_trains_the_sixth_type(tmp_path):
    types = ("identity", "reflect_y", "rot2_z", "rot4_z", "rot_cont_z", "reflect_xy")
    ckpt = train(_cfg(steps=2, val_every=2, types=types), tmp_path)
    model, _ = load_checkpoint(ckpt)
    assert model.config.types == types
    assert model.encoder(torch.rand(1, 3, 32, 32), torch.ones(1, 1, 32, 32))["probs"].shape[1] == 6
    with pytest.raises(ValueError, match="no meaning for 'r2n2'"):
        train(_cfg(method="r2n2", steps=1, types=types), tmp_path)
    with pytest.raises(ValueError, match="types must be a non-empty subset"):
        train(_cfg(steps=1, types=("identity", "spin")), tmp_path)


def _sealed(ckpt: dict) -> dict:
    """``ckpt`` with its digest recomputed: the checks behind the digest see the edit."""
    return dict(ckpt, sha256=checkpoint_digest(ckpt))


def test_checkpoint_errors(tiny_run, tmp_path):
    _, ckpt = tiny_run
    state = torch.load(ckpt, weights_only=True)
    old = _sealed(dict(state, package_version="0.0.1"))
    torch.save(old, tmp_path / "old.pt")
    with pytest.raises(ValueError, match="saved by mva_tutorial 0.0.1"):
        load_checkpoint(tmp_path / "old.pt")
    # the tiny weights do not fit the default-size model
    other = _sealed(dict(state, model_config=build_model("ours").config.to_dict()))
    torch.save(other, tmp_path / "other.pt")
    with pytest.raises(ValueError, match="does not match"):
        load_checkpoint(tmp_path / "other.pt")
    (tmp_path / "junk.pt").write_bytes(b"not a checkpoint")
    with pytest.raises(ValueError, match="not a loadable checkpoint"):
        load_checkpoint(tmp_path / "junk.pt")
    with pytest.raises(FileNotFoundError):
        load_checkpoint(tmp_path / "missing.pt")
    # damaged weights: the checksum saved with them no longer matches
    damaged = dict(state, state_dict=dict(state["state_dict"]))
    key = next(k for k, v in damaged["state_dict"].items() if v.is_floating_point() and v.dim())
    damaged["state_dict"][key] = damaged["state_dict"][key] + 1
    torch.save(damaged, tmp_path / "damaged.pt")
    with pytest.raises(ValueError, match="corrupt"):
        load_checkpoint(tmp_path / "damaged.pt")
    # non-finite weights (a diverged run) under a valid checksum
    nan = dict(damaged, state_dict=dict(damaged["state_dict"]))
    nan["state_dict"][key] = nan["state_dict"][key] * float("nan")
    torch.save(_sealed(nan), tmp_path / "nan.pt")
    with pytest.raises(ValueError, match="non-finite weights"):
        load_checkpoint(tmp_path / "nan.pt")
    torch.save(_sealed({k: v for k, v in state.items() if k != "threshold"}),
               tmp_path / "partial.pt")
    with pytest.raises(ValueError, match=r"lacks \['threshold'\]"):
        load_checkpoint(tmp_path / "partial.pt")
    with pytest.raises(ValueError, match="not a torch device"):
        load_checkpoint(ckpt, device="gpu")
    if not torch.cuda.is_available():
        with pytest.raises(ValueError, match="CUDA is not available"):
            load_checkpoint(ckpt, device="cuda")


class _Evil:
    def __reduce__(self):
        return (print, ("code ran",))


def test_checkpoint_is_data_not_code(tmp_path):
    torch.save({"format": 1, "payload": _Evil()}, tmp_path / "evil.pt")
    with pytest.raises(ValueError, match="weights_only=True"):
        load_checkpoint(tmp_path / "evil.pt")


def test_save_is_atomic_and_half(tmp_path):
    model = build_model("ours", "tiny")
    path = save_checkpoint(model, tmp_path / "m.pt", method="ours", step=0)
    sd = torch.load(path, weights_only=True)["state_dict"]
    assert all(v.dtype == torch.float16 for v in sd.values() if v.is_floating_point() and v.dim())
    assert not list(tmp_path.glob("*.tmp"))


def test_unknown_method_and_negative_steps():
    with pytest.raises(ValueError, match="unknown method"):
        train(_cfg(method="nerf"), "/tmp/never")
    with pytest.raises(ValueError, match="pretrain_steps must be >= 0"):
        train(_cfg(pretrain_steps=-1), "/tmp/never")


@pytest.mark.slow
def test_ddp_two_gloo_processes_agree(tmp_path):
    env = dict(os.environ, OMP_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "torch.distributed.run", "--nproc_per_node=2",
           "--master_port=29517", "-m", "mva_tutorial", "train", "--config", "tiny", "--steps", "3",
           "--out", str(tmp_path), "--dump-params"]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr[-3000:]
    p0 = torch.load(tmp_path / "params_rank0.pt", weights_only=True)
    p1 = torch.load(tmp_path / "params_rank1.pt", weights_only=True)
    assert p0.keys() == p1.keys()
    init = build_model("ours", "tiny").state_dict()
    moved = False
    for k in p0:
        assert torch.equal(p0[k], p1[k]), f"ranks disagree on {k}"
        moved |= not torch.equal(p0[k].float(), init[k].float())
    assert moved, "parameters did not change during training"
    assert (tmp_path / "ours.pt").exists()


def _log(folder, method="ours"):
    return [json.loads(line) for line in (folder / f"{method}_log.jsonl").read_text().splitlines()]


def test_warmup_trains_only_the_per_pixel_network(tmp_path):
    """pretrain_steps of f_theta alone: the 3D UNet, occupancy head and renderer stay at their
    initial values, f_theta's coordinate heads move, and the log says which stage ran."""
    ckpt = train(_cfg(pretrain_steps=3, steps=0, val_every=1), tmp_path)
    model, meta = load_checkpoint(ckpt)
    torch.manual_seed(0)  # train's seed: the same initial weights
    init = dict(build_model("ours", "tiny").named_parameters())
    for k, v in model.named_parameters():
        same = torch.equal(v.detach().float(), init[k].detach().half().float())
        if k.startswith("encoder.") and "feat_head" not in k:
            assert not same, f"f_theta's {k} did not move during the warm-up"
        elif not k.startswith("encoder."):
            assert same, f"{k} moved, but the warm-up trains f_theta only"
    assert meta["step"] == 3
    log = _log(tmp_path)
    assert log[0]["warmup_steps"] == 3
    val = [r for r in log if "val_coord" in r]
    assert val and val[-1]["step"] == 3 and set(val[-1]) == {"step", "val_coord", "val_spurious"}
    assert any(r.get("event") == "warmup_done" for r in log)
    assert not any("val_iou" in r for r in log)  # no joint step ran


def test_warmup_then_joint_and_resume_across_stages(tmp_path):
    # select=False: the checkpoint is the last step's (selection: tests/test_selection.py)
    train(_cfg(pretrain_steps=2, steps=1, val_every=1, select=False), tmp_path)  # _last at 2, 3
    ckpt = train(_cfg(pretrain_steps=2, steps=3, val_every=1, select=False), tmp_path,
                 resume=True)
    _, meta = load_checkpoint(ckpt)
    assert meta["step"] == 5
    log = _log(tmp_path)
    assert [r["step"] for r in log if r.get("event") == "resume"] == [3]
    assert [r["step"] for r in log if "val_iou" in r] == [3, 4, 5]
    last = torch.load(tmp_path / "ours_last.pt", weights_only=True)
    assert {"warm_optimizer", "warm_scheduler"} <= set(last)


def test_r2n2_has_no_warmup(tmp_path):
    train(_cfg(method="r2n2", pretrain_steps=5, steps=1, val_every=1), tmp_path)
    log = _log(tmp_path, "r2n2")
    assert log[0]["warmup_steps"] == 0 and not any("val_coord" in r for r in log)


def test_a_resume_file_holds_where_the_batches_and_the_random_draws_stopped(tiny_run):
    """A resumed run continues the batch order and the random draws where the run stopped
    (not the first steps' again, not reseeded): tests/test_resume_state.py shows it ends
    bit-identical to a run never stopped."""
    out, _ = tiny_run
    state = torch.load(out / "ours_last.pt", weights_only=True)
    assert set(state["batches"]) == {"warm", "joint"}
    assert {"torch", "numpy", "python", "generators"} <= set(state["rng"])
    assert state["train_config"]["seed"] == 0 and state["step"] == 3


def test_a_damaged_resume_file_is_named(tiny_run, tmp_path):
    out, _ = tiny_run
    (tmp_path / "ours_last.pt").write_bytes((out / "ours_last.pt").read_bytes()[:5000])
    with pytest.raises(ValueError, match="not a loadable resume file"):
        train(_cfg(steps=4), tmp_path, resume=True)
    # ours' resume file where ours_nosym's should be
    (tmp_path / "ours_nosym_last.pt").write_bytes((out / "ours_last.pt").read_bytes())
    with pytest.raises(ValueError, match=r"another config \(method 'ours' -> 'ours_nosym'\)"):
        train(_cfg(method="ours_nosym", steps=4), tmp_path, resume=True)


def test_cli_user_errors_are_one_line(capsys):
    from mva_tutorial.training.train import main

    assert main(["--config", "tiny", "--steps", "-1", "--out", "/tmp/unused"]) == 2
    assert "error: steps and pretrain_steps must be >= 0" in capsys.readouterr().err
    assert main(["--config", "tiny", "--types", "identity,rot3_z", "--out", "/tmp/unused"]) == 2
    assert "types" in capsys.readouterr().err


def test_loss_weights_are_applied_to_the_logged_loss(tmp_path):
    """A non-default TrainConfig.weights reaches the optimised loss: the logged loss is
    sum(weight * term) with the given weights, in the warm-up and the joint stage alike."""
    w = {"coord": 2.0, "spurious": 0.5, "vol": 3.0, "view": 0.25}
    train(_cfg(steps=10, pretrain_steps=15, val_every=100, weights=w), tmp_path)
    log = [json.loads(line) for line in (tmp_path / "ours_log.jsonl").read_text().splitlines()]
    steps = [r for r in log if "loss" in r]
    assert {r["stage"] for r in steps} == {"warmup", "joint"}
    for r in steps:
        want = sum(w[k] * r[k] for k in w if k in r)
        assert r["loss"] == pytest.approx(want, rel=1e-5), r


def test_validation_figures_equal_the_evaluation_on_the_same_objects():
    """The logged val_iou / val_l1x100 are the evaluation's IoU and L1 x100 on the first
    ``val_objects`` validation objects, and val_coord is L_c on them (single batch here)."""
    from mva_tutorial.data import MVADataset
    from mva_tutorial.evaluation import evaluate_model
    from mva_tutorial.models.methods import warmup_loss
    from mva_tutorial.training.validation import validate, validate_warmup

    torch.manual_seed(0)
    model = build_model("ours", "tiny")
    val = MVADataset("val", 4, 5, config="tiny")
    got = validate(model, val, "cpu", 3)
    ref = evaluate_model(model.eval(), val, limit=3)
    assert got["val_iou"] == pytest.approx(sum(ref["iou"]) / 3, abs=1e-6)
    assert got["val_l1x100"] == pytest.approx(sum(ref["l1x100"]) / 3, rel=1e-5)
    warm = warmup_loss("ours", model)
    got = validate_warmup(warm, val, "cpu", 3, batch_size=3)
    batch = torch.utils.data.default_collate([val[i] for i in range(3)])
    with torch.no_grad():
        terms = warm(batch)
    assert got["val_coord"] == pytest.approx(float(terms["coord"]), rel=1e-5)
    assert got["val_spurious"] == pytest.approx(float(terms["spurious"]), rel=1e-5)


_RUN = ("ours.pt", "ours_log.jsonl", "ours_last.pt")


def test_a_new_run_never_replaces_a_finished_one(tiny_run, tmp_path, capsys):
    """Without --resume or --overwrite, an --out holding any file of a run is refused before
    anything is written; each file alone is enough."""
    from mva_tutorial.training.train import main

    out, _ = tiny_run
    for name in _RUN:
        (tmp_path / name).write_bytes((out / name).read_bytes())
    before = {name: (tmp_path / name).read_bytes() for name in _RUN}
    with pytest.raises(FileExistsError, match="--resume to continue it, --overwrite to replace"):
        train(_cfg(steps=1, val_every=1), tmp_path)
    assert {name: (tmp_path / name).read_bytes() for name in _RUN} == before
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(_RUN)
    for name in _RUN + ("ours_log.running.jsonl",):
        alone = tmp_path / f"only_{name}"
        alone.mkdir()
        (alone / name).write_bytes(b"x")
        with pytest.raises(FileExistsError, match=name.replace(".", r"\.")):
            train(_cfg(steps=1), alone)
    assert main(["--config", "tiny", "--steps", "1", "--out", str(tmp_path)]) == 2
    err = capsys.readouterr().err
    assert "already holds" in err and "Traceback" not in err


def test_overwrite_keeps_the_old_run_until_the_new_checkpoint(tiny_run, tmp_path, monkeypatch):
    """--overwrite logs beside the old log; a run that fails before its checkpoint leaves the
    old checkpoint, log and resume file whole; a run that finishes replaces them."""
    import mva_tutorial.training.train as train_module

    out, _ = tiny_run
    for name in _RUN:
        (tmp_path / name).write_bytes((out / name).read_bytes())
    before = {name: (tmp_path / name).read_bytes() for name in ("ours.pt", "ours_log.jsonl",
                                                                "ours_last.pt")}

    def failing_save(*args, **kwargs):
        raise OSError("disk full")

    monkeypatch.setattr(train_module, "save_checkpoint", failing_save)
    with pytest.raises(OSError, match="disk full"):
        train(_cfg(steps=1, val_every=1), tmp_path, overwrite=True)
    assert {n: (tmp_path / n).read_bytes() for n in before} == before
    assert (tmp_path / "ours.overwrite_log.running.jsonl").exists()  # the failed run's own
    monkeypatch.undo()
    ckpt = train(_cfg(steps=1, val_every=1), tmp_path, overwrite=True)
    _, meta = load_checkpoint(ckpt)
    assert meta["step"] == 1
    log = _log(tmp_path)
    assert log[0]["event"] == "start" and log[0]["config"]["steps"] == 1
    assert [r["event"] for r in log if "event" in r].count("start") == 1
    assert not (tmp_path / "ours_log.running.jsonl").exists()
    assert not list(tmp_path.glob("ours.overwrite*"))  # its files took the old ones' place
    assert torch.load(tmp_path / "ours_last.pt", weights_only=True)["step"] == 1


def test_train_views_accepts_the_papers_four_and_a_range(tmp_path, capsys):
    from mva_tutorial.training.run_config import check_train_views
    from mva_tutorial.training.train import main

    assert check_train_views("4") == (4, 4) and check_train_views("1-5") == (1, 5)
    assert check_train_views((2, 3)) == (2, 3)
    for bad in ("0", "6", "5-1", "x", (1, 6), (True, 2)):
        with pytest.raises(ValueError, match="train views must be K or LO-HI"):
            check_train_views(bad)
    assert main(["--config", "tiny", "--train-views", "0-9", "--out", str(tmp_path)]) == 2
    assert "train views must be" in capsys.readouterr().err
    train(_cfg(steps=2, val_every=2, train_views=(4, 4)), tmp_path)
    start = _log(tmp_path)[0]
    assert start["config"]["train_views"] == [4, 4] and start["config"]["n_novel"] == 5
    assert start["cpu_capability"] == torch.backends.cpu.get_cpu_capability()
    assert start["commit"] is None or len(start["commit"].split("-")[0]) == 40


def test_setup_run_builds_the_state_and_logs_the_start(tmp_path):
    """setup_run: step 0, both stages' optimisers, the start record, nothing trained yet."""
    from mva_tutorial.training.run_state import setup_run

    state = setup_run(_cfg(pretrain_steps=2, steps=3), tmp_path)
    assert (state.step, state.n_warm, state.total, state.views) == (0, 2, 5, (4, 4))
    assert state.warm is not None and set(state.states) == {
        "optimizer", "scheduler", "warm_optimizer", "warm_scheduler"}
    assert state.cfg.weights is not None and state.model.training
    assert not state.files["checkpoint"].exists() and not state.files["last"].exists()
    (start,) = _log_lines(state.log_path)
    assert start["event"] == "start" and start["step"] == 0 and start["warmup_steps"] == 2
    assert start["config"]["config"] == "tiny"


def test_setup_run_takes_the_alias_and_refuses_an_unknown_preset(tmp_path):
    from mva_tutorial.training.run_state import setup_run

    with pytest.raises(ValueError, match="unknown config 'huge'"):
        setup_run(_cfg(config="huge"), tmp_path / "a")
    assert not (tmp_path / "a").exists()  # refused before --out is made
    assert TrainConfig.from_preset("small").config == "reduced"


def test_run_steps_runs_n_steps_then_the_rest(tmp_path):
    """run_steps(max_steps=n) advances n steps (the warm-up first); a second call finishes."""
    from mva_tutorial.training.run_state import setup_run
    from mva_tutorial.training.train import run_steps

    state = setup_run(_cfg(pretrain_steps=2, steps=3), tmp_path)
    assert run_steps(state, max_steps=3) is state and state.step == 3
    assert state.files["last"].exists()  # the warm-up's end validated and saved
    run_steps(state)
    assert state.step == state.total == 5
    log = _log_lines(state.log_path)
    assert [r["event"] for r in log if "event" in r] == ["start", "selected", "warmup_done"]
    assert [r["stage"] for r in log if "stage" in r] == ["joint"]  # the record at the last step
    assert log[-1]["step"] == 5 and "val_iou" in log[-1]
    assert not state.files["checkpoint"].exists()


def test_finish_run_writes_the_checkpoint_and_the_finished_log(tmp_path):
    from mva_tutorial.training.run_state import setup_run
    from mva_tutorial.training.train import finish_run, run_steps

    state = run_steps(setup_run(_cfg(steps=2, val_every=2), tmp_path))
    ckpt = finish_run(state)
    assert ckpt == tmp_path / "ours.pt" and not state.log_path.exists()
    model, saved = load_checkpoint(ckpt)
    assert saved["step"] == 2 and saved["train_config"]["steps"] == 2
    assert float(model.threshold) == saved["threshold"]
    events = [r.get("event") for r in _log_lines(tmp_path / "ours_log.jsonl")]
    assert events[0] == "start" and events[-2:] == ["threshold", "done"]


def _log_lines(path):
    return [json.loads(line) for line in path.read_text().splitlines()]


def test_a_huge_width_in_a_redigested_checkpoint_is_refused_before_allocating(tiny_run, tmp_path):
    """An edited config (unet3d_widths with a 100,000-channel level) under a recomputed digest:
    refused by name, in a child whose address space allows 1 GiB more than it starts with, so
    building the model for real (gigabytes for its first tensor) would fail otherwise."""
    _, ckpt = tiny_run
    state = torch.load(ckpt, weights_only=True)
    cfg = dict(state["model_config"], unet3d_widths=[8, 100_000])
    torch.save(_sealed(dict(state, model_config=cfg)), tmp_path / "huge.pt")
    code = (
        "import resource, re, sys, torch\n"
        "from mva_tutorial.models.pretrained import load_checkpoint\n"
        "vm = int(re.search(r'VmSize:\\s+(\\d+)', open('/proc/self/status').read()).group(1))\n"
        "limit = vm * 1024 + 2 ** 30\n"
        "resource.setrlimit(resource.RLIMIT_AS, (limit, limit))\n"
        "try:\n"
        "    load_checkpoint(sys.argv[1])\n"
        "except ValueError as e:\n"
        "    print('refused:', e)\n")
    out = subprocess.run([sys.executable, "-c", code, str(tmp_path / "huge.pt")],
                         capture_output=True, text=True, timeout=120)
    assert out.returncode == 0, out.stderr[-2000:]
    assert "refused:" in out.stdout and "does not match its weights" in out.stdout
    assert "unet3d" in out.stdout


@pytest.mark.slow
def test_a_full_disk_is_one_line_and_exit_2(tmp_path):
    """Training into a 64 KiB tmpfs: the first file that does not fit ends the run with
    ``error: no space left on MOUNT while writing PATH`` and exit 2, no traceback and no
    temporary file left (skipped where this process cannot mount a tmpfs)."""
    from _full_disk import full_tmpfs

    with full_tmpfs(tmp_path, fill=False) as full:
        out = subprocess.run([sys.executable, "-m", "mva_tutorial", "train", "--config", "tiny",
                              "--out", str(full / "run")], capture_output=True, text=True,
                             timeout=300, env={**os.environ, "TQDM_DISABLE": "1"})
        lines = [x for x in out.stderr.replace("\r", "\n").splitlines() if x.strip()]
        assert out.returncode == 2, out.stderr[-2000:]
        assert "Traceback" not in out.stderr
        assert lines[-1].startswith(f"mva-tutorial train: error: no space left on {full} "
                                    f"while writing {full / 'run'}/"), lines[-1]
        assert not [p.name for p in (full / "run").iterdir() if p.name.startswith(".")]
