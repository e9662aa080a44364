"""Saving and loading checkpoints; :func:`load_pretrained` for the shipped ones.

A checkpoint is data, never code: it holds only tensors, numbers, strings, lists and dicts, and
is always loaded with ``torch.load(..., weights_only=True)``.
"""

from __future__ import annotations

import dataclasses
import os
import tempfile
from pathlib import Path

import torch

from . import __version__
from .paths import checkpoint_dir

CHECKPOINT_FORMAT = 1


def _minor(version: str) -> str:
    return ".".join(version.split(".")[:2])


def save_checkpoint(model, path: str | os.PathLike, method: str, step: int, train_config=None,
                    manifest_hash: str | None = None, half: bool = True) -> Path:
    """Write ``model`` to ``path`` atomically (float16 weights by default)."""
    state = {k: (v.half() if half and v.is_floating_point() and v.dim() > 0 else v).cpu()
             for k, v in model.state_dict().items()}
    tc = dataclasses.asdict(train_config) if dataclasses.is_dataclass(train_config) else None
    ckpt = {"format": CHECKPOINT_FORMAT, "package_version": __version__, "method": method,
            "model_class": type(model).__name__, "model_config": model.config.to_dict(),
            "state_dict": state, "step": int(step), "train_config": tc,
            "manifest_hash": manifest_hash, "threshold": float(model.threshold)}
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=path.parent, suffix=".tmp")
    os.close(fd)
    try:
        torch.save(ckpt, tmp)
        os.chmod(tmp, 0o644)  # mkstemp makes 0600 files; a checkpoint is for sharing
        os.replace(tmp, path)
    finally:
        if os.path.exists(tmp):
            os.remove(tmp)
    return path


def load_checkpoint(path: str | os.PathLike, device: str = "cpu"):
    """Rebuild the model saved at ``path``; returns ``(model, checkpoint_dict)``.

    Raises ``ValueError`` with the reason for a checkpoint of another format, package version
    or config, and ``FileNotFoundError`` when the file is missing.
    """
    from .methods import METHODS

    path = Path(path)
    if not path.exists():
        raise FileNotFoundError(f"no checkpoint at {path}")
    try:
        ckpt = torch.load(path, map_location="cpu", weights_only=True)
    except Exception as e:  # noqa: BLE001 - re-raised with the reason
        raise ValueError(f"{path} is not a loadable checkpoint ({type(e).__name__}: {e}); "
                         "checkpoints are loaded with weights_only=True") from e
    if not isinstance(ckpt, dict) or ckpt.get("format") != CHECKPOINT_FORMAT:
        fmt = ckpt.get("format") if isinstance(ckpt, dict) else "?"
        raise ValueError(f"{path} has checkpoint format {fmt}, this package reads format "
                         f"{CHECKPOINT_FORMAT}")
    if _minor(ckpt["package_version"]) != _minor(__version__):
        raise ValueError(f"{path} was saved by mva_tutorial {ckpt['package_version']}, this is "
                         f"{__version__}; retrain it with this version (python -m "
                         "mva_tutorial.train) or install the matching version")
    method = ckpt["method"]
    if method not in METHODS:
        raise ValueError(f"{path} holds unknown method {method!r}")
    spec = METHODS[method]
    saved_class = ckpt.get("model_class", spec.model_class.__name__)
    if saved_class != spec.model_class.__name__:
        raise ValueError(f"{path} holds a {saved_class} but method {method!r} builds a "
                         f"{spec.model_class.__name__}")
    try:
        # the checkpoint's own config (its types too: train --types) over the method's defaults
        config = spec.config_class.from_dict({**spec.fixed, **ckpt["model_config"]})
        model = spec.model_class(config)
        state = {k: v.float() if v.is_floating_point() else v
                 for k, v in ckpt["state_dict"].items()}
        model.load_state_dict(state)
    except (RuntimeError, ValueError, TypeError) as e:
        raise ValueError(f"{path} does not match the {method} model of this version (another "
                         f"config?): {str(e).splitlines()[0]}") from e
    model.set_threshold(ckpt["threshold"])
    return model.to(device).eval(), ckpt


def load_pretrained(name: str, device: str = "cpu"):
    """The shipped model ``name`` from ``data_small/checkpoints/<name>.pt``, in eval mode,
    carrying the binarisation ``threshold`` chosen on the validation split.

    ``name`` is a method of :data:`mva_tutorial.methods.METHODS`: ``"ours"``,
    ``"ours_nosym"``, ``"dnp"`` or ``"r2n2"``.
    """
    from .methods import METHODS

    if name not in METHODS:
        raise ValueError(f"unknown pretrained model {name!r}; choose one of {sorted(METHODS)}")
    path = checkpoint_dir() / f"{name}.pt"
    if not path.exists():
        have = sorted(p.stem for p in checkpoint_dir().glob("*.pt"))
        raise FileNotFoundError(f"no shipped checkpoint {name!r} (have: {have}); train one with "
                                f"python -m mva_tutorial.train --method {name} --config reduced "
                                "--out data_small/checkpoints")
    return load_checkpoint(path, device)[0]
