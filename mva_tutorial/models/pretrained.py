"""Saving and loading checkpoints; :func:`load_pretrained` for the shipped ones; the files of a
training run (:func:`run_files`, :func:`check_out_folder`) and its resume file.

A checkpoint is data, never code: it holds only tensors, numbers, strings, lists and dicts, and
is always loaded with ``torch.load(..., weights_only=True)``. Every checkpoint of the current
format carries ``sha256``, a digest over its weights *and* every other field (method, model
config, threshold, training config, step): :func:`load_checkpoint` refuses a file whose digest
is missing or does not match, so a flipped byte in the weights or an edited config never loads.

A run of ``train`` writes into its ``--out`` the files of :func:`run_files`; its resume file
``<out>/<method>_last.pt`` (:func:`save_resume`, :func:`load_resume`) holds the float32 weights,
the optimisers' and schedulers' states, the step and the model config, is written atomically (an
interrupted save never truncates the previous one) and is read back with an error that says what
is wrong with it and what to do.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import os
from pathlib import Path

import torch
from torch import nn

from ..files import atomic_write
from ..paths import checkpoint_dir
from ..version import __version__

__all__ = ["atomic_torch_save", "check_device", "check_out_folder", "check_state_shapes",
           "checkpoint_digest", "CHECKPOINT_FORMAT", "DIGEST_KEY", "load_checkpoint",
           "load_pretrained", "load_resume", "overwrite_files", "read_checkpoint", "resume_extra",
           "RESUME_REQUIRED", "resume_seconds", "run_files", "save_checkpoint", "save_resume",
           "state_digest", "train_command"]

CHECKPOINT_FORMAT = 2
DIGEST_KEY = "sha256"
RESUME_REQUIRED = ("optimizer", "scheduler")  # the warm-up stage's states are optional


def _minor(version: str) -> str:
    return ".".join(version.split(".")[:2])


def state_digest(state: dict[str, torch.Tensor]) -> str:
    """SHA-256 of a state dict's names, dtypes, shapes and bytes, in name order."""
    h = hashlib.sha256()
    for k in sorted(state):
        t = state[k].detach().cpu().contiguous()
        h.update(f"{k}|{t.dtype}|{tuple(t.shape)}|".encode())
        h.update(t.reshape(-1).view(torch.uint8).numpy().tobytes() if t.numel() else b"")
    return h.hexdigest()


def checkpoint_digest(ckpt: dict) -> str:
    """SHA-256 over everything ``ckpt`` holds except the digest itself: the weights (by
    :func:`state_digest`) and every other field as canonical JSON (sorted keys; tuples and
    lists alike), so that neither the weights nor the config can change unnoticed."""
    meta = {k: v for k, v in ckpt.items() if k not in ("state_dict", DIGEST_KEY)}
    h = hashlib.sha256()
    h.update(json.dumps(meta, sort_keys=True, default=repr).encode())
    h.update(state_digest(ckpt.get("state_dict", {})).encode())
    return h.hexdigest()


def atomic_torch_save(obj, path: str | os.PathLike) -> Path:
    """``torch.save(obj, path)`` through a temporary file in the same folder and ``os.replace``:
    an interrupted save never leaves a truncated file at ``path``."""
    return atomic_write(path, lambda tmp: torch.save(obj, tmp))


def save_checkpoint(model, path: str | os.PathLike, method: str, step: int, train_config=None,
                    manifest_hash: str | None = None, half: bool = True) -> Path:
    """Write ``model`` to ``path`` atomically (float16 weights by default), with the SHA-256 of
    its weights and config (:func:`checkpoint_digest`), which :func:`load_checkpoint`
    verifies."""
    state = {k: (v.half() if half and v.is_floating_point() and v.dim() > 0 else v).cpu()
             for k, v in model.state_dict().items()}
    tc = dataclasses.asdict(train_config) if dataclasses.is_dataclass(train_config) else None
    ckpt = {"format": CHECKPOINT_FORMAT, "package_version": __version__, "method": method,
            "model_class": type(model).__name__, "model_config": model.config.to_dict(),
            "state_dict": state, "step": int(step), "train_config": tc,
            "manifest_hash": manifest_hash, "threshold": float(model.threshold)}
    ckpt[DIGEST_KEY] = checkpoint_digest(ckpt)
    return atomic_torch_save(ckpt, path)


def _read(path: Path) -> dict:
    if not path.exists():
        raise FileNotFoundError(f"no checkpoint at {path}")
    try:
        return torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - re-raised with the reason
        raise ValueError(f"{path} is not a loadable checkpoint ({type(e).__name__}: {e}); "
                         "checkpoints are loaded with weights_only=True") from e


def _verify_digest(ckpt: dict, path: Path) -> None:
    if DIGEST_KEY not in ckpt:
        raise ValueError(f"{path} carries no checksum ({DIGEST_KEY!r}), which format "
                         f"{CHECKPOINT_FORMAT} requires; the file is damaged or was edited: "
                         "copy it again or retrain it")
    if not isinstance(ckpt.get("state_dict"), dict) or checkpoint_digest(ckpt) != ckpt[DIGEST_KEY]:
        raise ValueError(f"{path} is corrupt: its weights or config do not match the checksum "
                         "saved with them; copy or download the file again, or retrain it")


def read_checkpoint(path: str | os.PathLike) -> dict:
    """The checkpoint's dict as saved (``method``, ``step``, ``model_config``,
    ``train_config``, ``state_dict``, ...), its checksum verified, without building a model:
    for reading what a checkpoint is (:mod:`mva_tutorial.training.run_records`)."""
    path = Path(path)
    ckpt = _read(path)
    _verify_digest(ckpt, path)
    return ckpt


def check_device(device: str | torch.device) -> torch.device:
    """``device`` as a ``torch.device``; ``ValueError`` for a name torch does not know or a
    CUDA device when CUDA is not available."""
    try:
        dev = torch.device(device)
    except (RuntimeError, TypeError) as e:
        raise ValueError(f"device {device!r} is not a torch device; use 'cpu' or 'cuda'") from e
    if dev.type == "cuda" and not torch.cuda.is_available():
        raise ValueError(f"device {device!r} was asked for, but CUDA is not available here "
                         "(torch.cuda.is_available() is False); use 'cpu'")
    if dev.type not in ("cpu", "cuda", "meta"):
        raise ValueError(f"device {device!r}: this package runs on 'cpu' or 'cuda'")
    return dev


def check_state_shapes(model_class: type, config, state: dict, path) -> None:
    """``ValueError`` unless ``model_class(config)`` has exactly the tensors of ``state``,
    name and shape: built on the ``meta`` device, so a config whose sizes were edited (a huge
    width, say) is refused before a byte is allocated for it; a config that matches its own
    saved tensors is no bigger than the file that holds them."""
    with torch.device("meta"):
        expected = model_class(config).state_dict()
    wrong = sorted(k for k in set(expected) | set(state)
                   if k not in expected or k not in state or expected[k].shape != state[k].shape)
    if wrong:
        k = wrong[0]
        shapes = (f"config {tuple(expected[k].shape) if k in expected else 'none'}, "
                  f"file {tuple(state[k].shape) if k in state else 'none'}")
        raise ValueError(f"{path}: its config does not match its weights ({len(wrong)} tensors "
                         f"differ, e.g. {k}: {shapes}); the file was edited or damaged: "
                         "retrain it or restore the original")


def load_checkpoint(path: str | os.PathLike,
                    device: str | torch.device = "cpu") -> tuple[torch.nn.Module, dict]:
    """Rebuild the model saved at ``path``; returns ``(model, checkpoint_dict)``.

    Raises ``ValueError`` with the reason for a checkpoint of another format, package version
    or config, and ``FileNotFoundError`` when the file is missing.
    """
    from .methods import METHODS

    dev = check_device(device)
    path = Path(path)
    ckpt = _read(path)
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        fmt = ckpt.get("format") if isinstance(ckpt, dict) else "?"
        raise ValueError(f"{path} has checkpoint format {fmt}, this package reads format "
                         f"{CHECKPOINT_FORMAT}; retrain it with this version")
    _verify_digest(ckpt, path)
    missing = [k for k in ("package_version", "method", "model_config", "state_dict",
                           "threshold") if k not in ckpt]
    if missing:
        raise ValueError(f"{path} lacks {missing}: not a complete checkpoint of this package "
                         "(a <method>_last.pt resume file is not one either)")
    if _minor(ckpt["package_version"]) != _minor(__version__):
        raise ValueError(f"{path} was saved by mva_tutorial {ckpt['package_version']}, this is "
                         f"{__version__}; retrain it with this version (python -m "
                         "mva_tutorial train) or install the matching version")
    method = ckpt["method"]
    if method not in METHODS:
        raise ValueError(f"{path} holds unknown method {method!r}")
    spec = METHODS[method]
    saved_class = ckpt.get("model_class", spec.model_class.__name__)
    if saved_class != spec.model_class.__name__:
        raise ValueError(f"{path} holds a {saved_class} but method {method!r} builds a "
                         f"{spec.model_class.__name__}")
    saved = ckpt["state_dict"]
    bad = [k for k, v in saved.items() if v.is_floating_point() and not bool(v.isfinite().all())]
    if bad:
        raise ValueError(f"{path} holds non-finite weights (NaN or inf) in {bad[:3]}"
                         f"{' and more' if len(bad) > 3 else ''}; the training that wrote it "
                         "diverged or the file is damaged: retrain it")
    try:
        # the checkpoint's own config (its types too: train --types) over the method's defaults
        config = spec.config_class.from_dict({**spec.fixed, **ckpt["model_config"]})
        check_state_shapes(spec.model_class, config, saved, path)  # before any allocation
        model = spec.model_class(config)
        state = {k: v.float() if v.is_floating_point() else v for k, v in saved.items()}
        model.load_state_dict(state)
    except (RuntimeError, ValueError, TypeError) as e:
        detail = "; ".join(line.strip() for line in str(e).splitlines()[:4] if line.strip())
        raise ValueError(f"{path} does not match the {method} model of this version (another "
                         f"config?): {detail[:600]}") from e
    try:
        model.set_threshold(ckpt["threshold"])
    except (TypeError, ValueError) as e:
        raise ValueError(f"{path}: {e}") from e
    return model.to(dev).eval(), ckpt


def load_pretrained(name: str, device: str | torch.device = "cpu") -> torch.nn.Module:
    """The shipped model ``name`` from ``data_small/checkpoints/<name>.pt``, in eval mode,
    carrying the binarisation ``threshold`` chosen on the validation split.

    ``name`` is a method of :data:`mva_tutorial.models.methods.METHODS`: ``"ours"``,
    ``"ours_nosym"``, ``"ours_cont"``, ``"dnp"`` or ``"r2n2"``.
    """
    from .methods import METHODS

    if not isinstance(name, str) or name not in METHODS:
        raise ValueError(f"unknown pretrained model {name!r}; choose one of {sorted(METHODS)}")
    path = checkpoint_dir() / f"{name}.pt"
    if not path.exists():
        have = sorted(p.stem for p in checkpoint_dir().glob("*.pt") if p.stem in METHODS)
        raise FileNotFoundError(f"no shipped checkpoint {name!r} (have: {have}); train one with "
                                f"{train_command(name)}")
    return load_checkpoint(path, device)[0]


def train_command(method: str, out: str = "data_small/checkpoints") -> str:
    """The command that trains ``method``'s checkpoint at reduced scale into ``out``.

    >>> train_command("dnp")
    'python -m mva_tutorial train --method dnp --config reduced --out data_small/checkpoints'
    """
    return f"python -m mva_tutorial train --method {method} --config reduced --out {out}"


def save_resume(path: str | os.PathLike, model: nn.Module, states: dict, step: int,
                seconds: float = 0.0, extra: dict | None = None) -> Path:
    """Write ``model``, ``states`` (name -> optimiser or scheduler), ``step``, ``seconds``
    (the run's wall time so far, over all its pieces) and ``extra`` (plain data: the random
    states and the config, :mod:`mva_tutorial.training.resume_state`) to ``path``."""
    return atomic_torch_save({"model": model.state_dict(), "step": int(step),
                              "seconds": float(seconds), "model_config": model.config.to_dict(),
                              **(extra or {}),
                              **{k: v.state_dict() for k, v in states.items()}}, path)


def resume_extra(path: str | os.PathLike) -> dict:
    """The entries of a resume file beyond the weights and the optimisers (the random states
    ``rng``, the batch streams ``batches``, the run's ``train_config``; empty for an older
    file)."""
    try:
        state = torch.load(Path(path), map_location="cpu", weights_only=True)
    except Exception:  # noqa: BLE001  (load_resume names a file that does not load)
        return {}
    return {k: state[k] for k in ("rng", "batches", "shuffle", "train_config") if k in state}


def resume_seconds(path: str | os.PathLike) -> float:
    """The wall time a resume file's run had spent when it was written (0 for a file that
    does not record it)."""
    state = torch.load(Path(path), map_location="cpu", weights_only=True)
    return float(state.get("seconds", 0.0))


def load_resume(path: str | os.PathLike, model: nn.Module, states: dict, device,
                run: str) -> int:
    """Load the file into ``model`` and ``states`` and return its step; ``ValueError`` for a
    file that does not load, or that another config or method (``run`` names ours) wrote."""
    path = Path(path)
    try:
        state = torch.load(path, map_location=device, weights_only=True)
    except Exception as e:  # noqa: BLE001 - re-raised with the reason
        raise ValueError(f"{path} is not a loadable resume file ({type(e).__name__}: {e}); "
                         "delete it to start again, or pick another --out") from e
    saved, now = state.get("model_config"), model.config.to_dict()
    changed = sorted(k for k in set(saved or {}) | set(now) if k != "threshold"
                     and (saved or now).get(k) != now.get(k))
    if changed:
        raise ValueError(f"{path} was written for another model config (differs in {changed}); "
                         "delete it or pick another --out")
    try:
        model.load_state_dict(state["model"])
        for name, obj in states.items():
            if name in RESUME_REQUIRED or name in state:
                obj.load_state_dict(state[name])
        return int(state["step"])
    except (KeyError, RuntimeError, ValueError) as e:
        detail = "; ".join(x.strip() for x in str(e).splitlines()[:3] if x.strip())
        raise ValueError(f"{path} does not fit the {run} ({detail[:400]}); delete it or pick "
                         "another --out") from e


def run_files(out: str | os.PathLike, method: str) -> dict[str, Path]:
    """The files a run of ``method`` writes into ``out``: ``checkpoint`` (``<method>.pt``),
    ``log`` (``<method>_log.jsonl``, complete runs only), ``running_log`` (the log of the run in
    progress, renamed to ``log`` when the checkpoint is written), ``last`` (the resume file
    ``<method>_last.pt``) and ``best`` (the best validated state of the stage in progress,
    ``<method>_best.pt``: :mod:`mva_tutorial.training.selection`)."""
    out = Path(out)
    return {"checkpoint": out / f"{method}.pt", "log": out / f"{method}_log.jsonl",
            "running_log": out / f"{method}_log.running.jsonl",
            "last": out / f"{method}_last.pt", "best": out / f"{method}_best.pt"}


def overwrite_files(out: str | os.PathLike, method: str) -> dict[str, Path]:
    """The files of an ``--overwrite`` run in progress: its resume, best-state and running-log
    files under their own names (``<method>.overwrite_last.pt``, ...), so that the run it
    replaces keeps its own until the new checkpoint is written (then they take their place)."""
    files = run_files(out, method)
    for key in ("last", "best", "running_log"):
        p = files[key]
        files[key] = p.with_name(p.name.replace(method, f"{method}.overwrite", 1))
    return files


def check_out_folder(out: str | os.PathLike, method: str, resume: bool = False,
                     overwrite: bool = False) -> None:
    """``FileExistsError`` when ``out`` already holds a run of ``method`` (its checkpoint, log,
    resume or best-state file) and neither ``resume`` (continue it) nor ``overwrite`` (replace
    it) is given: a new run never silently replaces a trained checkpoint or its log. Both
    together continue a stopped ``--overwrite`` run from its own resume file
    (:func:`overwrite_files`); the run it replaces stays whole until the end."""
    if resume or overwrite:
        return
    found = [p.name for p in run_files(out, method).values() if p.exists()]
    if found:
        raise FileExistsError(f"{out} already holds {', '.join(found)} of the {method} run; pass "
                              "--resume to continue it, --overwrite to replace it, or another "
                              "--out")
