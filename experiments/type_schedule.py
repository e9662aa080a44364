"""The type schedule, measured at the end of f_theta's warm-up (issue 32).

The warm-up of ``ours`` (``reduced`` preset: 5,000 steps of L_c + L_s, K = 4) is the part of the
recipe where the type probabilities are decided. Two modes:

``watch RUN_DIR OUT``: waits until the run in ``RUN_DIR`` logs ``warmup_done`` and copies its
resume file (``ours_last.pt``, which then holds the warm-up's selected state) to ``OUT``
before the first joint validation replaces it. Run beside the documented training command::

    python -m mva_tutorial.train --method ours --config reduced --out data_small/checkpoints \
        --overwrite &
    python experiments/type_schedule.py watch data_small/checkpoints runs/ours_warmup_end.pt

``audit FILE``: the type audit (``python -m mva_tutorial.analysis types``) of the f_theta held
in a resume file (or a checkpoint), on the validation split, with L_s weighted 1 as trained::

    python experiments/type_schedule.py audit runs/ours_warmup_end.pt \
        > experiments/type_schedule_warmup_end.log

``head FILE [--steps N]``: from the f_theta of a resume file (the end of the uniform part),
the probability head zeroed and trained alone on L_c + L_s, the rest frozen, then the audit::

    python experiments/type_schedule.py head runs/ours_uniform_end.pt --steps 500 \
        > experiments/type_schedule_head_only.log

``warmup --uniform-types F``: a warm-up-only run (``--steps 0``) with that share of the
warm-up with P held uniform (0: the plain warm-up), then its audit::

    python experiments/type_schedule.py warmup --uniform-types 0

The first line of every log names the commit the script ran at.
"""

from __future__ import annotations

import argparse
import json
import shutil
import subprocess
import sys
import time
from pathlib import Path

import torch

from mva_tutorial.data import MVADataset
from mva_tutorial.methods import METHODS
from mva_tutorial.paths import source_commit
from mva_tutorial.type_report import format_report, report_checkpoint, type_report


def header(**kw) -> None:
    extra = "  ".join(f"{k} {v}" for k, v in kw.items())
    print(f"commit {source_commit()}  cpu {torch.backends.cpu.get_cpu_capability()}  {extra}",
          flush=True)


def watch(run_dir: Path, out: Path, poll: float = 2.0) -> None:
    log = run_dir / "ours_log.running.jsonl"
    while True:
        if log.exists():
            for line in log.read_text().splitlines():
                rec = json.loads(line)
                if rec.get("event") == "warmup_done":
                    out.parent.mkdir(parents=True, exist_ok=True)
                    shutil.copyfile(run_dir / "ours_last.pt", out)
                    print(f"copied the warm-up's end (step {rec['step']}) to {out}", flush=True)
                    return
        time.sleep(poll)


def audit(path: Path) -> None:
    state = torch.load(path, map_location="cpu", weights_only=True)
    header(file=path.name, step=state.get("step"))
    if "model" not in state:  # a checkpoint: the command's own audit
        print(format_report(report_checkpoint(path, "val")))
        return
    spec = METHODS["ours"]
    model = spec.model_class(spec.config_class.from_dict(state["model_config"]))
    model.load_state_dict(state["model"])
    ds = MVADataset("val", 4, 0, config="small")
    print(format_report(type_report(model.eval(), (ds[i] for i in range(len(ds))))))


def head_only(path: Path, steps: int, lr: float) -> None:
    """From a resume file's f_theta: zero the probability head and train it alone (trunk and
    coordinate heads frozen) on L_c + L_s for ``steps`` steps of the training split, then
    audit. What the second part of the schedule does when only the head may move."""
    from torch.utils.data import DataLoader

    from mva_tutorial.methods import warmup_loss

    state = torch.load(path, map_location="cpu", weights_only=True)
    header(file=path.name, step=state.get("step"), head_only_steps=steps, lr=lr)
    spec = METHODS["ours"]
    model = spec.model_class(spec.config_class.from_dict(state["model_config"]))
    model.load_state_dict(state["model"])
    torch.manual_seed(0)  # the random views of the training split
    model.encoder.reset_type_head()
    for p in model.parameters():
        p.requires_grad_(False)
    head = model.encoder.prob_head
    for p in head.parameters():
        p.requires_grad_(True)
    warm = warmup_loss("ours", model)
    opt = torch.optim.Adam(head.parameters(), lr=lr)
    train = MVADataset("train", 4, 0, config="small", views="random")
    gen = torch.Generator().manual_seed(0)
    step, t0 = 0, time.time()
    while step < steps:
        for batch in DataLoader(train, 4, shuffle=True, drop_last=True, generator=gen):
            terms = warm(batch)
            loss = terms["coord"] + terms["spurious"]
            opt.zero_grad(set_to_none=True)
            loss.backward()
            opt.step()
            step += 1
            if step % 100 == 0:
                print(f"step {step} loss {float(loss):.4f} shares "
                      f"{[round(x, 3) for x in warm.shares.tolist()]}", flush=True)
            if step == steps:
                break
    print(f"head-only: {(time.time() - t0) / 60:.1f} min", flush=True)
    ds = MVADataset("val", 4, 0, config="small")
    print(format_report(type_report(model.eval(), (ds[i] for i in range(len(ds))))))


def warmup(uniform_types: float, pretrain_steps: int) -> None:
    out = f"runs/type_schedule/u{uniform_types:g}"
    header(uniform_types=uniform_types, pretrain_steps=pretrain_steps)
    t0 = time.time()
    subprocess.run([sys.executable, "-m", "mva_tutorial.train", "--method", "ours", "--config",
                    "reduced", "--steps", "0", "--pretrain-steps", str(pretrain_steps),
                    "--uniform-types", str(uniform_types), "--out", out, "--overwrite"],
                   check=True, stderr=subprocess.DEVNULL)
    print(f"warm-up: {(time.time() - t0) / 60:.1f} min", flush=True)
    print(format_report(report_checkpoint(f"{out}/ours.pt", "val")), flush=True)


def main() -> None:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    sub = p.add_subparsers(dest="mode", required=True)
    w = sub.add_parser("watch")
    w.add_argument("run_dir", type=Path)
    w.add_argument("out", type=Path)
    a = sub.add_parser("audit")
    a.add_argument("file", type=Path)
    h = sub.add_parser("head")
    h.add_argument("file", type=Path)
    h.add_argument("--steps", type=int, default=500)
    h.add_argument("--lr", type=float, default=1e-3)
    r = sub.add_parser("warmup")
    r.add_argument("--uniform-types", type=float, required=True)
    r.add_argument("--pretrain-steps", type=int, default=5000)
    args = p.parse_args()
    if args.mode == "watch":
        watch(args.run_dir, args.out)
    elif args.mode == "audit":
        audit(args.file)
    elif args.mode == "head":
        head_only(args.file, args.steps, args.lr)
    else:
        warmup(args.uniform_types, args.pretrain_steps)


if __name__ == "__main__":
    main()
