"""One evaluation's results (:class:`EvaluationResults`) and writing them into ``results/``:
the CSVs, ``tables.md`` and the view-count plots (:func:`write_results`), every file atomically
through :mod:`mva_tutorial.evaluation.tables`.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Sequence
from pathlib import Path

from ..files import atomic_write_text
from ..models.pretrained import train_command
from ..paths import shown_path
from ..training.run_records import records_markdown
from . import tables as T
from .ablation import ablation_markdown, symmetry_ablation
from .paper_numbers import NOTE, PAPER_IOU, PAPER_L1

__all__ = ["EvaluationResults", "METRIC_FILES", "THRESHOLD_NOTE", "write_results"]

# metric -> (file, digits of its CSV)
METRIC_FILES = {"iou": ("iou.csv", 4), "l1x100": ("l1.csv", 3), "psnr": ("psnr.csv", 3),
                "ssim": ("ssim.csv", 4)}
THRESHOLD_NOTE = ("Thresholds: each method's own, chosen on the validation split at training "
                  "time; ours are procedural shapes at reduced scale, the paper's are ShapeNet.")


@dataclasses.dataclass
class EvaluationResults:
    """What one evaluation measured and on what.

    Attributes:
        metrics: ``{method: {views: {metric: per-object list}}}`` of the evaluated methods
            (:func:`~mva_tutorial.evaluation.scoring.evaluate_methods`).
        methods: every method asked for, in table order (a missing one shows ``-``).
        views: the numbers of input views, ascending.
        split, config: the dataset split and config name.
        objects: how many objects were evaluated, of ``split_objects`` in the split.
        subset: whether they are a subset (``--per-category`` / ``--limit``).
        missing: the methods without a checkpoint in ``checkpoints``.
        order: ``{method: order_sensitivity dict}`` of the view-order test (empty: skipped).
        training: how each evaluated checkpoint was trained
            (:func:`~mva_tutorial.training.run_records.run_records`), a table of ``tables.md``.
    """

    metrics: dict
    methods: Sequence[str]
    views: Sequence[int]
    split: str
    config: str
    objects: int
    split_objects: int
    subset: bool = False
    missing: Sequence[str] = ()
    checkpoints: Path | None = None
    order: dict = dataclasses.field(default_factory=dict)
    training: list = dataclasses.field(default_factory=list)  # run_records.run_records

    def rows(self) -> dict[str, list[dict]]:
        """``{metric: tables.metric_rows}`` for ``iou``, ``l1x100``, ``psnr`` and ``ssim``."""
        return {m: T.metric_rows(self.metrics, m) for m in METRIC_FILES}

    def notes(self) -> list[str]:
        """The notes under the tables: how to train each missing method, the thresholds."""
        notes = [f"{m}: no checkpoint in {shown_path(self.checkpoints)} (train it with: "
                 f"{train_command(m)})" for m in self.missing]
        return notes + [THRESHOLD_NOTE, NOTE]

    def title(self) -> str:
        """The heading of ``tables.md``: split, config and which objects."""
        subset = (f"a subset ({self.objects} of {self.split_objects} objects)" if self.subset
                  else "the whole split")
        return f"Evaluation on the {self.split} split of the `{self.config}` dataset, {subset}"

    def summary(self, files: Sequence[str | Path], seconds: float) -> dict:
        """The JSON-serialisable summary of
        :func:`mva_tutorial.evaluation.evaluate.reproduce_tables`: ``evaluated``, ``missing``,
        ``objects``, ``split``, ``config``, ``views``, ``mean_iou`` / ``mean_l1x100`` (``{method:
        {views: value}}``), ``order_sensitivity``, ``files`` (names) and ``seconds``."""
        rows = self.rows()
        mean = {mt: {m: dict(T.mean_by_views(rows[mt], m)) for m in self.metrics}
                for mt in ("iou", "l1x100")}
        return {"evaluated": sorted(self.metrics), "missing": list(self.missing),
                "objects": self.objects, "split": self.split, "config": self.config,
                "views": list(self.views), "mean_iou": mean["iou"],
                "mean_l1x100": mean["l1x100"],
                "order_sensitivity": {m: {k: v for k, v in r.items() if k != "iou"}
                                      for m, r in self.order.items()},
                "files": [Path(f).name for f in files], "seconds": seconds}


def write_results(out: str | Path, results: EvaluationResults, verbose: bool = True) -> list[Path]:
    """Write ``results`` into ``out``: ``iou.csv``, ``l1.csv``, ``psnr.csv``, ``ssim.csv``,
    ``order_sensitivity.csv`` (when the view-order test ran), ``tables.md`` and, when a method
    was evaluated, ``iou_vs_views.png`` and ``l1_vs_views.png``. With ``verbose`` prints Tables
    1 and 2. Returns the paths written."""
    out = Path(out)
    rows = results.rows()
    files = [T.write_rows(out / name, rows[metric], metric, digits=digits)
             for metric, (name, digits) in METRIC_FILES.items()]
    if results.order:
        files.append(T.write_order(out / "order_sensitivity.csv", results.order))
    md = T.report_markdown(rows, results.methods, results.views, results.order, results.title(),
                           results.notes())
    k = 4 if 4 in results.views else results.views[-1]
    ablation = ablation_markdown(symmetry_ablation(rows["iou"], rows["l1x100"], k), k)
    if ablation:
        md = md.rstrip("\n") + "\n\n## The symmetry ablation\n\n" + ablation + "\n"
    if results.training:
        md = (md.rstrip("\n") + "\n\n## How each method was trained\n\n"
              + records_markdown(results.training) + "\n")
    files.append(atomic_write_text(out / "tables.md", md))
    if results.metrics:
        import matplotlib.pyplot as plt

        for name, metric, label in (("iou_vs_views.png", "iou", "mean IoU"),
                                    ("l1_vs_views.png", "l1x100", "mean L1 x100")):
            fig, ax = plt.subplots(figsize=(4.2, 3.2))
            T.plot_view_curves(rows[metric], label, ax,
                               f"{label} against views ({results.split})")
            files.append(T.save_figure(fig, out / name))
            plt.close(fig)
    if verbose:
        print(T.markdown_table(rows["iou"], results.methods, k, PAPER_IOU, ".3f",
                               "Table 1: IoU"))
        print(T.markdown_table(rows["l1x100"], results.methods, k, PAPER_L1, ".2f",
                               "Table 2: L1 x100"), flush=True)
    return files
