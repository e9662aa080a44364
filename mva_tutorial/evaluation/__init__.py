"""The measurement of an evaluation, below the job :mod:`mva_tutorial.evaluation.evaluate` (which
loads or retrains the checkpoints and runs the command line). One direction, each module importing
only those above it in this list:

- :mod:`.scoring`  per-object IoU / L1 x100 / PSNR / SSIM of a batch, a model, several models
  with each number of views (:func:`evaluate_model`, :func:`evaluate_methods`)
- :mod:`.workers`  :func:`evaluate_methods` over worker processes (both CPU cores)
- :mod:`.results`  :class:`EvaluationResults` and :func:`write_results` (the CSVs,
  ``tables.md``, the plots)
- :mod:`.split`    :func:`evaluate_split`: every model on a split, with the view-order test
"""

from ..namespace import lazy_exports
from .results import EvaluationResults, write_results
from .scoring import DEFAULT_VIEWS, batch_metrics, evaluate_methods, evaluate_model
from .split import evaluate_split
from .workers import evaluate_methods_parallel, split_batches

__all__ = ["DEFAULT_VIEWS", "EvaluationResults", "batch_metrics", "evaluate_methods",
           "evaluate_methods_parallel", "evaluate_model", "evaluate_split", "split_batches",
           "write_results"]

# the modules whose public names (their __all__) this package's namespace holds
_MODULES = ("ablation", "analysis", "ceiling", "claims", "evaluate", "paper_numbers",
            "representation", "results", "scoring", "tables", "type_report", "view_order")

__getattr__, __dir__ = lazy_exports(__name__, _MODULES)
