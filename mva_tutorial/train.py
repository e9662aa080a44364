"""Joint training at reduced CPU scale: ``python -m mva_tutorial.train``.

    python -m mva_tutorial.train --method ours --config reduced --out data_small/checkpoints

The objective of ``ours`` is L_c + L_s + L_vol + L_vs (DESIGN.md section 2), each weighted so
that the terms are of similar size at the start of training; every method brings its own loss
terms and default weights (:data:`mva_tutorial.methods.METHODS`), trained with the same command
and schedule (``--method dnp``, ``--method r2n2`` for the baselines). Coordinates and
probabilities (DnP: its points) are detached before the splat by default (the paper's
decoupling; ``--no-detach`` switches it off).

Two stages: ``--pretrain-steps`` warm-up steps of the per-pixel networks alone on their own
terms (ours: f_theta on L_c + L_s; DnP: depth and pose; 3D-R2N2 has none), with their own Adam
and cosine decay, then ``--steps`` joint steps of everything. Log records carry their
``stage``; the warm-up is validated on the same terms (``val_coord``, ...), the joint stage on
IoU and L1. A checkpoint's ``step`` counts both stages.

Writes into ``--out``: ``<method>.pt`` (the shippable checkpoint: float16 weights, config,
step, package version, dataset manifest hash, the validation-chosen threshold),
``<method>_last.pt`` (float32 weights and optimiser, for ``--resume``) and
``<method>_log.jsonl`` (one JSON object per logged step and per validation; while the run is in
progress it is ``<method>_log.running.jsonl``, so the log of the run it replaces stays whole).
An ``--out`` that already holds a run of the method is refused unless ``--resume`` or
``--overwrite`` is given.

Several processes: ``torchrun --nproc_per_node=N -m mva_tutorial.train ...`` runs
DistributedDataParallel (gloo on CPU, nccl on GPU); rank 0 logs and saves.
"""

from __future__ import annotations

import argparse
import contextlib
import copy
import dataclasses
import json
import os
import shutil
import sys
import time
from pathlib import Path

import torch
import torch.distributed as dist

from . import data
from .fast import ThreadTuner, fast_step
from .methods import (
    METHODS,
    build_model,
    loss_weights,
    method_spec,
    model_config,
    training_loss,
    warmup_loss,
)
from .metrics import choose_threshold
from .pretrained import check_out_folder, load_resume, run_files, save_checkpoint, save_resume
from .run_config import (  # re-exported: train.TrainConfig, train.RUN_CONFIGS, ...
    PRETRAIN_STEPS,
    RUN_CONFIGS,
    TrainConfig,
    check_train_views,
    cosine_schedule,
)
from .validation import validate, validate_warmup
from .version import __version__

__all__ = ["PRETRAIN_STEPS", "RUN_CONFIGS", "TrainConfig", "check_train_views", "train",
           "validate", "validate_warmup", "main"]

def _dist_info() -> tuple[int, int, int]:
    """(rank, world size, local rank) from torchrun's environment; (0, 1, 0) without it."""
    return (int(os.environ.get("RANK", 0)), int(os.environ.get("WORLD_SIZE", 1)),
            int(os.environ.get("LOCAL_RANK", 0)))


def _to(batch: dict, device) -> dict:
    return {k: v.to(device, non_blocking=True) if isinstance(v, torch.Tensor) else v
            for k, v in batch.items()}


def _first_views(batch: dict, k: int) -> dict:
    """Keep the first ``k`` input views of a batch (the loader shuffles their order)."""
    keys = ("rgb", "mask", "cam2world", "nocs", "depth", "view_ids")
    return {n: v[:, :k] if n in keys else v for n, v in batch.items()}


_cosine = cosine_schedule  # the name the pinned scripts of experiments/ import


def _batches(dataset, cfg: TrainConfig, world: int, rank: int, gen):
    """Endless shuffled batches of ``dataset``, epoch after epoch (a DistributedSampler's
    epoch is set, so every rank draws a different shard each epoch)."""
    sampler = (torch.utils.data.DistributedSampler(dataset, world, rank, seed=cfg.seed)
               if world > 1 else None)
    loader = torch.utils.data.DataLoader(dataset, cfg.batch_size, shuffle=sampler is None,
                                         sampler=sampler, drop_last=True, generator=gen)
    epoch = 0
    while True:
        if sampler is not None:
            sampler.set_epoch(epoch)
        epoch += 1
        yield from loader


class _Stages(torch.nn.Module):
    """The joint loss module and the warm-up module (sharing parameters) behind one forward."""

    def __init__(self, joint: torch.nn.Module, warm: torch.nn.Module | None):
        super().__init__()
        self.joint, self.warm = joint, warm

    def forward(self, batch: dict, warmup: bool = False) -> dict:
        return self.warm(batch) if warmup else self.joint(batch)


def train(cfg: TrainConfig, out: str | os.PathLike, device: str = "cpu", resume: bool = False,
          dump_params: bool = False, overwrite: bool = False) -> Path:
    """Train ``cfg.method``; returns the path of the saved checkpoint (on every rank).

    ``out`` must not hold a run of the method already unless ``resume`` (continue from its
    ``<method>_last.pt``) or ``overwrite`` (start again; the old checkpoint and log stay until
    the new run has written its checkpoint) is given (:func:`check_out_folder`). The log of a
    run in progress is ``<method>_log.running.jsonl``; it replaces ``<method>_log.jsonl`` once
    the checkpoint is saved.
    """
    from tqdm.auto import tqdm

    spec = method_spec(cfg.method)  # ValueError for an unknown method
    if cfg.steps < 0 or cfg.pretrain_steps < 0:
        raise ValueError(f"steps and pretrain_steps must be >= 0, got {cfg.steps} and "
                         f"{cfg.pretrain_steps}")
    cfg = dataclasses.replace(cfg, weights=loss_weights(cfg.method, cfg.weights))
    model_kw = {}
    if "detach_coords" in spec.config_fields():
        model_kw["detach_coords"] = cfg.detach_coords
    elif not cfg.detach_coords:
        raise ValueError(f"--no-detach has no meaning for {cfg.method!r} (it has no "
                         "coordinates to detach)")
    if cfg.types is not None:
        if "types" not in spec.config_fields():
            raise ValueError(f"--types has no meaning for {cfg.method!r} (it predicts no "
                             "symmetry types)")
        model_kw["types"] = tuple(cfg.types)  # ModelConfig checks them (KNOWN_TYPES)
    if cfg.config not in RUN_CONFIGS:
        raise ValueError(f"unknown config {cfg.config!r}; choose one of {sorted(RUN_CONFIGS)}")
    lo, hi = check_train_views(cfg.train_views)
    model_config(cfg.method, RUN_CONFIGS[cfg.config]["model"], **model_kw)  # --types, early
    if device == "cuda" and not torch.cuda.is_available():
        raise ValueError("--device cuda was asked for but torch.cuda.is_available() is False")
    check_out_folder(out, cfg.method, resume, overwrite)
    rank, world, local_rank = _dist_info()
    if world > 1:
        dist.init_process_group("nccl" if device == "cuda" else "gloo")
    dev = torch.device(f"cuda:{local_rank}" if device == "cuda" else "cpu")
    if device == "cpu" and world == 1 and not os.environ.get("OMP_NUM_THREADS"):
        torch.set_num_threads(min(2, os.cpu_count() or 1))  # OMP_NUM_THREADS, when set, wins
    torch.manual_seed(cfg.seed + rank)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    run = RUN_CONFIGS[cfg.config]

    if rank == 0:  # build the data once, before the other ranks read it
        data.ensure_dataset(run["dataset"], splits=("train", "val"))
    if world > 1:
        dist.barrier()
    train_set = data.MVADataset("train", hi, cfg.n_novel, config=run["dataset"],
                                views="random")  # all candidate views, in random order
    val_set = data.MVADataset("val", cfg.n_views, cfg.n_novel, config=run["dataset"])
    gen = torch.Generator().manual_seed(cfg.seed)  # the shuffling of both stages' batches

    torch.manual_seed(cfg.seed)  # identical initial weights on every rank
    model = build_model(cfg.method, run["model"], **model_kw).to(dev)
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, _cosine(cfg.steps))
    warm = warmup_loss(cfg.method, model) if cfg.pretrain_steps > 0 else None
    n_warm = cfg.pretrain_steps if warm is not None else 0  # 3D-R2N2 has no warm-up stage
    if warm is not None:  # its own optimiser and cosine schedule, over f_theta (DnP: its nets)
        warm_opt = torch.optim.Adam(warm.parameters(), lr=cfg.lr)
        warm_sched = torch.optim.lr_scheduler.LambdaLR(warm_opt, _cosine(n_warm))
    total = n_warm + cfg.steps
    step = 0
    files = run_files(out, cfg.method)
    last, log_path = files["last"], files["running_log"]
    if resume and not last.exists() and rank == 0:
        print(f"--resume: no {last} yet, starting from step 0", file=sys.stderr)
    states = {"optimizer": opt, "scheduler": sched}
    if warm is not None:
        states.update(warm_optimizer=warm_opt, warm_scheduler=warm_sched)
    if resume and last.exists():
        step = load_resume(last, model, states, dev, f"{cfg.method} run of --config {cfg.config}")
        # fresh draws after a resume: the batch order, the random views of the dataset (the
        # global generator) and the number of views per step would otherwise repeat the
        # first steps' draws
        gen.manual_seed(cfg.seed + step)
        torch.manual_seed(cfg.seed + step)
        if rank == 0 and not log_path.exists() and files["log"].exists():
            shutil.copyfile(files["log"], log_path)  # continue the finished run's log
    elif rank == 0 and log_path.exists():
        log_path.unlink()  # --overwrite: the unfinished log of the run it replaces
    # one module for both stages, so that one DistributedDataParallel reducer serves both
    # (the warm-up leaves the 3D parameters unused, hence find_unused_parameters)
    stages = _Stages(training_loss(cfg.method, model), warm)
    if world > 1:
        stages = torch.nn.parallel.DistributedDataParallel(
            stages, find_unused_parameters=warm is not None)

    def log(record: dict) -> None:
        if rank == 0:
            with open(log_path, "a") as f:
                f.write(json.dumps(record) + "\n")

    def save_last() -> None:
        save_resume(last, model, states, step)

    if rank == 0:  # a resumed run says so: its log may repeat the steps after the checkpoint
        log({"event": "start" if step == 0 else "resume", "step": step,
             "config": dataclasses.asdict(cfg), "version": __version__,
             "world_size": world, "device": device, "threads": torch.get_num_threads(),
             "warmup_steps": n_warm})
    bar = tqdm(total=total, initial=step, desc=f"train {cfg.method}", disable=rank != 0)
    t0 = time.time()
    stage_t0, stage_step0 = t0, step
    warm_set, warm_val = copy.copy(train_set), copy.copy(val_set)  # no novel views needed
    warm_set.n_novel = warm_val.n_novel = 0
    warm_batches = _batches(warm_set, cfg, world, rank, gen)
    joint_batches = _batches(train_set, cfg, world, rank, gen)
    view_rng = torch.Generator().manual_seed(cfg.seed + 1 + step)  # the same on every rank
    model.train()
    # the fast path: each batch checked once, the forward without value checks, and on the
    # CPU the thread count that measures fastest, one tuner per stage (mva_tutorial.fast)
    tuners = {w: ThreadTuner() if dev.type == "cpu" else None for w in (True, False)}
    while step < total:
        warming = step < n_warm
        if warming:
            batch = _to(_first_views(next(warm_batches), cfg.n_views), dev)
            o, sc = warm_opt, warm_sched
        else:
            if step == n_warm and step > stage_step0:  # the warm-up just ended
                stage_t0, stage_step0 = time.time(), step
            k = int(torch.randint(lo, hi + 1, (1,), generator=view_rng))
            batch = _to(_first_views(next(joint_batches), k), dev)
            o, sc = opt, sched
        with fast_step(batch, tuners[warming]) if cfg.fast else contextlib.nullcontext():
            terms = stages(batch, warmup=warming)
            loss = sum(cfg.weights[name] * v for name, v in terms.items())
            if not torch.isfinite(loss):
                raise FloatingPointError(f"non-finite loss at step {step}: "
                                         f"{ {n: float(v) for n, v in terms.items()} }")
            o.zero_grad(set_to_none=True)
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 5.0)
            o.step()
        sc.step()
        step += 1
        bar.update(1)
        if step % 10 == 0 or step == total:
            rec = {"step": step, "stage": "warmup" if warming else "joint",
                   "loss": float(loss.detach()), "lr": sc.get_last_lr()[0],
                   "sec_per_step": (time.time() - stage_t0) / max(1, step - stage_step0),
                   **{n: float(v.detach()) for n, v in terms.items()}}
            bar.set_postfix(stage=rec["stage"], loss=f"{rec['loss']:.3f}")
            log(rec)
        if warming and (step % (4 * cfg.val_every) == 0 or step == n_warm):
            if rank == 0:
                v = validate_warmup(warm, warm_val, dev, cfg.val_objects)
                log({"step": step, **v})
                bar.write(f"warm-up step {step}: " +
                          "  ".join(f"{n} {x:.4f}" for n, x in v.items()))
                save_last()
                if step == n_warm:
                    log({"event": "warmup_done", "step": step, "seconds": time.time() - t0})
            if world > 1:
                dist.barrier()
        elif not warming and ((step - n_warm) % cfg.val_every == 0 or step == total):
            if rank == 0:
                v = validate(model, val_set, dev, cfg.val_objects)
                log({"step": step, **v})
                bar.write(f"step {step}: val IoU {v['val_iou']:.3f}  "
                          f"L1x100 {v['val_l1x100']:.2f}")
                save_last()
            if world > 1:
                dist.barrier()
    bar.close()
    for tuner in tuners.values():
        if tuner is not None and cfg.fast:
            tuner.restore()
    if dump_params:  # the trained parameters of every rank (the DDP test compares them)
        torch.save({k: v.detach().cpu() for k, v in model.state_dict().items()},
                   out / f"params_rank{rank}.pt")
    ckpt = files["checkpoint"]
    if rank == 0:
        print(f"choosing the binarisation threshold on the {len(val_set)} validation objects",
              file=sys.stderr, flush=True)
        threshold, val_iou = choose_threshold(model, val_set, dev)
        print(f"threshold {threshold:.2f}: validation IoU {val_iou:.3f}", file=sys.stderr)
        model.set_threshold(threshold)
        log({"event": "threshold", "threshold": threshold, "val_iou_at_threshold": val_iou})
        save_checkpoint(model, ckpt, method=cfg.method, step=step, train_config=cfg,
                        manifest_hash=data.manifest_hash(train_set.root, "train"))
        log({"event": "done", "seconds": time.time() - t0, "checkpoint": ckpt.name})
        os.replace(log_path, files["log"])  # the run is complete: its log replaces the old one
    if world > 1:
        dist.barrier()
        dist.destroy_process_group()
    return ckpt


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m mva_tutorial.train", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--method", default="ours", choices=sorted(METHODS),
                   help="what to train: ours (default), ours_nosym, ours_cont (rot_cont_z only), "
                        "dnp (Depth and Pose) or "
                        "r2n2 (3D-R2N2)")
    p.add_argument("--config", default="reduced", choices=sorted(RUN_CONFIGS),
                   help="reduced (default: the README's 35-minute CPU run) or tiny (seconds)")
    p.add_argument("--out", default="runs",
                   help="output folder (default: runs; the shipped checkpoints were trained "
                        "into data_small/checkpoints)")
    p.add_argument("--steps", type=int, default=None, help="joint steps (default: the config's)")
    p.add_argument("--pretrain-steps", type=int, default=None,
                   help="warm-up steps of the per-pixel networks alone, before the joint steps "
                        "(default: the config's; 0 for none)")
    p.add_argument("--device", default="cpu", choices=["cpu", "cuda"],
                   help="cpu (default) or cuda")
    p.add_argument("--resume", action="store_true", help="continue from <out>/<method>_last.pt")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the run of this method in --out (its checkpoint, log and "
                        "resume file); without it or --resume an existing run is refused")
    p.add_argument("--seed", type=int, default=0, help="weights, batches and views (default 0)")
    p.add_argument("--train-views", default=None,
                   help="input views per object in each training step: K (the paper trains "
                        "with 4) or LO-HI, a random number per step (default: the config's, "
                        f"{TrainConfig.train_views[0]}-{TrainConfig.train_views[1]})")
    p.add_argument("--no-detach", action="store_true",
                   help="let the task losses reach the coordinates and probabilities")
    p.add_argument("--types", default=None,
                   help="comma-separated symmetry types f_theta predicts, in order (default: the "
                        "method's; e.g. the paper's five plus reflect_xy: docs/accuracy_gap.md)")
    p.add_argument("--no-fast", action="store_true",
                   help="the plain path: value checks in every forward and a fixed thread count "
                        "(default: the fast path, mva_tutorial.fast.fast_step)")
    p.add_argument("--dump-params", action="store_true", help=argparse.SUPPRESS)
    args = p.parse_args(argv)
    try:
        return _main(args)
    except (ValueError, OSError) as e:  # a user's error: one line, no traceback
        print(f"mva_tutorial.train: error: {e}", file=sys.stderr)
        return 2


def _main(args) -> int:
    run = RUN_CONFIGS[args.config]
    cfg = TrainConfig(method=args.method, config=args.config,
                      steps=args.steps if args.steps is not None else run["steps"],
                      pretrain_steps=(args.pretrain_steps if args.pretrain_steps is not None
                                      else run["pretrain_steps"]),
                      batch_size=run["batch_size"], lr=run["lr"], val_every=run["val_every"],
                      val_objects=run["val_objects"], seed=args.seed,
                      detach_coords=not args.no_detach, fast=not args.no_fast,
                      types=None if args.types is None else tuple(args.types.split(",")),
                      **({} if args.train_views is None else
                         {"train_views": check_train_views(args.train_views)}))
    train(cfg, args.out, args.device, args.resume, args.dump_params, args.overwrite)
    return 0


if __name__ == "__main__":
    sys.exit(main())
