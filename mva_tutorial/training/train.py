"""Joint training at reduced CPU scale: ``python -m mva_tutorial train``.

    python -m mva_tutorial train --method ours --config reduced --out data_small/checkpoints

The objective of ``ours`` is L_c + L_s + L_vol + L_vs (DESIGN.md section 2), each weighted so
that the terms are of similar size at the start of training; every method brings its own loss
terms and default weights (:data:`mva_tutorial.models.methods.METHODS`), trained with the same
command and schedule (``--method dnp``, ``--method r2n2`` for the baselines). Coordinates and
probabilities (DnP: its points) are detached before the splat by default (the paper's
decoupling; ``--no-detach`` switches it off).

Two stages: ``--pretrain-steps`` warm-up steps of the per-pixel networks alone on their own
terms (ours: f_theta on L_c + L_s; DnP: depth and pose; 3D-R2N2 has none), with their own Adam
and cosine decay, then ``--steps`` joint steps of everything. Log records carry their
``stage``; the warm-up is validated on the same terms (``val_coord``, ...), the joint stage on
IoU and L1. A checkpoint's ``step`` counts both stages; it is the selected step (the best
validation IoU) unless ``--no-select``.

Writes into ``--out``: ``<method>.pt`` (the shippable checkpoint: float16 weights, config,
step, package version, dataset manifest hash, the validation-chosen threshold),
``<method>_last.pt`` (float32 weights and optimiser, for ``--resume``), ``<method>_best.pt``
(the best validated state of the stage in progress: the checkpoint selection,
:mod:`mva_tutorial.training.selection`) and ``<method>_log.jsonl`` (one JSON object per logged step
and per validation; while the run is in progress it is ``<method>_log.running.jsonl``, so the
log of the run it replaces stays whole).
An ``--out`` that already holds a run of the method is refused unless ``--resume`` or
``--overwrite`` is given.

A run is three functions on one :class:`~mva_tutorial.training.run_state.RunState`:
:func:`~mva_tutorial.training.run_state.setup_run` (data, model, optimisers, resume, the ``start``
log record), :func:`run_steps` (the steps of both stages, their log records, validations and resume
files) and :func:`finish_run` (the threshold, the checkpoint, the finished log); :func:`train`
calls the three.

Several processes: ``torchrun --nproc_per_node=N -m mva_tutorial train ...`` runs
DistributedDataParallel (gloo on CPU, nccl on GPU); rank 0 logs and saves.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import torch
import torch.distributed as dist

from .. import data
from ..models.methods import METHODS
from ..models.pretrained import save_checkpoint
from ..ops.metrics import choose_threshold
from ..progress import add_quiet_argument, progress_on
from ..user_errors import run_command
from .mixed_precision import PRECISIONS
from .run_config import RunConfig, TrainConfig, preset_names
from .run_state import RunState, setup_run
from .selection import joint_score, warmup_score
from .train_step import next_batch, stage_loss, stage_trainer
from .validation import validate, validate_warmup

__all__ = ["finish_run", "main", "run_steps", "train"]

def _validate_step(state: RunState, warming: bool, bar) -> None:
    """The validation after ``state.step``, when one is due: the warm-up terms every
    ``4 * val_every`` warm-up steps and at its end, IoU and L1 every ``val_every`` joint steps
    and at the last; each logged, offered to the checkpoint selection (``cfg.select``: the
    best-state file) and followed by the resume file (rank 0). At the warm-up's end its best
    validated state is restored (every rank)."""
    cfg, step = state.cfg, state.step
    warm_end = warming and step == state.n_warm
    if warming and (step % (4 * cfg.val_every) == 0 or warm_end):
        if state.rank == 0:
            v = validate_warmup(state.warm, state.warm_val, state.dev, cfg.val_objects)
            state.log({"step": step, **v})
            bar.write(f"warm-up step {step}: " + "  ".join(f"{n} {x:.4f}" for n, x in v.items()))
            if cfg.select and step > state.n_uniform:  # once the types compete
                state.best.offer("warmup", step, warmup_score(v, cfg.weights), state.model)
            if warm_end:
                _select(state, "warmup")  # before the resume file, which then holds it
            state.save_last()
            if warm_end:
                state.log({"event": "warmup_done", "step": step, "seconds": state.seconds()})
    elif not warming and ((step - state.n_warm) % cfg.val_every == 0 or step == state.total):
        if state.rank == 0:
            v = validate(state.model, state.val_set, state.dev, cfg.val_objects)
            state.log({"step": step, **v})
            bar.write(f"step {step}: val IoU {v['val_iou']:.3f}  L1x100 {v['val_l1x100']:.2f}")
            if cfg.select:
                state.best.offer("joint", step, joint_score(v), state.model)
            state.save_last()
    else:
        return
    if state.world > 1:
        dist.barrier()
        if warm_end and state.rank != 0:
            _select(state, "warmup")


def _select(state: RunState, stage: str) -> None:
    """With ``cfg.select``, load the stage's best validated state into the model and log it
    (the ``selected`` event, rank 0)."""
    if not state.cfg.select:
        return
    step = state.best.restore(stage, state.model)
    if step is not None:
        state.selected_step = step
        state.log({"event": "selected", "selected_stage": stage, "step": step})


def run_steps(state: RunState, max_steps: int | None = None) -> RunState:
    """Run the steps of ``state`` until its ``total`` (or ``max_steps`` more of them): the
    warm-up stage then the joint one, a log record every 10 steps and at the last, the
    validations and resume files. Returns ``state``, its ``step`` advanced."""
    from tqdm.auto import tqdm

    stop = state.total if max_steps is None else min(state.total, state.step + max_steps)
    bar = tqdm(total=state.total, initial=state.step, desc=f"train {state.cfg.method}",
               disable=state.rank != 0 or not progress_on())
    try:
        _steps_until(state, stop, bar)
    finally:  # an error is printed on a line of its own
        bar.close()
    return state


def _steps_until(state: RunState, stop: int, bar) -> None:
    """The loop of :func:`run_steps`: each stage's steps up to ``stop`` on its
    :class:`~mva_tutorial.training.trainer.Trainer`, with the log records and validations
    after each step."""
    for warming in (True, False):
        end = min(stop, state.n_warm) if warming else stop
        if state.step >= end:
            continue
        if not warming and state.step == state.n_warm and state.step > state.stage_step0:
            state.stage_t0, state.stage_step0 = time.time(), state.step  # the warm-up ended
        stage_trainer(state, warming).fit(
            lambda w=warming: next_batch(state, w), stage_loss(state, warming),
            end - state.step, record=False, bar=bar,
            after_step=lambda loss, terms, w=warming: _after_step(state, w, loss, terms, bar))


def _after_step(state: RunState, warming: bool, loss: torch.Tensor, terms: dict, bar) -> None:
    """After a step: the step counted, a log record every 10 steps and at the last, the
    validation when one is due."""
    state.step += 1
    if state.step % 10 == 0 or state.step == state.total:
        sc = state.warm_sched if warming else state.sched
        rec = {"step": state.step, "stage": "warmup" if warming else "joint",
               "loss": float(loss.detach()), "lr": sc.get_last_lr()[0],
               "sec_per_step": ((time.time() - state.stage_t0)
                                / max(1, state.step - state.stage_step0)),
               **{n: float(v.detach()) for n, v in terms.items()}}
        shares = getattr(state.warm, "shares", None) if warming else None
        if shares is not None:  # the network's own mean P^g (the type schedule's log)
            rec["type_shares"] = dict(zip(state.model.config.types, shares.tolist()))
        bar.set_postfix(stage=rec["stage"], loss=f"{rec['loss']:.3f}")
        state.log(rec)
    _validate_step(state, warming, bar)


def finish_run(state: RunState, dump_params: bool = False) -> Path:
    """End the run of ``state``: restore the tuned thread counts and (``cfg.select``) the
    joint stage's best validated state (:mod:`mva_tutorial.training.selection`), choose the
    binarisation threshold on the validation split, save ``<method>.pt`` (:func:`save_checkpoint`),
    log the ``threshold`` and ``done`` events and let the running log replace ``<method>_log.jsonl``
    (rank 0); leave the process group. Returns the checkpoint's path (on every rank).
    ``dump_params`` writes every rank's trained parameters (the DDP test compares them)."""
    cfg, model, rank = state.cfg, state.model, state.rank
    for tuner in state.tuners.values():
        if tuner is not None and cfg.fast:
            tuner.restore()
    if state.step > state.n_warm:  # a joint stage ran: its best validated state (cfg.select)
        state.selected_step = None  # the warm-up's selection is not the checkpoint's step
        _select(state, "joint")
    saved_step = state.selected_step  # None: the last state (no selection, or none held)
    out = state.files["checkpoint"].parent
    if dump_params:
        torch.save({k: v.detach().cpu() for k, v in model.state_dict().items()},
                   out / f"params_rank{rank}.pt")
    ckpt = state.files["checkpoint"]
    if rank == 0:
        print(f"choosing the binarisation threshold on the {len(state.val_set)} validation "
              "objects", file=sys.stderr, flush=True)
        threshold, val_iou = choose_threshold(model, state.val_set, state.dev)
        print(f"threshold {threshold:.2f}: validation IoU {val_iou:.3f}", file=sys.stderr)
        model.set_threshold(threshold)
        state.log({"event": "threshold", "threshold": threshold,
                   "val_iou_at_threshold": val_iou})
        save_checkpoint(model, ckpt, method=cfg.method,
                        step=state.step if saved_step is None else saved_step, train_config=cfg,
                        manifest_hash=data.manifest_hash(state.train_set.root, "train"))
        state.log({"event": "done", "seconds": state.seconds(), "checkpoint": ckpt.name})
        os.replace(state.log_path, state.files["log"])  # complete: its log replaces the old one
        if state.replaces is not None:  # --overwrite: its resume files take the old ones' place
            for key in ("last", "best"):
                if state.files[key].exists():
                    os.replace(state.files[key], state.replaces[key])
                else:
                    state.replaces[key].unlink(missing_ok=True)
            state.replaces["running_log"].unlink(missing_ok=True)
    if state.world > 1:
        dist.barrier()
        dist.destroy_process_group()
    return ckpt


def train(run: RunConfig | TrainConfig, out: str | os.PathLike, device: str = "cpu",
          resume: bool = False, dump_params: bool = False, overwrite: bool = False) -> Path:
    """Train ``run`` (a resolved :class:`~mva_tutorial.training.run_config.RunConfig`, or a
    :class:`TrainConfig`, resolved first); returns the path of the saved checkpoint (on every
    rank).

    ``out`` must not hold a run of the method already unless ``resume`` (continue from its
    ``<method>_last.pt``) or ``overwrite`` (start again; the old checkpoint and log stay until
    the new run has written its checkpoint) is given
    (:func:`~mva_tutorial.models.pretrained.check_out_folder`). The log of a run in progress is
    ``<method>_log.running.jsonl``; it replaces ``<method>_log.jsonl`` once the checkpoint is
    saved. :func:`~mva_tutorial.training.run_state.setup_run`, :func:`run_steps`,
    :func:`finish_run`.
    """
    state = setup_run(run, out, device, resume, overwrite)
    return finish_run(run_steps(state), dump_params)


def main(argv=None) -> int:
    p = argparse.ArgumentParser(prog="python -m mva_tutorial train", description=__doc__,
                                formatter_class=argparse.RawDescriptionHelpFormatter)
    _what_to_train(p)
    _where_it_goes(p)
    _how_it_runs(p)
    add_quiet_argument(p)
    args = p.parse_args(argv)
    return run_command("mva-tutorial train", _main, args)


def _what_to_train(p: argparse.ArgumentParser) -> None:
    """The options of what to train."""
    p = p.add_argument_group("what to train")
    p.add_argument("--method", default="ours", choices=sorted(METHODS),
                   help="what to train: ours (default), ours_nosym, ours_cont (rot_cont_z only), "
                        "dnp (Depth and Pose) or "
                        "r2n2 (3D-R2N2)")
    p.add_argument("--config", default="reduced", choices=preset_names(),
                   help="the preset: reduced (default, the shipped CPU recipe; its alias "
                        "small), tiny (seconds) or paper (the paper's scale: 224 x 224, 56 x 56 "
                        "rays of 64 samples, steps from epochs; for --data shapenet:PATH)")
    p.add_argument("--data", default="procedural",
                   help="the objects: procedural (default, the package's 13 categories) or "
                        "shapenet:PATH[:SYNSETS], a ShapeNetCore v1 or v2 tree, rendered once "
                        "into the cache (mva_tutorial.data.sources)")
    p.add_argument("--steps", type=int, default=None,
                   help="joint steps (default: the method's equal-budget count in the config, "
                        "run_config.BUDGET_STEPS)")
    p.add_argument("--pretrain-steps", type=int, default=None,
                   help="warm-up steps of the per-pixel networks alone, before the joint steps "
                        "(default: the config's; 0 for none)")
    p.add_argument("--train-views", default=None,
                   help="input views per object in each training step: K, or LO-HI for a "
                        "random number per step (default 4, the paper's K = 4; 1-5 is the "
                        "package's variant that trains for every view count)")
    p.add_argument("--uniform-types", type=float, default=None, metavar="F",
                   help="share of the warm-up with the type probabilities held uniform, "
                        "before the types compete: the type schedule, 0.3 "
                        "(run_config.UNIFORM_TYPES, the reduced and paper presets' default); "
                        "default: the preset's; 0 is the plain warm-up (tiny's default)")
    p.add_argument("--types", default=None,
                   help="comma-separated symmetry types f_theta predicts, in order (default: the "
                        "method's; e.g. the paper's five plus reflect_xy: docs/accuracy_gap.md)")
    p.add_argument("--no-detach", action="store_true",
                   help="let the task losses reach the coordinates and probabilities")
    p.add_argument("--seed", type=int, default=0, help="weights, batches and views (default 0)")


def _where_it_goes(p: argparse.ArgumentParser) -> None:
    """The options of where it goes."""
    p = p.add_argument_group("where it goes")
    p.add_argument("--out", default="runs",
                   help="output folder (default: runs; the shipped checkpoints were trained "
                        "into data_small/checkpoints)")
    p.add_argument("--resume", action="store_true", help="continue from <out>/<method>_last.pt")
    p.add_argument("--overwrite", action="store_true",
                   help="replace the run of this method in --out (its checkpoint, log and "
                        "resume file); without it or --resume an existing run is refused")
    p.add_argument("--val-every", type=int, default=None,
                   help="joint steps between validations, each followed by the resume file "
                        "and the best state (default: the preset's; warm-up: 4x as many)")
    p.add_argument("--no-select", action="store_true",
                   help="keep the last state of each stage (default: its best validated one, "
                        "mva_tutorial.training.selection)")


def _how_it_runs(p: argparse.ArgumentParser) -> None:
    """The options of how it runs."""
    p = p.add_argument_group("how it runs")
    p.add_argument("--device", default="cpu", choices=["cpu", "cuda"],
                   help="cpu (default) or cuda")
    p.add_argument("--batch-size", type=int, default=None,
                   help="objects per step and process (default: the preset's)")
    p.add_argument("--workers", type=int, default=0,
                   help="DataLoader worker processes that read and batch the objects (default "
                        "0: in the training process, everything in memory; N > 0: each object "
                        "read from its file when drawn, batches pinned for a GPU)")
    p.add_argument("--precision", default="fp32", choices=list(PRECISIONS),
                   help="fp32 (default, the shipped recipe), bf16 autocast, fp16 autocast with a "
                        "gradient scaler (CUDA), or auto: bf16 where the GPU has it, else fp16; "
                        "fp32 on the CPU (mva_tutorial.training.mixed_precision)")
    p.add_argument("--no-fast", action="store_true",
                   help="the plain path: value checks in every forward and a fixed thread count "
                        "(default: the fast path, mva_tutorial.training.fast_path.fast_step)")
    p.add_argument("--plan", action="store_true",
                   help="print what the run needs (parameters, memory of a sample and of a "
                        "batch, steps per epoch, measured seconds a step) and train nothing "
                        "(mva_tutorial.training.plan)")
    p.add_argument("--plan-steps", type=int, default=3,
                   help="steps of each stage --plan times, after one untimed (default 3)")
    p.add_argument("--dump-params", action="store_true", help=argparse.SUPPRESS)


def _main(args) -> int:
    overrides = {k: v for k, v in (("steps", args.steps), ("pretrain_steps", args.pretrain_steps),
                                   ("uniform_types", args.uniform_types),
                                   ("batch_size", args.batch_size),
                                   ("val_every", args.val_every)) if v is not None}
    if args.train_views is not None:
        overrides["train_views"] = args.train_views  # "K" or "LO-HI": parsed by the resolution
    run = RunConfig.from_preset(  # the one resolution of --config: objects from here on
        args.config, method=args.method, seed=args.seed,
        detach_coords=not args.no_detach, fast=not args.no_fast, select=not args.no_select,
        precision=args.precision, data=args.data, workers=args.workers,
        types=None if args.types is None else tuple(args.types.split(",")), **overrides)
    if args.plan:
        from .plan import format_plan, plan_run

        print(format_plan(plan_run(run, args.device, timed_steps=args.plan_steps)))
        return 0
    train(run, args.out, args.device, args.resume, args.dump_params, args.overwrite)
    return 0


if __name__ == "__main__":
    sys.exit(main())
