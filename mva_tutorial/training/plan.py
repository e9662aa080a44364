"""``mva-tutorial train ... --plan``: what a run will need, before it runs.

Prints, for the run the options describe:

- the model's **parameters** and the bytes of its weights, gradients and Adam's two moments
  (fp32: 16 bytes a parameter);
- the **activation memory of one sample**: the tensors autograd keeps for the backward of one
  joint training step at batch 1, counted by ``torch.autograd.graph.saved_tensors_hooks``
  (each storage once, the parameters left out), plus the sample's input tensors;
- the **memory a batch needs on one device**: the weights, gradients and moments plus the
  preset's batch times the one-sample figure (what the allocator holds beyond it, its cache
  and the libraries' workspaces, is not in it);
- the **steps per epoch** (training objects over batch x processes) and the run's epochs;
- on the device at hand, the **measured seconds a step** of each stage (the median of a few
  real steps of the training loop, after one untimed).

``tests/test_plan.py`` checks the memory figure against the measured peak of torch's tensor
allocations over one CPU step of the same preset at batch 1 (:func:`measure_step_memory`).
"""

from __future__ import annotations

import statistics
import tempfile
import time

import torch

from .run_config import RunConfig, TrainConfig
from .run_state import first_views, to_device
from .schedules import steps_per_epoch

__all__ = ["allocation_peak", "BYTES_PER_PARAMETER", "format_plan", "measure_step_memory",
           "plan_run", "saved_tensor_bytes"]

BYTES_PER_PARAMETER = 16  # fp32 weight, gradient and Adam's two moments


def saved_tensor_bytes(fn, exclude: tuple[torch.Tensor, ...] = ()) -> tuple[object, int]:
    """``(fn(), bytes)``: the bytes of every storage autograd saves for the backward while
    ``fn`` runs, each storage counted once, those of ``exclude`` (the parameters) left out.

    >>> w = torch.ones(1, requires_grad=True)
    >>> _, n = saved_tensor_bytes(lambda: (w * torch.ones(1000)).sum(), exclude=(w,))
    >>> n  # the 1000 floats w is multiplied by
    4000
    """
    skip = {t.untyped_storage().data_ptr() for t in exclude}
    seen: dict[int, int] = {}

    def pack(t: torch.Tensor):
        storage = t.untyped_storage()
        ptr = storage.data_ptr()
        if ptr not in skip and ptr != 0:
            seen[ptr] = max(seen.get(ptr, 0), storage.nbytes())
        return t

    with torch.autograd.graph.saved_tensors_hooks(pack, lambda t: t):
        out = fn()
    return out, sum(seen.values())


def _batch_bytes(batch: dict) -> int:
    return sum(v.numel() * v.element_size() for v in batch.values() if isinstance(v, torch.Tensor))


def plan_run(cfg: RunConfig | TrainConfig, device: str = "cpu", timed_steps: int = 3,
             world: int = 1) -> dict:
    """The figures of the module's list for the run ``cfg`` (resolved or not) on ``device``, as
    a dict.

    Builds the run as ``train`` would (the dataset too, if it is missing) in a temporary
    folder, counts one sample's saved tensors, then times ``timed_steps`` steps of each stage
    after one untimed. Nothing of the run is kept.
    """
    from .run_state import setup_run
    from .train_step import train_step

    with tempfile.TemporaryDirectory() as tmp:
        state = setup_run(cfg, tmp)
        cfg = state.cfg  # its step counts, when the preset counts epochs
        model = state.model
        params = tuple(model.parameters())
        n_params = sum(p.numel() for p in params)
        one = to_device(first_views(next(state.joint_batches), state.views[1]), state.dev)
        one = {k: v[:1] for k, v in one.items()}  # tensors and the lists of names alike
        _, act = saved_tensor_bytes(lambda: state.stages(one, warmup=False), exclude=params)
        sample = act + _batch_bytes(one)
        seconds = {}
        for stage, warming, n in (("warm-up", True, state.n_warm), ("joint", False, cfg.steps)):
            if n == 0 or timed_steps <= 0:
                continue
            times = []
            for i in range(timed_steps + 1):
                t0 = time.perf_counter()
                train_step(state, warming)
                if state.dev.type == "cuda":
                    torch.cuda.synchronize(state.dev)
                if i:
                    times.append(time.perf_counter() - t0)
            seconds[stage] = statistics.median(times)
        n_train = len(state.train_set)
    per_epoch = steps_per_epoch(n_train, cfg.batch_size, world)
    total = state.n_warm + cfg.steps
    return {
        "method": cfg.method, "config": cfg.config, "device": str(state.dev),
        "cpu_capability": torch.backends.cpu.get_cpu_capability(),
        "threads": torch.get_num_threads(), "parameters": n_params,
        "model_state_bytes": n_params * BYTES_PER_PARAMETER,
        "sample_activation_bytes": act, "sample_bytes": sample,
        "batch_size": cfg.batch_size, "processes": world,
        "batch_bytes": n_params * BYTES_PER_PARAMETER + cfg.batch_size * sample,
        "train_objects": n_train, "steps_per_epoch": per_epoch,
        "steps_per_epoch_by_processes": {n: n_train // (cfg.batch_size * n)
                                         for n in (1, 2, 4, 8, 16)
                                         if n_train // (cfg.batch_size * n) > 0},
        "warmup_steps": state.n_warm, "joint_steps": cfg.steps,
        "epochs": total / per_epoch, "seconds_per_step": seconds,
        "estimated_hours": sum(seconds.get(s, 0.0) * n for s, n in
                               (("warm-up", state.n_warm), ("joint", cfg.steps))) / 3600,
    }


def allocation_peak(fn) -> tuple[object, int]:
    """``(fn(), bytes)``: the largest amount by which the bytes torch's CPU allocator holds
    for tensors rose above their level at the call while ``fn`` ran, from the profiler's
    memory events (each allocation and free, in time order). The allocator's own caching,
    the C library's arenas and the libraries' workspaces outside torch are not in it.

    >>> _, n = allocation_peak(lambda: torch.ones(1000).cumsum(0))  # two 4000-byte tensors
    >>> n
    8000
    """
    from torch.profiler import ProfilerActivity, profile

    with profile(activities=[ProfilerActivity.CPU], profile_memory=True) as prof:
        out = fn()
    events = sorted((e.start_ns(), e.nbytes()) for e in prof.profiler.kineto_results.events()
                    if e.name() == "[memory]" and e.device_type() == torch.autograd.DeviceType.CPU)
    level = peak = 0
    for _, nbytes in events:
        level += nbytes
        peak = max(peak, level)
    return out, peak


def measure_step_memory(cfg: TrainConfig) -> dict:
    """The measured memory of a joint step of ``cfg`` on the CPU, in this process, as
    ``{"step", "rss_step"}`` in bytes.

    ``step``: the model's weights plus the peak of torch's tensor allocations over the
    **first** joint step of a fresh run (:func:`allocation_peak`): the batch, the saved
    activations, the gradients, Adam's two moments and the step's temporaries, the figure
    the plan's batch estimate stands for. ``rss_step`` (Linux): the resident set's
    high-water mark over the second step, reset just before it (``/proc/self/clear_refs``),
    minus the resident set before it; it adds the C library's arenas and the libraries'
    workspaces, which differ from one CPU and allocator to another."""
    import re

    from .run_state import setup_run
    from .train_step import train_step

    def status(key: str) -> int:
        with open("/proc/self/status") as f:
            return int(re.search(rf"{key}:\s+(\d+) kB", f.read()).group(1)) * 1024

    with tempfile.TemporaryDirectory() as tmp:
        state = setup_run(cfg, tmp)
        weights = sum(p.numel() * p.element_size() for p in state.model.parameters())
        _, first = allocation_peak(lambda: train_step(state, False))
        before = status("VmRSS")
        with open("/proc/self/clear_refs", "w") as f:
            f.write("5")  # reset VmHWM to the current resident set
        train_step(state, False)
        rss_step = status("VmHWM") - before
    return {"step": weights + first, "rss_step": rss_step}


def _mib(n: float) -> str:
    return f"{n / 2 ** 20:,.1f} MiB"


def _duration(hours: float) -> str:
    return f"{hours:.1f} h" if hours >= 1 else f"{hours * 60:.1f} min"


def format_plan(plan: dict) -> str:
    """The plan as the lines ``--plan`` prints."""
    sec = plan["seconds_per_step"]
    timing = ", ".join(f"{stage} {s:.3f} s" for stage, s in sec.items()) or "not measured"
    return "\n".join([
        f"plan of {plan['method']} at --config {plan['config']} on {plan['device']} "
        f"({plan['cpu_capability']}, {plan['threads']} threads)",
        f"  parameters            {plan['parameters']:,} "
        f"(weights, gradients, Adam: {_mib(plan['model_state_bytes'])})",
        f"  one sample            {_mib(plan['sample_bytes'])} "
        f"(activations kept for the backward {_mib(plan['sample_activation_bytes'])})",
        f"  a batch of {plan['batch_size']:<3d}        {_mib(plan['batch_bytes'])} on one "
        "device (model state + batch x sample)",
        f"  steps per epoch       {plan['steps_per_epoch']} ({plan['train_objects']} objects, "
        f"{plan['processes']} process(es)); {plan['warmup_steps']} warm-up + "
        f"{plan['joint_steps']} joint steps = {plan['epochs']:.1f} epochs",
        "  on N processes        " + ", ".join(
            f"{n}: {s} steps an epoch" for n, s in plan["steps_per_epoch_by_processes"].items())
        + " (torchrun: the batch is per process)",
        f"  seconds a step        {timing} (measured here)",
        f"  the run               about {_duration(plan['estimated_hours'])} at these speeds",
    ])
