"""How each checkpoint was trained, read back from the checkpoint and the log beside it.

The results tables (``results/tables.md``) carry this under Tables 1 and 2, so a reader sees
each method's protocol next to its figures: the input views per training step (the paper
trains every method with K = 4), the warm-up and joint step counts of its budget, the step the
checkpoint selection kept, the occlusion network, the CPU and the wall time of the training.
"""

from __future__ import annotations

import json
import os
from collections.abc import Sequence
from pathlib import Path

from ..models.methods import method_spec
from ..models.pretrained import read_checkpoint, run_files

__all__ = ["records_markdown", "run_record", "run_records"]


def _read_log(path: Path) -> list[dict]:
    if not path.exists():
        return []
    records = []
    for line in path.read_text(encoding="utf-8").splitlines():
        try:
            records.append(json.loads(line))
        except json.JSONDecodeError:  # a line cut off by an interrupted run
            continue
    return records


def run_record(checkpoint: str | os.PathLike) -> dict:
    """The training protocol of one checkpoint: ``method``, ``train_views`` (``"4"`` or
    ``"1-5"``), ``n_novel``, ``warmup_steps``, ``joint_steps``, ``step`` (the checkpoint's:
    the selected one where the run selected), ``occlusion``, ``cpu`` (the CPU capability the
    log's start records, joined by ``+`` over a resumed run's pieces, ``"?"`` where it records
    none), ``minutes`` (the log's wall time over all pieces, None without a log),
    ``selected`` (``{stage: step}`` of the log's ``selected`` events) and ``uniform_types``
    (the warm-up steps with the type probabilities held uniform: the step of the log's
    ``types_compete`` event, 0 without one; the type schedule, DESIGN.md section 7).
    """
    path = Path(checkpoint)
    ckpt = read_checkpoint(path)
    cfg, model_cfg = ckpt.get("train_config") or {}, ckpt.get("model_config") or {}
    method = ckpt["method"]
    log = _read_log(run_files(path.parent, method)["log"])
    done = next((r for r in reversed(log) if r.get("event") == "done"), {})
    lo, hi = cfg.get("train_views", (None, None))
    # the counts from the checkpoint's train_config alone (the run's last piece); a method
    # without a warm-up stage (3D-R2N2) has none whatever pretrain_steps says
    warm = cfg.get("pretrain_steps", 0) if method_spec(method).warmup_class is not None else 0
    pieces = [r for r in log if r.get("event") in ("start", "resume")]
    cpus = list(dict.fromkeys(r.get("cpu_capability", "?") for r in pieces)) or ["?"]
    return {
        "method": method,
        "train_views": "?" if lo is None else (f"{lo}" if lo == hi else f"{lo}-{hi}"),
        "n_novel": cfg.get("n_novel"),
        "warmup_steps": int(warm or 0),
        "joint_steps": cfg.get("steps"),
        "step": ckpt.get("step"),
        "occlusion": model_cfg["occlusion"],
        "cpu": "+".join(cpus),
        "minutes": None if "seconds" not in done else round(done["seconds"] / 60, 1),
        "selected": {r["selected_stage"]: r["step"] for r in log
                     if r.get("event") == "selected"},
        "uniform_types": next((r["step"] for r in log if r.get("event") == "types_compete"), 0),
    }


def run_records(folder: str | os.PathLike, methods: Sequence[str]) -> list[dict]:
    """:func:`run_record` of every method of ``methods`` with a checkpoint in ``folder``."""
    folder = Path(folder)
    return [run_record(folder / f"{m}.pt") for m in methods if (folder / f"{m}.pt").exists()]


def records_markdown(records: Sequence[dict]) -> str:
    """The records as a markdown table (empty string for none).

    >>> table = records_markdown([{"method": "ours", "train_views": "4", "n_novel": 5,
    ...     "warmup_steps": 5000, "joint_steps": 2000, "step": 6750, "occlusion": "ray",
    ...     "cpu": "AVX2", "minutes": 51.0, "selected": {"warmup": 5000, "joint": 6750},
    ...     "uniform_types": 3000}])
    >>> print(table.splitlines()[-1])  # under the header and its rule
    | ours | 4 | 5 | 5000 (3000 with P uniform) | 2000 | 6750 | ray | AVX2 | 51.0 |
    """
    if not records:
        return ""
    head = ("| method | input views per step | novel views | warm-up steps | joint steps | "
            "checkpoint step | occlusion | CPU | training min |")
    lines = [head, "|---" * 9 + "|"]
    for r in records:
        minutes = "-" if r["minutes"] is None else f"{r['minutes']:.1f}"
        uniform = r.get("uniform_types") or 0
        warm = f"{r['warmup_steps']}" + (f" ({uniform} with P uniform)" if uniform else "")
        lines.append(f"| {r['method']} | {r['train_views']} | {r['n_novel']} | "
                     f"{warm} | {r['joint_steps']} | {r['step']} | "
                     f"{r['occlusion']} | {r['cpu']} | {minutes} |")
    return "\n".join(lines)
