"""What a training run holds while it runs: :class:`RunState`, built by :func:`setup_run`.

:func:`setup_run` does everything a run does before its first step: it checks the config,
joins the process group under ``torchrun``, builds the data, the model, the optimisers and
schedulers of both stages and the batch streams, continues from ``<out>/<method>_last.pt``
with ``resume`` and logs the ``start`` (or ``resume``) event. :mod:`mva_tutorial.training.train`
runs the steps (:func:`~mva_tutorial.training.train.run_steps`) and finishes the run
(:func:`~mva_tutorial.training.train.finish_run`) on the state.
"""

from __future__ import annotations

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

from .. import data
from ..data.sources import prepare_data
from ..files import name_disk_full
from ..models.methods import (
    method_spec,
    training_loss,
    warmup_loss,
)
from ..models.pretrained import (
    check_out_folder,
    load_resume,
    overwrite_files,
    resume_extra,
    resume_seconds,
    run_files,
    save_resume,
)
from ..paths import source_commit
from ..version import __version__
from .fast_path import ThreadTuner
from .mixed_precision import grad_scaler, resolve_precision
from .resume_state import BatchStream, config_difference, rng_state, set_rng_state
from .run_config import RunConfig, TrainConfig, resolve_run
from .schedules import cosine_schedule, steps_from_epochs, uniform_type_steps
from .selection import BestState

__all__ = ["dist_info", "endless_batches", "first_views", "RunState", "setup_run", "Stages",
           "to_device"]


def dist_info() -> tuple[int, int, int]:
    """(rank, world size, local rank) from torchrun's environment; (0, 1, 0) without it."""
    return (int(os.environ.get("RANK", 0)), int(os.environ.get("WORLD_SIZE", 1)),
            int(os.environ.get("LOCAL_RANK", 0)))


def to_device(batch: dict, device) -> dict:
    """``batch`` with every tensor moved to ``device`` (the rest as it is)."""
    return {k: v.to(device, non_blocking=True) if isinstance(v, torch.Tensor) else v
            for k, v in batch.items()}


def first_views(batch: dict, n_views: int) -> dict:
    """Keep the first ``n_views`` input views ``(B, n_views, ...)`` of a batch's ``rgb``, ``mask``,
    ``cam2world``, ``nocs``, ``depth`` and ``view_ids`` (the loader shuffles their order)."""
    keys = ("rgb", "mask", "cam2world", "nocs", "depth", "view_ids")
    return {n: v[:, :n_views] if n in keys else v for n, v in batch.items()}


def endless_batches(dataset, cfg: TrainConfig, world: int, rank: int,
                    gen: torch.Generator, pin_memory: bool = False) -> BatchStream:
    """Endless shuffled batches of ``dataset``, epoch after epoch, that a resume file can save
    and restore mid-epoch (:class:`~mva_tutorial.training.resume_state.BatchStream`; under torchrun
    a DistributedSampler's epoch is set, so every rank draws a different shard each epoch)."""
    return BatchStream(dataset, cfg.batch_size, gen, world, rank, cfg.seed, workers=cfg.workers,
                       pin_memory=pin_memory)


class Stages(torch.nn.Module):
    """The joint loss module and the warm-up module (sharing parameters) behind one forward."""

    def __init__(self, joint: torch.nn.Module, warm: torch.nn.Module | None):
        super().__init__()
        self.joint, self.warm = joint, warm

    def forward(self, batch: dict, warmup: bool = False) -> dict:
        return self.warm(batch) if warmup else self.joint(batch)


@dataclasses.dataclass
class RunState:
    """One training run between :func:`setup_run` and
    :func:`~mva_tutorial.training.train.finish_run`.

    ``step`` counts both stages: steps ``0 .. n_warm - 1`` are the warm-up, the rest up to
    ``total`` the joint stage. ``stages`` is the loss module (DistributedDataParallel-wrapped
    on several processes); ``states`` the optimisers and schedulers the resume file holds.
    """

    cfg: TrainConfig
    device: str  # as asked for: "cpu" or "cuda"
    dev: torch.device
    rank: int
    world: int
    files: dict[str, Path]  # mva_tutorial.models.pretrained.run_files
    train_set: data.MVADataset
    val_set: data.MVADataset
    warm_val: data.MVADataset  # val_set without novel views
    model: torch.nn.Module
    warm: torch.nn.Module | None  # the warm-up loss module; None: no warm-up stage
    stages: torch.nn.Module
    opt: torch.optim.Optimizer
    sched: torch.optim.lr_scheduler.LRScheduler
    warm_opt: torch.optim.Optimizer | None
    warm_sched: torch.optim.lr_scheduler.LRScheduler | None
    states: dict
    n_warm: int
    n_uniform: int  # the first warm-up steps with P held uniform (the type schedule)
    total: int
    step: int
    views: tuple[int, int]  # (lo, hi) input views per joint step
    warm_batches: BatchStream
    joint_batches: BatchStream
    view_rng: torch.Generator
    tuners: dict  # warm-up stage (True) / joint stage (False) -> ThreadTuner or None
    best: BestState  # the best validated state of the stage in progress (cfg.select)
    seconds_before: float  # wall time of the run's earlier pieces (a resumed run's)
    t0: float
    stage_t0: float
    stage_step0: int
    selected_step: int | None = None  # the step of the last state the selection restored
    shuffle_gen: torch.Generator | None = None  # the batch order of both stages
    replaces: dict | None = None  # an --overwrite run: the files it takes the place of
    scaler: torch.amp.GradScaler | None = None  # --precision fp16's loss scaling
    # warm-up stage (True) / joint stage (False) -> its Trainer (training.train_step)
    trainers: dict = dataclasses.field(default_factory=dict)

    def seconds(self) -> float:
        """The run's wall time so far, over all its pieces (a resumed run counts the earlier
        ones, which its resume file records)."""
        return self.seconds_before + time.time() - self.t0

    @property
    def log_path(self) -> Path:
        """The log of the run in progress, ``<method>_log.running.jsonl``."""
        return self.files["running_log"]

    def log(self, record: dict) -> None:
        """Append ``record`` to the running log as one JSON line (rank 0 only)."""
        if self.rank == 0:
            with name_disk_full(self.log_path), open(self.log_path, "a") as f:
                f.write(json.dumps(record) + "\n")

    def save_last(self) -> None:
        """Write the resume file ``<method>_last.pt`` at the current step, with everything a
        resume needs to continue exactly (:mod:`mva_tutorial.training.resume_state`)."""
        extra = {"rng": rng_state({"views": self.view_rng}),
                 "shuffle": self.shuffle_gen.get_state(),
                 "batches": {"warm": self.warm_batches.state_dict(),
                             "joint": self.joint_batches.state_dict()},
                 "train_config": dataclasses.asdict(self.cfg)}
        save_resume(self.files["last"], self.model, self.states, self.step, self.seconds(),
                    extra)


def _uniform_steps(cfg: TrainConfig, warm, n_warm: int) -> int:
    """The warm-up steps with P held uniform (the type schedule): none for a warm-up without
    type probabilities (DnP's) or with a single type (P = 1 throughout)."""
    types = getattr(getattr(warm, "config", None), "types", ())
    if not hasattr(warm, "uniform_types") or len(types) < 2:
        return 0
    return min(uniform_type_steps(cfg), n_warm)


def setup_run(run: RunConfig | TrainConfig, out: str | os.PathLike, device: str = "cpu",
              resume: bool = False, overwrite: bool = False) -> RunState:
    """Everything before the first step of ``run`` into ``out``: its :class:`RunState`
    (``step`` 0, or the resume file's step with ``resume``). The dataset is opened from
    ``run.data`` and the model built from ``run.model``: no name is resolved here (a
    :class:`TrainConfig` is resolved first by :func:`~.run_config.resolve_run`, which names
    what is wrong with it). Refuses an unavailable CUDA and (``FileExistsError``) an ``out``
    holding a run of the method, unless ``resume`` or ``overwrite`` is given
    (:func:`~mva_tutorial.models.pretrained.check_out_folder`). Logs the ``start``
    (``resume``) event into ``<method>_log.running.jsonl``.
    """
    run = run if isinstance(run, RunConfig) else resolve_run(run)
    cfg, (lo, hi) = run.train, run.train.train_views
    if device == "cuda" and not torch.cuda.is_available():
        raise ValueError("--device cuda was asked for but torch.cuda.is_available() is False")
    check_out_folder(out, cfg.method, resume, overwrite)
    rank, world, dev = _join(device, cfg.seed)
    cfg = dataclasses.replace(cfg, precision=resolve_precision(cfg.precision, dev))
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    train_set, val_set = _open_datasets(cfg, run.data, hi, rank, world)
    cfg = steps_from_epochs(cfg, len(train_set), world)  # a preset in epochs: the paper's
    gen = torch.Generator().manual_seed(cfg.seed)  # the shuffling of both stages' batches

    torch.manual_seed(cfg.seed)  # identical initial weights on every rank
    model = method_spec(cfg.method).model_class(run.model).to(dev)
    opt, sched, warm, warm_opt, warm_sched = _optimisers(cfg, model)
    n_warm = cfg.pretrain_steps if warm is not None else 0  # 3D-R2N2 has no warm-up stage
    files = overwrite_files(out, cfg.method) if overwrite else run_files(out, cfg.method)
    states = {"optimizer": opt, "scheduler": sched, "warm_optimizer": warm_opt,
              "warm_scheduler": warm_sched,
              "grad_scaler": grad_scaler(cfg.precision, dev)}  # fp16 only: its loss scale
    states = {k: v for k, v in states.items() if v is not None}  # what a resume file holds
    step, seconds_before, extra = _resume_point(cfg, files, model, states, dev, gen, rank,
                                                resume, overwrite)
    warm_set, warm_val = copy.copy(train_set), copy.copy(val_set)  # no novel views needed
    warm_set.n_novel = warm_val.n_novel = 0
    t0 = time.time()
    state = RunState(
        cfg=cfg, device=device, dev=dev, rank=rank, world=world, files=files,
        train_set=train_set, val_set=val_set, warm_val=warm_val, model=model, warm=warm,
        stages=_stages(cfg, model, warm, world), opt=opt, sched=sched, warm_opt=warm_opt,
        warm_sched=warm_sched, states=states, n_warm=n_warm,
        n_uniform=_uniform_steps(cfg, warm, n_warm), total=n_warm + cfg.steps, step=step,
        views=(lo, hi),
        warm_batches=endless_batches(warm_set, cfg, world, rank, gen, dev.type == "cuda"),
        joint_batches=endless_batches(train_set, cfg, world, rank, gen, dev.type == "cuda"),
        view_rng=torch.Generator().manual_seed(cfg.seed + 1 + step),  # the same on every rank
        # the fast path's thread count that measures fastest, one tuner per stage on the CPU
        tuners={w: ThreadTuner() if dev.type == "cpu" else None for w in (True, False)},
        best=_selection_store(files["best"], rank, step), seconds_before=seconds_before,
        t0=t0, stage_t0=t0, stage_step0=step,
        shuffle_gen=gen, replaces=run_files(out, cfg.method) if overwrite else None,
        scaler=states.get("grad_scaler"))
    if "rng" in extra:  # exactly where the killed run stopped
        _restore_streams(state, extra)
    _log_start(state)
    model.train()
    return state


def _log_start(state: RunState) -> None:
    """The ``start`` event, or ``resume`` for a resumed run (its log may repeat the steps
    after the resume file): the config, the machine and the source."""
    state.log({"event": "start" if state.step == 0 else "resume", "step": state.step,
               "config": dataclasses.asdict(state.cfg), "version": __version__,
               "world_size": state.world, "device": state.device,
               "threads": torch.get_num_threads(), "warmup_steps": state.n_warm,
               "cpu_capability": torch.backends.cpu.get_cpu_capability(),
               "torch": torch.__version__, "commit": source_commit()})


def _selection_store(path: Path, rank: int, step: int) -> BestState:
    """The store of the best validated states: a run from step 0 selects among its own states
    only, and a resumed one never among states of steps it will train again (written after
    its resume file)."""
    best = BestState(path)
    if rank == 0 and (step == 0 or (best.latest_step() or 0) > step):
        best.clear()
    return best


def _stages(cfg: TrainConfig, model: torch.nn.Module, warm: torch.nn.Module | None,
            world: int) -> torch.nn.Module:
    """One module for both stages, so that one DistributedDataParallel reducer serves both
    (the warm-up leaves the 3D parameters unused, hence ``find_unused_parameters``)."""
    stages = Stages(training_loss(cfg.method, model), warm)
    if world > 1:
        stages = torch.nn.parallel.DistributedDataParallel(
            stages, find_unused_parameters=warm is not None)
    return stages


def _join(device: str, seed: int) -> tuple[int, int, torch.device]:
    """``(rank, world size, device)`` of this process: joins the process group under
    ``torchrun``, sets the CPU's threads (2 unless ``OMP_NUM_THREADS`` is set) and seeds torch
    per rank."""
    rank, world, local_rank = dist_info()
    if world > 1:
        dist.init_process_group("nccl" if device == "cuda" else "gloo")
    if device == "cpu" and world == 1 and not os.environ.get("OMP_NUM_THREADS"):
        torch.set_num_threads(min(2, os.cpu_count() or 1))  # OMP_NUM_THREADS, when set, wins
    torch.manual_seed(seed + rank)
    return rank, world, torch.device(f"cuda:{local_rank}" if device == "cuda" else "cpu")


def _restore_streams(state: RunState, extra: dict) -> None:
    """The random states and both batch streams of a resume file's ``extra``, so that the run
    goes on with the draws the killed run would have made."""
    set_rng_state(extra["rng"], {"views": state.view_rng})
    state.shuffle_gen.set_state(extra["shuffle"])
    warm_next = state.step < state.n_warm  # the stream that runs next restores the shuffling
    state.warm_batches.load_state_dict(extra["batches"]["warm"], warm_next)
    state.joint_batches.load_state_dict(extra["batches"]["joint"], not warm_next)


def _open_datasets(cfg: TrainConfig, dataset: data.DatasetConfig, most_views: int, rank: int,
                   world: int) -> tuple[data.MVADataset, data.MVADataset]:
    """The training and validation sets; rank 0 builds the data once, the other ranks find
    it built after the barrier."""
    root = prepare_data(cfg.data, dataset, splits=("train", "val")) if rank == 0 else None
    if world > 1:
        dist.barrier()
    if root is None:
        root = prepare_data(cfg.data, dataset, splits=("train", "val"))
    train_set = data.MVADataset("train", most_views, cfg.n_novel, config=dataset, root=root,
                                views="random", build=False,  # every view, in random order
                                lazy=cfg.workers > 0)  # workers read the files themselves
    val_set = data.MVADataset("val", cfg.n_views, cfg.n_novel, config=dataset, root=root,
                              build=False)
    return train_set, val_set


def _optimisers(cfg: TrainConfig, model: torch.nn.Module) -> tuple:
    """``(opt, sched, warm, warm_opt, warm_sched)``: Adam with the cosine schedule for the
    joint stage; the warm-up loss module with its own (None when the method has none or
    ``pretrain_steps`` is 0)."""
    opt = torch.optim.Adam(model.parameters(), lr=cfg.lr)
    sched = torch.optim.lr_scheduler.LambdaLR(opt, cosine_schedule(cfg.steps))
    warm = warmup_loss(cfg.method, model) if cfg.pretrain_steps > 0 else None
    warm_opt = warm_sched = None
    if warm is not None:  # its own optimiser and cosine schedule, over f_theta (DnP: its nets)
        warm_opt = torch.optim.Adam(warm.parameters(), lr=cfg.lr)
        warm_sched = torch.optim.lr_scheduler.LambdaLR(warm_opt,
                                                       cosine_schedule(cfg.pretrain_steps))
    return opt, sched, warm, warm_opt, warm_sched


def _resume_point(cfg: TrainConfig, files: dict, model, states: dict, dev, gen, rank: int,
                  resume: bool, overwrite: bool) -> tuple[int, float, dict]:
    """``(step, seconds so far, the resume file's extra)``: the resume file's, loaded into
    ``model`` and ``states``, with ``resume`` and a resume file; ``(0, 0.0, {})`` otherwise.
    Refuses a resume file of another config; keeps the running log in step."""
    last, log_path = files["last"], files["running_log"]
    if resume and not last.exists() and rank == 0:
        print(f"--resume: no {last} yet, starting from step 0", file=sys.stderr)
    if not (resume and last.exists()):
        if rank == 0 and log_path.exists():
            log_path.unlink()  # an unfinished log of an earlier --overwrite run
        return 0, 0.0, {}
    extra = resume_extra(last)
    changed = config_difference(extra.get("train_config"), dataclasses.asdict(cfg),
                                defaults=dataclasses.asdict(TrainConfig()))
    if changed:
        raise ValueError(f"--resume: {last} was written by a run with another config "
                         f"({'; '.join(changed)}); resume with the same options, or start "
                         "again with --overwrite")
    step = load_resume(last, model, states, dev, f"{cfg.method} run of --config {cfg.config}")
    if "rng" not in extra:  # an older resume file: fresh draws, not the first steps' again
        gen.manual_seed(cfg.seed + step)
        torch.manual_seed(cfg.seed + step)
    if rank == 0 and not log_path.exists() and files["log"].exists() and not overwrite:
        shutil.copyfile(files["log"], log_path)  # continue the finished run's log
    return step, resume_seconds(last), extra
